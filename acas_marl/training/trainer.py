"""``acas-marl train``: PPO on the single-agent env, the paper's protocol by default.

The paper (docs/model.md#reading-the-paper): Stable-Baselines3 PPO with its default hyperparameters,
2^20 steps, an evaluation of 10 episodes every 2^15 steps keeping the best policy. This command
runs exactly that unless told otherwise, and writes a run directory (its files:
:mod:`acas_marl.run_record`, which owns them).

Models are written atomically (temporary file, then ``os.replace``), so Ctrl-C or SIGTERM
never leaves a half-written ``best_model.zip``: the first signal stops training at the next
step and saves a final checkpoint; a second one aborts at once.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import os
import platform
import re
import shlex
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.envs.single_agent import ENV_ID
from acas_marl.errors import UserError
from acas_marl.run_record import (
    CONFIG,
    STATE,
    RunDirectory,
    package_versions,
    save_model_atomic,
    write_json_atomic,
)
from acas_marl.seeding import TRAIN_SEED_LIMIT
from acas_marl.sim.limits import show
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import apply_env_kwargs, resolve_scenario
from acas_marl.training.checkpoint import load_checkpoint
from acas_marl.training.envs import make_train_env
from acas_marl.training.hyperparams import (
    DEFAULT_CHECKPOINT_FREQ,
    PAPER_EVAL_EPISODES,
    PAPER_EVAL_FREQ,
    PAPER_STEPS,
    TIMEOUT_MODES,
    VEC_MODES,
    load_hyperparams,
    normalize_option,
    ppo_kwargs,
)
from acas_marl.training.init_policy import load_init_policy, resolve_init_policy, warm_start
from acas_marl.training.lagrangian import build_model, resolve_algo
from acas_marl.training.monitor import make_monitor
from acas_marl.training.selection import (
    Selection,
    family_scenarios,
    parse_selection,
    validation_seeds,
)
from acas_marl.training.signals import stop_on_signals


# -- the command ------------------------------------------------------------------------------
def _positive(name: str, value: int | None) -> None:
    if value is not None and value < 1:
        raise UserError(f"{name} must be a positive integer, got {value}")


def _positive_int(value: Any, name: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise UserError(f"{name} must be a positive integer, got {value!r}")
    return value


def _resolve_settings(args: argparse.Namespace) -> dict[str, Any]:
    """All settings of a new run, from the options and the hyperparameter file."""
    for name in ("steps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq"):
        _positive("--" + name.replace("_", "-"), getattr(args, name))
    hp = load_hyperparams(args.hyperparams)
    where = f"--hyperparams {args.hyperparams}"
    steps = args.steps if args.steps is not None else hp.get("n_timesteps", PAPER_STEPS)
    if isinstance(steps, float) and steps.is_integer():
        steps = int(steps)
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise UserError(f"{where}: n_timesteps must be a positive integer, got {steps!r}")
    n_envs = args.n_envs if args.n_envs is not None else hp.get("n_envs", 1)
    if not isinstance(n_envs, int) or isinstance(n_envs, bool) or n_envs < 1:
        raise UserError(f"{where}: n_envs must be a positive integer, got {n_envs!r}")
    seed = 0 if args.seed is None else args.seed
    if seed < 0 or seed + n_envs > TRAIN_SEED_LIMIT:
        raise UserError(f"--seed must be in [0, {TRAIN_SEED_LIMIT} - n_envs] (evaluation uses "
                        f"the seeds above), got {seed}")
    kwargs = ppo_kwargs(hp, where)
    algo = resolve_algo(args.algo, hp, where)
    normalize = normalize_option(hp.get("normalize", False), where)
    timeout = args.timeout if args.timeout is not None else hp.get("timeout", "bootstrap")
    vec = args.vec if args.vec is not None else hp.get("vec", "dummy")
    if vec not in VEC_MODES:
        raise UserError(f"{where}: vec must be one of {list(VEC_MODES)}, got {vec!r}")
    if timeout not in TIMEOUT_MODES:
        raise UserError(f"{where}: timeout must be one of {list(TIMEOUT_MODES)}, "
                        f"got {timeout!r}")
    scenario_name = args.scenario if args.scenario is not None else hp.get("scenario", "paper")
    if not isinstance(scenario_name, str) or not scenario_name:
        raise UserError(f"{where}: scenario must be a scenario name or YAML path, "
                        f"got {show(scenario_name)}")
    try:
        sc = resolve_scenario(scenario_name)
    except UserError:
        raise
    except (ValueError, TypeError, OSError) as exc:
        raise UserError(f"--scenario {scenario_name}: {exc}") from None
    sc = apply_env_kwargs(sc, hp.get("env_kwargs"), f"{where}: env_kwargs")
    if args.heading_encoding is not None:
        sc = sc.with_overrides(observation=dataclasses.replace(
            sc.observation, heading_encoding=args.heading_encoding))
    init = resolve_init_policy(hp.get("init_policy"), seed, where)
    return {
        "init_policy": init, "init_model": None if init is None else load_init_policy(init, sc),
        "scenario": sc, "scenario_arg": scenario_name, "steps": steps, "n_envs": n_envs,
        "seed": seed, "hyperparams_file": None if args.hyperparams is None
        else str(args.hyperparams), "hyperparams": hp, "ppo_kwargs": kwargs, "algo": algo,
        "vec": vec, "timeout": timeout, "normalize_reward": normalize,
        "eval_freq": args.eval_freq or PAPER_EVAL_FREQ,
        "eval_episodes": args.eval_episodes or _positive_int(
            hp.get("eval_episodes", PAPER_EVAL_EPISODES), f"{where}: eval_episodes"),
        "checkpoint_freq": args.checkpoint_freq or DEFAULT_CHECKPOINT_FREQ,
        "select": _selection(hp, sc, where),
    }


def _selection(hp: Mapping[str, Any], sc: Scenario, where: str) -> Selection | None:
    """The hyperparameters' ``select`` setting, checked (its scenarios flyable as trained)."""
    sel = parse_selection(hp.get("select"), where)
    if sel is not None:
        family_scenarios(sel, sc)  # refuse a scenario the policy cannot fly now, not later
    return sel



def _default_run_dir(sc: Scenario, seed: int) -> Path:
    """``runs/<scenario>-<YYYYmmdd-HHMMSS>-s<seed>``, with ``-2``, ``-3``, ... appended when
    a run of the same scenario and seed started in the same second."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", sc.name) or "scenario"
    base = Path("runs") / f"{name}-{stamp}-s{seed}"
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


def run(args: argparse.Namespace) -> int:
    import torch

    if args.threads < 1:
        raise UserError(f"--threads must be a positive integer, got {args.threads}")
    torch.set_num_threads(args.threads)
    resumes_mappo = (args.resume is not None and RunDirectory(args.resume).is_run
                     and RunDirectory(args.resume).config().get("algo") in ("mappo", "ippo"))
    if getattr(args, "algo", None) in ("mappo", "ippo") or resumes_mappo:  # extra [torchrl]
        from acas_marl.training.mappo_run import run_mappo

        return run_mappo(args)
    if args.resume is not None:
        return _resume(args)
    settings = _resolve_settings(args)
    sc: Scenario = settings["scenario"]
    run_dir = args.out if args.out is not None else _default_run_dir(sc, settings["seed"])
    record = RunDirectory(run_dir)
    if record.is_run:
        raise UserError(f"--out {run_dir}: already holds a run; use --resume {run_dir} to "
                        "continue it, or choose another directory")
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {run_dir}: cannot create it ({exc.strerror})") from None
    scenario_file = record.save_scenario(sc)
    config = {
        "command": _command_line(),
        "argv": sys.argv,
        "cwd": os.getcwd(),
        "env_id": ENV_ID,
        "scenario": settings["scenario_arg"],
        "algo": settings["algo"],
        "init_policy": settings["init_policy"],
        "scenario_name": sc.name,
        "scenario_file": scenario_file.name,
        "heading_encoding": sc.observation.heading_encoding,
        "steps": settings["steps"],
        "n_envs": settings["n_envs"],
        "seed": settings["seed"],
        "vec": settings["vec"],
        "timeout": settings["timeout"],
        "normalize_reward": settings["normalize_reward"],
        "hyperparams_file": settings["hyperparams_file"],
        "hyperparams": settings["hyperparams"],
        "ppo_kwargs": {k: repr(v) if callable(v) else v
                       for k, v in settings["ppo_kwargs"].items()},
        "eval_freq": settings["eval_freq"],
        "eval_episodes": settings["eval_episodes"],
        "eval_seeds": "acas_marl.seeding.callback_seeds(seed, n, start) (episode counter "
                      "over the run)",
        "checkpoint_freq": settings["checkpoint_freq"],
        "select_seeds": None if settings["select"] is None else
        "acas_marl.training.selection.validation_seeds(seed, select.episodes)",
        "threads": args.threads,
        "versions": package_versions(),
        "platform": platform.platform(),
        "started": _dt.datetime.now().isoformat(timespec="seconds"),
    }
    record.write_config(config)
    env = make_train_env(sc, settings["n_envs"], settings["vec"], settings["timeout"],
                         settings["normalize_reward"],
                         float(settings["ppo_kwargs"].get("gamma", 0.99)))
    model = build_model(settings["algo"], env, settings["seed"], run_dir,
                        settings["ppo_kwargs"], settings["hyperparams"],
                        f"--hyperparams {settings['hyperparams_file']}")
    if settings["init_model"] is not None:
        warm_start(model, settings["init_model"], settings["init_policy"])
    state: dict[str, Any] = {"timesteps": 0, "best_mean_reward": None, "best_timesteps": None,
             "eval_episodes_done": 0, "last_checkpoint": None, "segments": []}
    _notices(model, settings["steps"], settings["eval_freq"])
    return _train(model, sc, run_dir, settings["seed"], settings["steps"], settings, state,
                  progress=not args.no_progress, reset_num_timesteps=True)


def _notices(model: Any, steps: int, eval_freq: int) -> None:
    """Say up front what a budget means: PPO learns from whole rollouts, and a run whose
    evaluations all lie beyond its end chooses no best model."""
    rollout = int(model.n_steps) * int(model.n_envs)
    if steps % rollout:
        print(f"acas-marl train: training stops at {steps} environment steps; PPO learns from "
              f"whole rollouts of {rollout} (n_steps {model.n_steps} x {model.n_envs} envs), so "
              f"the last {steps % rollout} steps are collected but not learned from"
              + (" (no update at all)" if steps < rollout else ""),
              file=sys.stderr)
    if eval_freq > steps:
        print(f"acas-marl train: --eval-freq {eval_freq} > --steps {steps}: no evaluation will "
              "run, so no best model is chosen (the run's policy is final_model.zip)",
              file=sys.stderr)


def _command_line() -> str:
    """The command as the user typed it (``acas-marl train ...`` for the console script and
    for ``python -m acas_marl.cli``)."""
    prog = Path(sys.argv[0]).name
    if prog in ("acas-marl", "cli.py", "__main__.py"):
        prog = "acas-marl"
    return shlex.join([prog, *sys.argv[1:]])


def _resume_config(record: RunDirectory, args: argparse.Namespace) -> dict[str, Any]:
    """The run's ``config.json`` with the options of ``--resume`` applied, every field that
    resuming reads checked (UserError naming the file and the field)."""
    config = record.config()
    where = str(record.file(CONFIG))
    settings = dict(config)
    for name in ("steps", "eval_freq", "eval_episodes", "checkpoint_freq"):
        if getattr(args, name) is not None:
            _positive("--" + name.replace("_", "-"), getattr(args, name))
            settings[name] = getattr(args, name)
    for name in ("steps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq"):
        _positive_int(settings.get(name), f"{where}: {name}")
    seed = config.get("seed")
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < TRAIN_SEED_LIMIT:
        raise UserError(f"{where}: seed must be an integer in [0, {TRAIN_SEED_LIMIT}), got "
                        f"{seed!r}")
    hp = config.get("hyperparams")
    if not isinstance(hp, dict):
        raise UserError(f"{where}: hyperparams must be a mapping, got {type(hp).__name__}")
    gamma = hp.get("gamma", 0.99)
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)):
        raise UserError(f"{where}: hyperparams.gamma must be a number, got {gamma!r}")
    if config.get("vec") not in VEC_MODES:
        raise UserError(f"{where}: vec must be 'dummy' or 'batched', got {config.get('vec')!r}")
    if config.get("timeout", "bootstrap") not in TIMEOUT_MODES:
        raise UserError(f"{where}: timeout must be one of {list(TIMEOUT_MODES)}, got "
                        f"{config.get('timeout')!r}")
    if not isinstance(config.get("normalize_reward", False), bool):
        raise UserError(f"{where}: normalize_reward must be true or false, got "
                        f"{config.get('normalize_reward')!r}")
    settings["normalize_reward"] = config.get("normalize_reward", False)
    return settings


def _resume_state(record: RunDirectory) -> dict[str, Any]:
    """The run's ``state.json``, the fields training continues from checked."""
    state = record.state()
    where = str(record.file(STATE))

    def count(key: str, value: Any, none: bool = False) -> None:
        if value is None and none:
            return
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise UserError(f"{where}: {key} must be a non-negative integer"
                            f"{' or null' if none else ''}, got {value!r}")

    count("eval_episodes_done", state.get("eval_episodes_done", 0))
    count("best_timesteps", state.get("best_timesteps"), none=True)
    best = state.get("best_mean_reward")
    if best is not None and (isinstance(best, bool) or not isinstance(best, (int, float))):
        raise UserError(f"{where}: best_mean_reward must be a number or null, got {best!r}")
    sel = state.get("best_selection")
    if sel is not None and not (isinstance(sel, list) and len(sel) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in sel)):
        raise UserError(f"{where}: best_selection must be null or [worst NMAC rate, mean GOAL], "
                        f"got {sel!r}")
    segments = state.get("segments", [])
    if not isinstance(segments, list):
        raise UserError(f"{where}: segments must be a list, got {type(segments).__name__}")
    for j, seg in enumerate(segments):
        if not isinstance(seg, dict):
            raise UserError(f"{where}: segments[{j}] must be a mapping")
        for key in ("start_timesteps", "end_timesteps"):
            count(f"segments[{j}].{key}", seg.get(key))
        wall = seg.get("wall_time_s")
        if isinstance(wall, bool) or not isinstance(wall, (int, float)) or wall < 0:
            raise UserError(f"{where}: segments[{j}].wall_time_s must be a number >= 0, got "
                            f"{wall!r}")
    state.setdefault("eval_episodes_done", 0)
    state.setdefault("best_mean_reward", None)
    state.setdefault("best_timesteps", None)
    state["segments"] = segments
    return state


def _load_newest(record: RunDirectory, env: Any, config: Mapping[str, Any]) -> tuple[Any, Path]:
    """The newest checkpoint that loads, and its path; each newer one skipped (cut short by a
    crash, corrupt, not of this run) is named on stderr with the reason.

    Raises:
        UserError: no checkpoint, or none loads (with the newest one's reason).
    """

    ckpts = record.checkpoints()
    if not ckpts:
        raise UserError(f"--resume {record.path}: no checkpoint to resume from")
    skipped: list[tuple[Path, UserError]] = []
    for ckpt in reversed(ckpts):
        try:  # no unpickling: docs/security.md
            model = load_checkpoint(ckpt, env, config, record.path)
        except UserError as exc:
            skipped.append((ckpt, exc))
            continue
        for bad, why in skipped:
            print(f"acas-marl train: skipping {bad.relative_to(record.path)}, it does not load: "
                  f"{why}", file=sys.stderr)
        return model, ckpt
    n = len(ckpts)
    raise UserError(f"--resume {record.path}: no checkpoint loads ({n} tried); the newest: "
                    f"{skipped[0][1]}")


def _resume(args: argparse.Namespace) -> int:
    run_dir: Path = args.resume
    for opt in ("scenario", "hyperparams", "n_envs", "seed", "heading_encoding", "vec", "timeout",
                "out", "algo"):
        if getattr(args, opt) is not None:
            raise UserError(f"--resume continues a run with its own settings; drop "
                            f"--{opt.replace('_', '-')}")
    record = RunDirectory(run_dir)
    if not record.is_run:
        raise UserError(f"--resume {run_dir}: not a training run directory (no config.json)")
    settings = _resume_config(record, args)
    state = _resume_state(record)
    sc = record.scenario()
    if not record.checkpoints():
        raise UserError(f"--resume {run_dir}: no checkpoint to resume from")
    steps, n_envs, seed = settings["steps"], settings["n_envs"], settings["seed"]
    env = make_train_env(sc, n_envs, settings["vec"], settings.get("timeout", "bootstrap"),
                         settings["normalize_reward"],
                         float(settings["hyperparams"].get("gamma", 0.99)))
    model, ckpt = _load_newest(record, env, settings)
    done = int(model.num_timesteps)
    if done >= steps:
        print(f"{run_dir}: already trained for {done} >= {steps} steps", file=sys.stderr)
        return 0
    # fresh encounter streams for the resumed segment, still in the training range
    reseed = int(np.random.SeedSequence([seed, done]).generate_state(1)[0])
    env.seed(reseed % (TRAIN_SEED_LIMIT - n_envs))
    model.set_random_seed(reseed)
    state["timesteps"] = done
    state["resumed_from"] = str(ckpt.relative_to(run_dir))
    print(f"resuming {run_dir} from {ckpt.name} at {done} steps", file=sys.stderr)
    return _train(model, sc, run_dir, seed, steps, settings, state,
                  progress=not args.no_progress, reset_num_timesteps=False)


def _train(
    model: Any, sc: Scenario, run_dir: Path, seed: int, steps: int, settings: Mapping[str, Any],
    state: dict[str, Any], progress: bool, reset_num_timesteps: bool,
) -> int:
    sel = settings.get("select")
    if sel is None:  # a resumed run: from its recorded hyperparameters
        sel = _selection(settings.get("hyperparams") or {}, sc, str(run_dir / CONFIG))
    selection = None if sel is None else (sel, family_scenarios(sel, sc),
                                          validation_seeds(seed, sel.episodes))
    monitor = make_monitor(
        run_dir, sc, seed, settings["eval_freq"], settings["eval_episodes"],
        settings["checkpoint_freq"], steps, state, progress, selection,
    )
    start_steps = int(model.num_timesteps)
    t0 = time.perf_counter()
    with stop_on_signals(monitor, "step"):
        # with reset_num_timesteps=False SB3 adds the steps already done
        model.learn(total_timesteps=steps - start_steps,
                    callback=monitor, tb_log_name="ppo", reset_num_timesteps=reset_num_timesteps)
    wall = time.perf_counter() - t0
    interrupted = monitor.stop_requested
    ckpt = monitor.checkpoint()
    done = int(model.num_timesteps)
    if not interrupted:
        save_model_atomic(model, run_dir / "final_model.zip")
    evaluated = state.get("best_timesteps") is not None
    if not evaluated:
        # no evaluation ran: nothing was chosen, so nothing is called best (the run's policy
        # is its final model, or its last checkpoint when interrupted: RunDirectory.policy)
        print("no evaluation ran before the end (--eval-freq "
              f"{settings['eval_freq']} > {done} steps): the run has no best model",
              file=sys.stderr)
    segment = {"start_timesteps": start_steps, "end_timesteps": done,
               "wall_time_s": round(wall, 2),
               "steps_per_s": round((done - start_steps) / wall, 1) if wall > 0 else None,
               "interrupted": interrupted}
    state["segments"] = [*state.get("segments", []), segment]
    state["timesteps"] = done
    state["last_checkpoint"] = str(ckpt.relative_to(run_dir))
    write_json_atomic(run_dir / "state.json", state)
    total_wall = sum(s["wall_time_s"] for s in state["segments"])
    write_json_atomic(run_dir / "train_summary.json", {
        "timesteps": done, "target_steps": steps, "complete": done >= steps,
        "wall_time_s": round(total_wall, 2),
        "steps_per_s": round(sum(s["end_timesteps"] - s["start_timesteps"]
                                 for s in state["segments"]) / total_wall, 1)
        if total_wall > 0 else None,
        "best_mean_reward": state["best_mean_reward"],
        "best_timesteps": state["best_timesteps"],
        **({"best_selection": {"worst_nmac": state["best_selection"][0],
                               "mean_goal": state["best_selection"][1]}}
           if state.get("best_selection") is not None else {}),
        "segments": state["segments"],
    })
    status = "interrupted" if interrupted else "finished"
    policy = run_dir / "best_model.zip" if evaluated else (ckpt if interrupted else
                                                         run_dir / "final_model.zip")
    what = "best model" if evaluated else "policy"
    print(f"{status} at {done} steps in {wall:.1f} s ({segment['steps_per_s']} steps/s); "
          f"{what}: {policy}", file=sys.stderr)
    return 130 if interrupted else 0

