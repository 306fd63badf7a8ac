"""``acas-marl train``: PPO on the single-agent env, the paper's protocol by default.

The paper (and NOTES.md): Stable-Baselines3 PPO with its default hyperparameters, 2^20 steps,
an evaluation of 10 episodes every 2^15 steps keeping the best policy. This command runs exactly
that unless told otherwise, and writes a run directory::

    RUN/config.json          scenario, hyperparameters, seed, command line, package versions
    RUN/scenario.yaml        the exact scenario (scenario.txt: its repr, without a YAML writer)
    RUN/evaluations.csv      timesteps, mean/std reward, mean length, goal/collision/timeout
    RUN/best_model.zip       the policy with the best mean evaluation reward so far
    RUN/checkpoints/         ckpt_<timesteps>.zip every --checkpoint-freq steps and at the end
    RUN/final_model.zip      the policy after the last step
    RUN/state.json           progress (timesteps, best reward, evaluations) for --resume
    RUN/train_summary.json   wall time, steps/s, outcome of the run
    RUN/tb/                  TensorBoard log

Models are written atomically (temporary file, then ``os.replace``), so Ctrl-C or SIGTERM
never leaves a half-written ``best_model.zip``: the first signal stops training at the next
step and saves a final checkpoint; a second one aborts at once.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime as _dt
import importlib
import importlib.util
import io
import json
import math
import os
import platform
import re
import shlex
import signal
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from acas_marl.errors import UserError
from acas_marl.gym_env import ENV_ID, AcasGymEnv
from acas_marl.scenario import Scenario, resolve_scenario
from acas_marl.seeding import TRAIN_SEED_LIMIT, callback_seeds

#: Hyperparameter files shipped with acas_marl, usable by name (``--hyperparams replication``).
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
#: The paper's protocol.
PAPER_STEPS = 2**20
PAPER_EVAL_FREQ = 2**15
PAPER_EVAL_EPISODES = 10
DEFAULT_CHECKPOINT_FREQ = 2**17

#: ``policy_kwargs.activation_fn`` by name (never imported or evaluated from a string).
ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "gelu", "silu", "selu", "sigmoid")
#: PPO constructor arguments a hyperparameter file may set.
PPO_KEYS = (
    "learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range",
    "clip_range_vf", "normalize_advantage", "ent_coef", "vf_coef", "max_grad_norm", "use_sde",
    "sde_sample_freq", "target_kl", "stats_window_size", "policy_kwargs",
)
#: Further keys of a hyperparameter file (rl-baselines3-zoo's names, and ``timeout``).
OTHER_KEYS = ("n_timesteps", "n_envs", "policy", "env_kwargs", "timeout", "normalize",
              "eval_episodes")
#: How PPO treats an episode that ran out of time (see :func:`timeout_is_terminal`).
TIMEOUT_MODES = ("bootstrap", "terminal")
#: ``policy_kwargs`` keys accepted (plain values only).
POLICY_KWARGS = ("net_arch", "activation_fn", "ortho_init", "log_std_init", "full_std",
                 "squash_output", "share_features_extractor")
#: ``env_kwargs`` keys: scenario fields to override.
ENV_KWARGS = ("observation", "reward", "dt", "t_episode", "max_cycles")


# -- arguments --------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=None,
                        help="scenario name or YAML path (default: paper)")
    parser.add_argument("--steps", type=int, default=None,
                        help=f"environment steps in total (default: {PAPER_STEPS} = 2^20, "
                             "or the hyperparameter file's n_timesteps)")
    parser.add_argument("--n-envs", type=int, default=None,
                        help="parallel training environments (default: 1, or the file's n_envs)")
    parser.add_argument("--seed", type=int, default=None,
                        help=f"training seed in [0, {TRAIN_SEED_LIMIT} - n_envs] (default: 0)")
    parser.add_argument("--hyperparams", type=Path, default=None, metavar="YAML",
                        help="PPO hyperparameters, rl-baselines3-zoo style: a mapping keyed by "
                             f"env id ({ENV_ID}) or a flat mapping, or the name of a shipped "
                             "file (replication: the shipped policy's settings; default: SB3's "
                             "defaults, as in the paper)")
    parser.add_argument("--heading-encoding", choices=("paper", "sincos"), default=None,
                        help="observation heading encoding (default: the scenario's; the "
                             "paper's is psi/360)")
    parser.add_argument("--timeout", choices=TIMEOUT_MODES, default=None,
                        help="episodes that run out of time: 'bootstrap' (SB3's default for "
                             "Gymnasium truncation: the value of the last state is added) or "
                             "'terminal' (no bootstrap: the 10 s limit is part of the task, as "
                             "in the paper's Gym env) (default: bootstrap, or the file's "
                             "timeout)")
    parser.add_argument("--vec", choices=("dummy", "batched"), default=None,
                        help="vectorisation: SB3 DummyVecEnv (default) or acas_marl's batched "
                             "VecEnv")
    parser.add_argument("--eval-freq", type=int, default=None,
                        help=f"evaluate every this many steps (default: {PAPER_EVAL_FREQ})")
    parser.add_argument("--eval-episodes", type=int, default=None,
                        help=f"episodes per evaluation (default: {PAPER_EVAL_EPISODES})")
    parser.add_argument("--checkpoint-freq", type=int, default=None,
                        help=f"checkpoint every this many steps (default: "
                             f"{DEFAULT_CHECKPOINT_FREQ})")
    parser.add_argument("--out", type=Path, default=None, metavar="RUN_DIR",
                        help="run directory (default: runs/<scenario>-<timestamp>-s<seed>)")
    parser.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                        help="continue the run in RUN_DIR from its last checkpoint, keeping its "
                             "timestep count (--steps may raise the total)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch CPU threads (default: 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


# -- hyperparameters --------------------------------------------------------------------------
def load_hyperparams(path: Path | None) -> dict[str, Any]:
    """The hyperparameter mapping of ``path``: the ``ENV_ID`` section of a zoo-style file, or
    the whole file when it is flat. Values stay YAML values (nothing is evaluated)."""
    if path is None:
        return {}
    import yaml

    path = resolve_hyperparams_path(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise UserError(f"--hyperparams {path}: cannot read it ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise UserError(f"--hyperparams {path}: not valid YAML ({exc})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UserError(f"--hyperparams {path}: expected a mapping, got {type(data).__name__}")
    known = set(PPO_KEYS) | set(OTHER_KEYS)
    if ENV_ID in data:
        data = data[ENV_ID]
        if not isinstance(data, dict):
            raise UserError(f"--hyperparams {path}: {ENV_ID}: expected a mapping")
    elif not set(data) <= known:
        raise UserError(
            f"--hyperparams {path}: unknown key(s) {sorted(set(data) - known)}; a file is either "
            f"keyed by env id ({ENV_ID!r}) or a flat mapping of {sorted(known)}"
        )
    unknown = sorted(set(data) - known)
    if unknown:
        raise UserError(f"--hyperparams {path}: unknown key(s) {unknown}; "
                        f"valid: {sorted(known)}")
    return dict(data)


def shipped_hyperparams() -> list[str]:
    """Names of the hyperparameter files shipped in ``acas_marl/hyperparams``."""
    return sorted(p.stem for p in HYPERPARAMS_DIR.glob("*.yaml"))


def resolve_hyperparams_path(path: Path | str) -> Path:
    """``path`` itself, or the shipped file of that name (``replication`` ->
    ``acas_marl/hyperparams/replication.yaml``) when no such file exists."""
    p = Path(path)
    if not p.exists() and p.suffix == "" and (HYPERPARAMS_DIR / f"{p}.yaml").is_file():
        return HYPERPARAMS_DIR / f"{p}.yaml"
    return p


def ppo_kwargs(hp: Mapping[str, Any], where: str = "hyperparameters") -> dict[str, Any]:
    """PPO constructor keyword arguments from a hyperparameter mapping, validated."""
    out: dict[str, Any] = {}
    policy = hp.get("policy", "MlpPolicy")
    if policy != "MlpPolicy":
        raise UserError(f"{where}: policy must be 'MlpPolicy', got {policy!r}")
    for key in PPO_KEYS:
        if key not in hp:
            continue
        value = hp[key]
        if key == "policy_kwargs":
            out[key] = _policy_kwargs(value, where)
        elif key in ("learning_rate", "clip_range", "clip_range_vf"):
            out[key] = _schedule(key, value, where, allow_none=key == "clip_range_vf")
        elif key in ("normalize_advantage", "use_sde"):
            if not isinstance(value, bool):
                raise UserError(f"{where}: {key} must be true or false, got {value!r}")
            out[key] = value
        elif key in ("n_steps", "batch_size", "n_epochs", "sde_sample_freq",
                     "stats_window_size"):
            if not isinstance(value, int) or isinstance(value, bool) or (
                value < 1 and key != "sde_sample_freq"
            ):
                raise UserError(f"{where}: {key} must be a positive integer, got {value!r}")
            out[key] = value
        else:
            if value is None and key == "target_kl":
                out[key] = None
                continue
            if not _is_number(value) or value < 0:
                raise UserError(f"{where}: {key} must be a non-negative number, got {value!r}")
            out[key] = float(value)
    return out


def _is_number(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def _schedule(key: str, value: Any, where: str, allow_none: bool = False) -> Any:
    """A number, or the zoo's ``lin_<x>`` (linear decay from x to 0 over training)."""
    if value is None and allow_none:
        return None
    if _is_number(value) and value > 0:
        return float(value)
    if isinstance(value, str):
        m = re.fullmatch(r"lin_([0-9.eE+-]+)", value.strip())
        if m:
            try:
                start = float(m.group(1))
            except ValueError:
                start = -1.0
            if math.isfinite(start) and start > 0:
                return _linear(start)
    raise UserError(f"{where}: {key} must be a positive number or 'lin_<number>', got {value!r}")


class _linear:  # noqa: N801 (a callable schedule, used like a function; picklable)
    def __init__(self, start: float) -> None:
        self.start = start

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.start

    def __repr__(self) -> str:
        return f"lin_{self.start}"


def _policy_kwargs(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise UserError(f"{where}: policy_kwargs must be a mapping (YAML, not a string), "
                        f"got {value!r}")
    unknown = sorted(set(value) - set(POLICY_KWARGS))
    if unknown:
        raise UserError(f"{where}: policy_kwargs: unknown key(s) {unknown}; "
                        f"valid: {list(POLICY_KWARGS)}")
    out = dict(value)
    if "activation_fn" in out:
        name = out["activation_fn"]
        if name not in ACTIVATIONS:
            raise UserError(f"{where}: policy_kwargs.activation_fn must be one of "
                            f"{list(ACTIVATIONS)}, got {name!r}")
        import torch.nn as nn

        classes = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU,
                   "gelu": nn.GELU, "silu": nn.SiLU, "selu": nn.SELU, "sigmoid": nn.Sigmoid}
        out["activation_fn"] = classes[name]
    if "net_arch" in out:
        arch = out["net_arch"]

        def layers(x: Any) -> bool:
            return isinstance(x, list) and all(
                isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in x
            )

        ok = layers(arch) or (
            isinstance(arch, dict) and set(arch) <= {"pi", "vf"} and all(
                layers(v) for v in arch.values()
            )
        )
        if not ok:
            raise UserError(f"{where}: policy_kwargs.net_arch must be a list of layer sizes or "
                            f"{{pi: [...], vf: [...]}}, got {arch!r}")
    for key in ("ortho_init", "full_std", "squash_output", "share_features_extractor"):
        if key in out and not isinstance(out[key], bool):
            raise UserError(f"{where}: policy_kwargs.{key} must be true or false")
    if "log_std_init" in out and not _is_number(out["log_std_init"]):
        raise UserError(f"{where}: policy_kwargs.log_std_init must be a number")
    return out


def apply_env_kwargs(sc: Scenario, env_kwargs: Any, where: str = "env_kwargs") -> Scenario:
    """``sc`` with the fields of a hyperparameter file's ``env_kwargs`` replaced."""
    if env_kwargs is None:
        return sc
    if not isinstance(env_kwargs, dict):
        raise UserError(f"{where} must be a mapping, got {env_kwargs!r}")
    unknown = sorted(set(env_kwargs) - set(ENV_KWARGS))
    if unknown:
        raise UserError(f"{where}: unknown key(s) {unknown}; valid: {list(ENV_KWARGS)}")
    overrides: dict[str, Any] = {}
    for key, value in env_kwargs.items():
        if key in ("observation", "reward"):
            current: Any = getattr(sc, key)
            if not isinstance(value, dict):
                raise UserError(f"{where}.{key} must be a mapping of "
                                f"{type(current).__name__} fields")
            fields = {f.name for f in dataclasses.fields(current)}
            bad = sorted(set(value) - fields)
            if bad:
                raise UserError(f"{where}.{key}: unknown field(s) {bad}; valid: {sorted(fields)}")
            overrides[key] = dataclasses.replace(current, **value)
        else:
            overrides[key] = value
    try:
        return sc.with_overrides(**overrides)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{where}: {exc}") from None


# -- evaluation during training ---------------------------------------------------------------
def run_episodes(
    predict: Callable[[np.ndarray], np.ndarray], env: AcasGymEnv, seeds: Any
) -> dict[str, Any]:
    """Fly one episode per reset seed with ``predict(obs) -> action``; rewards and outcomes."""
    returns: list[float] = []
    lengths: list[int] = []
    outcomes = {"goal": 0, "collision": 0, "timeout": 0}
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        total, n, done = 0.0, 0, False
        info: dict[str, Any] = {}
        while not done:
            obs, r, term, trunc, info = env.step(predict(obs))
            total += r
            n += 1
            done = term or trunc
        returns.append(total)
        lengths.append(n)
        outcomes[str(info["outcome"])] += 1
    return {"returns": np.asarray(returns), "lengths": np.asarray(lengths), **outcomes}


def model_predictor(model: Any) -> Callable[[np.ndarray], np.ndarray]:
    """Deterministic actions of an SB3 model, one observation at a time."""

    def predict(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(obs, deterministic=True)
        return np.asarray(action)

    return predict


# -- run directory ----------------------------------------------------------------------------
def save_model_atomic(model: Any, path: Path) -> None:
    """``model.save`` to ``path`` through a temporary file and ``os.replace``."""
    buf = io.BytesIO()
    model.save(buf)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(buf.getvalue())
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json_atomic(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    os.replace(tmp, path)


def package_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    import acas_marl

    out = {"python": platform.python_version(), "acas_marl": acas_marl.__version__}
    for dist in ("stable-baselines3", "torch", "gymnasium", "pettingzoo", "numpy", "numba"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:  # pragma: no cover
            out[dist] = "not installed"
    return out


def save_scenario_copy(sc: Scenario, run_dir: Path) -> Path:
    """Write the exact scenario into the run directory (YAML when acas_marl can write it)."""
    try:
        from acas_marl import scenario_io

        save = getattr(scenario_io, "save_scenario", None)
    except ImportError:  # pragma: no cover
        save = None
    if save is not None:
        path = run_dir / "scenario.yaml"
        save(sc, path)
        return path
    path = run_dir / "scenario.txt"
    path.write_text(repr(sc) + "\n")
    return path


EVAL_FIELDS = ("timesteps", "mean_reward", "std_reward", "mean_length", "goal", "collision",
               "timeout", "best")


# -- the callback -----------------------------------------------------------------------------
def make_monitor(
    run_dir: Path,
    eval_env: AcasGymEnv,
    seed: int,
    eval_freq: int,
    eval_episodes: int,
    checkpoint_freq: int,
    total_steps: int,
    state: dict[str, Any],
    progress: bool,
) -> Any:
    """The SB3 callback of a run: an evaluation of ``eval_episodes`` episodes every
    ``eval_freq`` steps keeping the best model, checkpoints, the progress bar, and the stop flag
    that SIGINT/SIGTERM set (SB3 is imported only here, when training)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _Monitor(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.stop_requested = False
            self.state = state
            self.bar: Any = None

        def _on_training_start(self) -> None:
            t = self.num_timesteps
            self.next_eval = (t // eval_freq + 1) * eval_freq
            self.next_ckpt = (t // checkpoint_freq + 1) * checkpoint_freq
            self.last_bar = t
            if progress:
                from tqdm import tqdm

                self.bar = tqdm(total=total_steps, initial=t, unit="step", dynamic_ncols=True,
                                desc="train", smoothing=0.05)

        def _on_step(self) -> bool:
            t = self.num_timesteps
            if self.bar is not None and t - self.last_bar >= 1024:
                self.bar.update(t - self.last_bar)
                self.last_bar = t
            if t >= self.next_eval:
                self.next_eval += eval_freq
                self.evaluate()
            if t >= self.next_ckpt:
                self.next_ckpt += checkpoint_freq
                self.checkpoint()
            return not self.stop_requested

        def evaluate(self) -> None:
            st = self.state
            seeds = callback_seeds(seed, eval_episodes, st["eval_episodes_done"])
            res = run_episodes(model_predictor(self.model), eval_env, seeds)
            st["eval_episodes_done"] += eval_episodes
            mean = float(res["returns"].mean())
            best = st["best_mean_reward"] is None or mean > st["best_mean_reward"]
            if best:
                st["best_mean_reward"] = mean
                st["best_timesteps"] = self.num_timesteps
                save_model_atomic(self.model, run_dir / "best_model.zip")
            row = {
                "timesteps": self.num_timesteps, "mean_reward": mean,
                "std_reward": float(res["returns"].std()),
                "mean_length": float(res["lengths"].mean()), "goal": res["goal"],
                "collision": res["collision"], "timeout": res["timeout"], "best": int(best),
            }
            path = run_dir / "evaluations.csv"
            new = not path.exists()
            with open(path, "a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=EVAL_FIELDS)
                if new:
                    w.writeheader()
                w.writerow(row)
            for key in ("mean_reward", "mean_length", "goal", "collision"):
                self.logger.record(f"eval/{key}", row[key])
            self.logger.dump(self.num_timesteps)
            st["timesteps"] = self.num_timesteps
            write_json_atomic(run_dir / "state.json", st)
            if self.bar is not None:
                self.bar.set_postfix(eval=f"{mean:.0f}", goal=f"{res['goal']}/{eval_episodes}",
                                     refresh=False)

        def checkpoint(self) -> Path:
            ckpt_dir = run_dir / "checkpoints"
            ckpt_dir.mkdir(exist_ok=True)
            path = ckpt_dir / f"ckpt_{self.num_timesteps:09d}.zip"
            save_model_atomic(self.model, path)
            self.state["timesteps"] = self.num_timesteps
            self.state["last_checkpoint"] = str(path.relative_to(run_dir))
            write_json_atomic(run_dir / "state.json", self.state)
            return path

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.update(self.num_timesteps - self.last_bar)
                self.bar.close()

    return _Monitor()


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
    normalize = _normalize_option(hp.get("normalize", False), where)
    timeout = args.timeout if args.timeout is not None else hp.get("timeout", "bootstrap")
    if timeout not in TIMEOUT_MODES:
        raise UserError(f"{where}: timeout must be one of {list(TIMEOUT_MODES)}, "
                        f"got {timeout!r}")
    scenario_name = args.scenario if args.scenario is not None else "paper"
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
    return {
        "scenario": sc, "scenario_arg": scenario_name, "steps": steps, "n_envs": n_envs,
        "seed": seed, "hyperparams_file": None if args.hyperparams is None
        else str(args.hyperparams), "hyperparams": hp, "ppo_kwargs": kwargs,
        "vec": args.vec or "dummy", "timeout": timeout, "normalize_reward": normalize,
        "eval_freq": args.eval_freq or PAPER_EVAL_FREQ,
        "eval_episodes": args.eval_episodes or _positive_int(
            hp.get("eval_episodes", PAPER_EVAL_EPISODES), f"{where}: eval_episodes"),
        "checkpoint_freq": args.checkpoint_freq or DEFAULT_CHECKPOINT_FREQ,
    }


def timeout_is_terminal(venv: Any) -> Any:
    """Wrap an SB3 VecEnv so that PPO treats running out of time as a true end of episode.

    SB3 bootstraps a truncated episode (``info["TimeLimit.truncated"]``) with the value of its
    last observation, right for a time limit outside the task. Here the limit is part of the
    task: the observation holds t / T_episode, the shaping reward's d_t reaches 0 at T_episode,
    and nothing follows it. With bootstrapping the critic's value of the final state is never
    anchored, so a long discount horizon can make circling until the timeout look as good as
    reaching the goal. The paper's Gym env (old API) ended the episode with ``done=True``.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class TimeoutIsTerminal(VecEnvWrapper):
        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            for info in infos:
                if info.get("TimeLimit.truncated"):
                    info["TimeLimit.truncated"] = False
            return obs, rewards, dones, infos

    return TimeoutIsTerminal(venv)


def _normalize_option(value: Any, where: str) -> bool:
    """The zoo's ``normalize``: here only the reward may be normalised (the env already scales
    its observations, and a policy must run without training statistics)."""
    if value is False or value is None:
        return False
    if isinstance(value, dict):
        bad = sorted(set(value) - {"norm_obs", "norm_reward"})
        if bad:
            raise UserError(f"{where}: normalize: unknown key(s) {bad}; valid: norm_reward")
        if value.get("norm_obs", False):
            raise UserError(f"{where}: normalize: norm_obs is not supported (the env already "
                            "normalises observations; a policy must run without training "
                            "statistics); use {norm_reward: true}")
        flag = value.get("norm_reward", False)
        if isinstance(flag, bool):
            return flag
    raise UserError(f"{where}: normalize must be {{norm_reward: true}} or false, got {value!r}")


def make_train_env(sc: Scenario, n_envs: int, vec: str, timeout: str = "bootstrap",
                   normalize_reward: bool = False, gamma: float = 0.99) -> Any:
    """The training VecEnv (:func:`_make_vec`); ``timeout="terminal"`` wraps it in
    :func:`timeout_is_terminal`, ``normalize_reward`` in SB3's ``VecNormalize`` (rewards
    scaled by the running standard deviation of the ``gamma``-discounted return; observations
    untouched, so the saved policy needs no statistics)."""
    venv = _make_vec(sc, n_envs, vec)
    if timeout == "terminal":
        venv = timeout_is_terminal(venv)
    if normalize_reward:
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=gamma)
    return venv


def _make_vec(sc: Scenario, n_envs: int, vec: str) -> Any:
    """``n_envs`` single-agent envs (SB3 Monitor-wrapped for episode
    statistics) in a DummyVecEnv, or acas_marl's batched VecEnv. A scenario with several
    learning aircraft trains one shared policy for all of them: ``n_envs`` copies of its
    parallel env, one slot per learning aircraft (:func:`acas_marl.marl.make_marl_vec_env`)."""
    if len(sc.learning_agents) > 1:
        if vec == "batched":
            raise UserError(f"--vec batched trains one learning aircraft; scenario {sc.name!r} "
                            f"has {len(sc.learning_agents)}: use --vec dummy")
        from acas_marl.marl import make_marl_vec_env

        return make_marl_vec_env(sc, n_copies=n_envs)
    if vec == "batched":
        if importlib.util.find_spec("acas_marl.vec_env") is None:
            raise UserError("--vec batched needs acas_marl.vec_env, which this installation "
                            "lacks; use --vec dummy")
        module = importlib.import_module("acas_marl.vec_env")
        cls = getattr(module, "BatchedVecEnv", None)
        if cls is None:
            raise UserError("--vec batched: acas_marl.vec_env has no BatchedVecEnv")

        return cls(sc, n_envs=n_envs)  # it writes Monitor-style episode infos itself
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def factory() -> Any:
        return Monitor(AcasGymEnv(sc))

    return DummyVecEnv([factory] * n_envs)


def _default_run_dir(sc: Scenario, seed: int) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", sc.name) or "scenario"
    return Path("runs") / f"{name}-{stamp}-s{seed}"


def _last_checkpoint(run_dir: Path) -> Path | None:
    ckpts = sorted((run_dir / "checkpoints").glob("ckpt_*.zip"))
    return ckpts[-1] if ckpts else None


def run(args: argparse.Namespace) -> int:
    import torch

    if args.threads < 1:
        raise UserError(f"--threads must be a positive integer, got {args.threads}")
    torch.set_num_threads(args.threads)
    if args.resume is not None:
        return _resume(args)
    settings = _resolve_settings(args)
    sc: Scenario = settings["scenario"]
    run_dir = args.out if args.out is not None else _default_run_dir(sc, settings["seed"])
    if (run_dir / "config.json").exists():
        raise UserError(f"--out {run_dir}: already holds a run; use --resume {run_dir} to "
                        "continue it, or choose another directory")
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {run_dir}: cannot create it ({exc.strerror})") from None
    scenario_file = save_scenario_copy(sc, run_dir)
    config = {
        "command": _command_line(),
        "argv": sys.argv,
        "cwd": os.getcwd(),
        "env_id": ENV_ID,
        "scenario": settings["scenario_arg"],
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
        "threads": args.threads,
        "versions": package_versions(),
        "platform": platform.platform(),
        "started": _dt.datetime.now().isoformat(timespec="seconds"),
    }
    write_json_atomic(run_dir / "config.json", config)
    from stable_baselines3 import PPO

    env = make_train_env(sc, settings["n_envs"], settings["vec"], settings["timeout"],
                         settings["normalize_reward"],
                         float(settings["ppo_kwargs"].get("gamma", 0.99)))
    model = PPO("MlpPolicy", env, seed=settings["seed"], device="cpu",
                tensorboard_log=str(run_dir / "tb"), **settings["ppo_kwargs"])
    state: dict[str, Any] = {"timesteps": 0, "best_mean_reward": None, "best_timesteps": None,
             "eval_episodes_done": 0, "last_checkpoint": None, "segments": []}
    return _train(model, sc, run_dir, settings["seed"], settings["steps"], settings, state,
                  progress=not args.no_progress, reset_num_timesteps=True)


def _command_line() -> str:
    """The command as the user typed it (``acas-marl train ...`` for the console script and
    for ``python -m acas_marl.cli``)."""
    prog = Path(sys.argv[0]).name
    if prog in ("acas-marl", "cli.py", "__main__.py"):
        prog = "acas-marl"
    return shlex.join([prog, *sys.argv[1:]])


def _run_scenario(run_dir: Path, config: Mapping[str, Any]) -> Scenario:
    """The exact scenario of a run: its saved copy, or rebuilt from the recorded settings."""
    if config.get("scenario_file") == "scenario.yaml":
        from acas_marl.scenario_io import load_scenario

        return load_scenario(run_dir / "scenario.yaml")
    sc = resolve_scenario(config["scenario"])
    sc = apply_env_kwargs(sc, config["hyperparams"].get("env_kwargs"))
    return sc.with_overrides(observation=dataclasses.replace(
        sc.observation, heading_encoding=config["heading_encoding"]))


def _resume(args: argparse.Namespace) -> int:
    from stable_baselines3 import PPO

    run_dir: Path = args.resume
    for opt in ("scenario", "hyperparams", "n_envs", "seed", "heading_encoding", "vec", "timeout",
                "out"):
        if getattr(args, opt) is not None:
            raise UserError(f"--resume continues a run with its own settings; drop "
                            f"--{opt.replace('_', '-')}")
    try:
        config = json.loads((run_dir / "config.json").read_text())
        state = json.loads((run_dir / "state.json").read_text())
        sc = _run_scenario(run_dir, config)
    except (OSError, ValueError, KeyError) as exc:
        raise UserError(f"--resume {run_dir}: not a training run directory ({exc})") from None
    ckpt = _last_checkpoint(run_dir)
    if ckpt is None:
        raise UserError(f"--resume {run_dir}: no checkpoint to resume from")
    steps = args.steps if args.steps is not None else config["steps"]
    _positive("--steps", steps)
    settings = dict(config)
    for name in ("eval_freq", "eval_episodes", "checkpoint_freq"):
        if getattr(args, name) is not None:
            _positive("--" + name.replace("_", "-"), getattr(args, name))
            settings[name] = getattr(args, name)
    env = make_train_env(sc, config["n_envs"], config["vec"],
                         config.get("timeout", "bootstrap"), config.get("normalize_reward", False),
                         float(config["hyperparams"].get("gamma", 0.99)))
    model = PPO.load(ckpt, env=env, device="cpu")
    done = int(model.num_timesteps)
    if done >= steps:
        print(f"{run_dir}: already trained for {done} >= {steps} steps", file=sys.stderr)
        return 0
    # fresh encounter streams for the resumed segment, still in the training range
    reseed = int(np.random.SeedSequence([config["seed"], done]).generate_state(1)[0])
    env.seed(reseed % (TRAIN_SEED_LIMIT - config["n_envs"]))
    model.set_random_seed(reseed)
    state["timesteps"] = done
    state["resumed_from"] = str(ckpt.relative_to(run_dir))
    print(f"resuming {run_dir} from {ckpt.name} at {done} steps", file=sys.stderr)
    return _train(model, sc, run_dir, config["seed"], steps, settings, state,
                  progress=not args.no_progress, reset_num_timesteps=False)


def _train(
    model: Any, sc: Scenario, run_dir: Path, seed: int, steps: int, settings: Mapping[str, Any],
    state: dict[str, Any], progress: bool, reset_num_timesteps: bool,
) -> int:
    if len(sc.learning_agents) > 1:  # all learning aircraft fly the policy being trained
        from acas_marl.marl import JointEvalEnv

        eval_env: Any = JointEvalEnv(sc)
    else:
        eval_env = AcasGymEnv(sc)
    monitor = make_monitor(
        run_dir, eval_env, seed, settings["eval_freq"], settings["eval_episodes"],
        settings["checkpoint_freq"], steps, state, progress,
    )
    signals = {"n": 0}

    def handler(signum: int, frame: FrameType | None) -> None:
        signals["n"] += 1
        monitor.stop_requested = True
        if signals["n"] > 1:
            raise KeyboardInterrupt
        print(f"\nacas-marl train: {signal.Signals(signum).name}: stopping after this step "
              "(again to abort)", file=sys.stderr)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    start_steps = int(model.num_timesteps)
    t0 = time.perf_counter()
    try:
        # with reset_num_timesteps=False SB3 adds the steps already done
        model.learn(total_timesteps=steps - start_steps,
                    callback=monitor, tb_log_name="ppo", reset_num_timesteps=reset_num_timesteps)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    wall = time.perf_counter() - t0
    interrupted = monitor.stop_requested
    ckpt = monitor.checkpoint()
    done = int(model.num_timesteps)
    if not interrupted:
        save_model_atomic(model, run_dir / "final_model.zip")
    if not (run_dir / "best_model.zip").exists():
        # no evaluation happened yet (tiny budgets, early stop): the latest policy is the best
        save_model_atomic(model, run_dir / "best_model.zip")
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
        "best_timesteps": state["best_timesteps"], "segments": state["segments"],
    })
    status = "interrupted" if interrupted else "finished"
    print(f"{status} at {done} steps in {wall:.1f} s ({segment['steps_per_s']} steps/s); "
          f"best model: {run_dir / 'best_model.zip'}", file=sys.stderr)
    return 130 if interrupted else 0

