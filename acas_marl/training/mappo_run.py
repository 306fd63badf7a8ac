"""``acas-marl train --algo mappo|ippo``: a MAPPO / IPPO run (:mod:`acas_marl.training.mappo`)
written to a run directory.

The directory holds ``config.json`` (command, scenario, seed, every hyperparameter, package
versions), ``scenario.yaml`` (the exact scenario), ``tb/`` (TensorBoard scalars per
iteration), ``evaluations.csv`` (one row per evaluation), ``best_policy.mappo.zip`` (rewritten
atomically at each new best evaluation, so a killed run keeps its best model),
``final_policy.mappo.zip``, ``checkpoint.mappo.pt`` (rewritten atomically after every
iteration: networks, optimizer, generator states and the iteration count, read back with
``torch.load(weights_only=True)``) and ``state.json`` (iterations, agent steps, the best
evaluation, one segment per start or resume with its wall time). Policy files are those of
:func:`acas_marl.training.mappo.save_policy`: loading one never runs its code.

SIGINT or SIGTERM stops the run after the current iteration (a second one aborts at once);
``acas-marl train --resume RUN_DIR`` continues it from its checkpoint with the run's own
settings (``--steps`` may raise the total). The resumed segment continues the networks,
optimizer and generators exactly, but starts fresh encounters (those in flight at the
checkpoint are not stored), drawn from a stream of its own: its curve is the uninterrupted
run's in distribution, not sample for sample (as SB3 training's resume).

An evaluation flies ``eval_episodes`` encounters (seeds ``EVAL_SEED + k``, the same in every
evaluation) with the actor's deterministic action (``tanh`` of its mean) and scores the
fraction of encounters in which every learning aircraft reached its goal, then the mean
return.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict.nn import InteractionType, set_interaction_type

from acas_marl.errors import UserError
from acas_marl.run_record import (
    MAPPO_BEST,
    MAPPO_FINAL,
    TENSORBOARD,
    RunDirectory,
    package_versions,
    write_json_atomic,
)
from acas_marl.sim.core import COLLISION, GOAL
from acas_marl.sim.scenario_io import resolve_scenario
from acas_marl.torchrl import AcasTorchRLEnv
from acas_marl.training.hyperparams import HYPERPARAMS_DIR, resolve_hyperparams_path
from acas_marl.training.mappo import (
    IterationStats,
    MappoConfig,
    MappoTrainer,
    config_from_mapping,
    save_policy,
)
from acas_marl.training.signals import stop_on_signals

BEST = MAPPO_BEST
FINAL = MAPPO_FINAL
CHECKPOINT = "checkpoint.mappo.pt"
EVAL_SEED = 10**9  # evaluation encounters' seeds: EVAL_SEED + k, apart from training's
#: Keys of a MAPPO hyperparameter file besides :class:`MappoConfig`'s fields.
RUN_KEYS = ("scenario", "eval_every", "eval_episodes", "env_kwargs", "init_policy")


def load_mappo_hyperparams(path: Path | None) -> dict[str, Any]:
    """The mapping of a MAPPO hyperparameter file (default: the shipped ``mappo.yaml``)."""
    import yaml

    path = resolve_hyperparams_path(path) if path is not None else HYPERPARAMS_DIR / "mappo.yaml"
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise UserError(f"--hyperparams {path}: cannot read it as YAML "
                        f"({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise UserError(f"--hyperparams {path}: expected a mapping")
    return dict(data)


def evaluate(trainer: MappoTrainer, episodes: int, **overrides: Any) -> dict[str, float]:
    """Deterministic actor on ``episodes`` fixed encounters: the fraction with every agent at
    its goal, with any collision, and the mean agent return."""
    env = AcasTorchRLEnv(trainer.env.scenario, num_envs=episodes, seed=EVAL_SEED)
    td = env.reset()
    ret = torch.zeros(episodes, len(env.agents))
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        for _ in range(env.scenario.max_steps + 1):
            trainer.actor(td)
            out = env.step(td)["next"]
            ret += out["agents", "reward"][..., 0]
            if out["done"].all():
                break
            td = out
    status = env.core.status[:, env.learners]
    return {"all_goal": float(np.mean((status == GOAL).all(1))),
            "any_collision": float(np.mean((status == COLLISION).any(1))),
            "mean_return": float(ret.mean())}


def selection_score(ev: Mapping[str, float]) -> tuple[float, float, float]:
    """What the best policy is kept by, compared as a tuple: the fraction of encounters with
    every agent at its goal, then the fewest with a collision, then the mean return.

    Computed from an evaluation's record (``state.json``'s ``best`` holds one), so a resumed
    run compares its new evaluations with its best by the same rule."""
    return (float(ev["all_goal"]), -float(ev["any_collision"]), float(ev["mean_return"]))


def _atomic_policy(trainer: MappoTrainer, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    save_policy(tmp, trainer.arch, trainer.actor, trainer.critic)
    os.replace(tmp, path)


def save_checkpoint(trainer: MappoTrainer, path: Path) -> None:
    """:meth:`MappoTrainer.checkpoint` to ``path``, atomically (a kill leaves the old one)."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(trainer.checkpoint(), tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """A checkpoint of :func:`save_checkpoint`, read without unpickling
    (``torch.load(weights_only=True)``); UserError when it cannot be read."""
    import pickle

    try:
        state = torch.load(path, weights_only=True)
    except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise UserError(f"{path}: cannot read the MAPPO checkpoint: {first}") from None
    if not isinstance(state, dict):
        raise UserError(f"{path}: not a MAPPO checkpoint")
    return state


def _iterations(hp: dict[str, Any], steps: int | None) -> MappoConfig:
    """The config of ``hp``; ``steps`` (encounter steps, as SB3 counts timesteps) sets the
    number of iterations."""
    try:
        cfg = config_from_mapping(hp)
        if steps is not None:
            per = cfg.num_envs * cfg.rollout_steps
            cfg = config_from_mapping({**hp, "iterations": max(1, math.ceil(steps / per))})
    except ValueError as exc:
        raise UserError(f"--hyperparams: {exc}") from None
    return cfg


def warm_start(trainer: MappoTrainer, path: Path) -> None:
    """Start ``trainer``'s actor (and its critic, where the shapes agree) from the MAPPO
    policy file ``path`` (``init_policy:`` in the hyperparameter file): e.g. a policy trained
    first on an easier version of the scenario. UserError when the actors do not fit."""
    from acas_marl.training.mappo import load_policy

    arch, actor, critic = load_policy(path)
    if int(arch["obs_dim"]) != int(trainer.arch["obs_dim"]):
        raise UserError(f"init_policy {path}: observations of size {arch['obs_dim']}, the run's "
                        f"are {trainer.arch['obs_dim']}")
    try:
        trainer.actor.load_state_dict(actor.state_dict())
    except RuntimeError as e:
        raise UserError(f"init_policy {path}: its actor does not fit the run's: "
                        f"{str(e).splitlines()[0]}") from None
    if arch == trainer.arch:
        trainer.critic.load_state_dict(critic.state_dict())


def is_mappo_run(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a MAPPO / IPPO run (its config.json names the algorithm)."""
    record = RunDirectory(run_dir)
    return record.is_run and record.config().get("algo") in ("mappo", "ippo")


def run_mappo(args: argparse.Namespace) -> int:
    """Train as ``args`` say (``acas-marl train`` options) and write the run directory, or
    continue the run of ``args.resume``."""
    if args.resume is not None:
        return _resume(args)
    hp = load_mappo_hyperparams(args.hyperparams)
    run = {k: hp.pop(k) for k in RUN_KEYS if k in hp}
    hp["algo"] = args.algo
    if args.n_envs is not None:
        hp["num_envs"] = args.n_envs
    cfg = _iterations(hp, args.steps)
    scenario_arg = args.scenario or run.get("scenario", "cooperative_pair")
    env_kwargs = dict(run.get("env_kwargs") or {})
    sc = resolve_scenario(scenario_arg, env_kwargs)
    seed = 0 if args.seed is None else int(args.seed)
    # "{seed}" in init_policy's path stands for the run's seed
    init = str(run["init_policy"]).format(seed=seed) if run.get("init_policy") else None
    if init is not None and not Path(init).is_file():
        raise UserError(f"init_policy {init}: no such policy file")
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = Path(args.out or f"runs/{sc.name}-{args.algo}-{stamp}-s{seed}")
    record = RunDirectory(run_dir)
    if record.is_run:
        raise UserError(f"--out {run_dir}: already holds a run; use --resume {run_dir} to "
                        "continue it, or choose another directory")
    run_dir.mkdir(parents=True, exist_ok=True)
    record.save_scenario(sc)
    eval_every = int(run.get("eval_every", 10))
    eval_episodes = int(args.eval_episodes or run.get("eval_episodes", 256))
    record.write_config({
        "init_policy": init,
        "command": " ".join(sys.argv), "argv": sys.argv, "cwd": os.getcwd(),
        "algo": args.algo, "scenario": scenario_arg, "scenario_name": sc.name,
        "scenario_file": "scenario.yaml", "seed": seed, "hyperparams": dict(
            vars(cfg), hidden=list(cfg.hidden)), "eval_every": eval_every,
        "eval_episodes": eval_episodes, "eval_seeds": f"{EVAL_SEED} + k",
        "threads": 1, "versions": package_versions(),
        "started": _dt.datetime.now().isoformat(timespec="seconds")})
    trainer = MappoTrainer(sc, cfg, seed=seed)
    if init is not None:
        warm_start(trainer, Path(init))
    state: dict[str, Any] = {"iterations": 0, "agent_steps": 0, "best": None,
                             "segments": []}
    return _train(trainer, record, state, eval_every, eval_episodes)


def _resume(args: argparse.Namespace) -> int:
    run_dir = Path(args.resume)
    for opt in ("scenario", "hyperparams", "n_envs", "seed", "out", "algo"):
        if getattr(args, opt, None) is not None:
            raise UserError(f"--resume continues a run with its own settings; drop "
                            f"--{opt.replace('_', '-')}")
    record = RunDirectory(run_dir)
    if not record.is_run:
        raise UserError(f"--resume {run_dir}: not a training run directory (no config.json)")
    config = record.config()
    where = record.file("config.json")
    hp = config.get("hyperparams")
    if not isinstance(hp, dict):
        raise UserError(f"{where}: hyperparams must be a mapping")
    cfg = _iterations(dict(hp), args.steps)
    seed = config.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise UserError(f"{where}: seed must be a non-negative integer, found {seed!r}")
    ckpt_path = record.file(CHECKPOINT)
    if not ckpt_path.is_file():
        raise UserError(f"--resume {run_dir}: no {CHECKPOINT} to resume from")
    ckpt = load_checkpoint(ckpt_path)
    state = record.state()
    done = ckpt.get("iteration")
    if not isinstance(done, int) or state.get("iterations") != done:
        raise UserError(f"{record.file('state.json')}: iterations {state.get('iterations')!r} "
                        f"do not match the checkpoint's {done!r}")
    if done >= cfg.iterations:
        print(f"{run_dir}: already trained for {done} >= {cfg.iterations} iterations",
              file=sys.stderr)
        return 0
    # a fresh encounter stream for the resumed segment, apart from the first one's
    reseed = int(np.random.SeedSequence([seed, done]).generate_state(1)[0]) % (2**31 - 2**20)
    trainer = MappoTrainer(record.scenario(), cfg, seed=reseed)
    try:
        trainer.restore(ckpt)
    except (ValueError, KeyError, RuntimeError) as e:
        raise UserError(f"{ckpt_path}: does not fit the run: {str(e).splitlines()[0]}") from None
    config["hyperparams"] = dict(vars(cfg), hidden=list(cfg.hidden))
    record.write_config(config)
    print(f"resuming {run_dir} at iteration {done} of {cfg.iterations}", file=sys.stderr)
    return _train(trainer, record, state, int(config.get("eval_every", 10)),
                  int(args.eval_episodes or config.get("eval_episodes", 256)), reseed)


def _train(trainer: MappoTrainer, record: RunDirectory, state: dict[str, Any],
           eval_every: int, eval_episodes: int, encounter_seed: int | None = None) -> int:
    """The training loop of a new or resumed run: TensorBoard, evaluations, best policy,
    checkpoint after every iteration, SIGINT/SIGTERM handling, state.json."""
    from torch.utils.tensorboard import SummaryWriter

    cfg = trainer.cfg
    writer = SummaryWriter(str(record.file(TENSORBOARD)))
    evals = record.file("evaluations.csv")
    start = trainer.start_iteration
    start_steps = int(state["agent_steps"])
    t0 = time.perf_counter()

    def on_iteration(s: IterationStats) -> None:
        state["iterations"] = s.iteration + 1
        state["agent_steps"] += s.agent_steps
        for k in ("loss", "loss_objective", "loss_critic", "mean_return"):
            if math.isfinite(getattr(s, k)):
                writer.add_scalar(f"train/{k}", getattr(s, k), state["agent_steps"])
        writer.add_scalar("time/agent_steps_per_s",
                          (state["agent_steps"] - start_steps) / (time.perf_counter() - t0),
                          state["agent_steps"])
        if not (s.iteration + 1) % eval_every or s.iteration + 1 == cfg.iterations:
            ev = evaluate(trainer, eval_episodes)
            for k, v in ev.items():
                writer.add_scalar(f"eval/{k}", v, state["agent_steps"])
            new = not evals.exists()
            with evals.open("a", newline="") as f:
                w = csv.writer(f)
                if new:
                    w.writerow(["iteration", "agent_steps", *ev])
                w.writerow([s.iteration + 1, state["agent_steps"], *ev.values()])
            score = selection_score(ev)
            best = state.get("best")
            if best is None or score > selection_score(best):
                _atomic_policy(trainer, record.file(BEST))
                state["best"] = {"iteration": s.iteration + 1, **ev}
        save_checkpoint(trainer, record.file(CHECKPOINT))
        record.write_state(state)  # after the checkpoint: state.json never runs ahead of it

    try:
        with stop_on_signals(trainer, "iteration"):
            trainer.train(on_iteration)
    finally:
        writer.close()
    wall = time.perf_counter() - t0
    interrupted = trainer.stop_requested and state["iterations"] < cfg.iterations
    if not interrupted:
        _atomic_policy(trainer, record.file(FINAL))
    steps = state["agent_steps"] - start_steps
    state["segments"] = [*state.get("segments", []), {
        "start_iteration": start, "end_iteration": state["iterations"],
        "agent_steps": steps, "wall_time_s": round(wall, 2),
        "agent_steps_per_s": round(steps / wall, 1) if wall > 0 else None,
        "encounter_seed": encounter_seed, "interrupted": interrupted}]
    state["seconds"] = round(sum(g["wall_time_s"] for g in state["segments"]), 2)
    write_json_atomic(record.file("state.json"), state)
    status = "interrupted" if interrupted else "finished"
    print(f"{cfg.algo}: {status} at {state['iterations']} of {cfg.iterations} iterations, "
          f"{state['agent_steps']} agent steps ({steps / max(wall, 1e-9):.0f} agent-steps/s "
          f"this segment, {wall:.1f} s); best evaluation {state['best']}; run in "
          f"{record.path}")
    return 130 if interrupted else 0
