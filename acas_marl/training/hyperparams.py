"""Hyperparameter files, rl-baselines3-zoo style: read, validated, turned into PPO arguments.

Nothing in a file is evaluated: activation functions are named from a fixed list, schedules
are ``lin_<start>`` strings, and unknown keys are refused with the valid ones listed.
Besides PPO's own arguments a file may name its ``scenario``, a ``select`` rule for the best
model (:mod:`acas_marl.training.selection`) and an ``init_policy`` to start from
(:mod:`acas_marl.training.init_policy`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from acas_marl.envs.single_agent import ENV_ID
from acas_marl.errors import UserError
from acas_marl.sim.limits import finite, show

#: Hyperparameter files shipped with acas_marl, usable by name (``--hyperparams replication``).
HYPERPARAMS_DIR = Path(__file__).resolve().parent.parent / "hyperparams"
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
OTHER_KEYS = ("n_timesteps", "n_envs", "vec", "policy", "env_kwargs", "timeout", "normalize",
              "eval_episodes", "algo", "cost_limit", "lagrangian", "scenario", "select",
              "init_policy")
#: How PPO treats an episode that ran out of time (see :func:`timeout_is_terminal`).
TIMEOUT_MODES = ("bootstrap", "terminal")
#: Vectorisations of the training envs: SB3's DummyVecEnv or acas_marl's batched VecEnv.
VEC_MODES = ("dummy", "batched")
#: ``policy_kwargs`` keys accepted (plain values only).
POLICY_KWARGS = ("net_arch", "activation_fn", "ortho_init", "log_std_init", "full_std",
                 "squash_output", "share_features_extractor")



# -- hyperparameters --------------------------------------------------------------------------
def load_hyperparams(path: Path | None) -> dict[str, Any]:
    """The hyperparameter mapping of ``path``: the ``ENV_ID`` section of a zoo-style file, or
    the whole file when it is flat. Values stay YAML values (nothing is evaluated)."""
    if path is None:
        return {}
    import yaml

    path = resolve_hyperparams_path(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise UserError(f"--hyperparams {path}: cannot read it ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise UserError(
            f"--hyperparams {path}: not a text file (it is not UTF-8); expected a YAML file"
        ) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        detail = " ".join(str(exc).split())  # one line
        raise UserError(f"--hyperparams {path}: not valid YAML ({detail})") from None
    except RecursionError:
        raise UserError(f"--hyperparams {path}: not valid YAML (nested too deeply to read); "
                        "expected a mapping of hyperparameters") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise UserError(f"--hyperparams {path}: not valid YAML (cannot read a value: {exc})"
                        ) from None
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
        bad = sorted(map(str, set(data) - known))
        raise UserError(
            f"--hyperparams {path}: unknown key(s) {bad}; a file is either keyed by env id "
            f"({ENV_ID!r}) or a flat mapping of {sorted(known)}"
        )
    unknown = sorted(map(str, set(data) - known))
    if unknown:
        raise UserError(f"--hyperparams {path}: unknown key(s) {unknown}; "
                        f"valid: {sorted(known)}")
    return dict(data)


def shipped_hyperparams() -> list[str]:
    """Names of the hyperparameter files shipped in ``acas_marl/hyperparams``."""
    return sorted(p.stem for p in HYPERPARAMS_DIR.glob("*.yaml"))


def resolve_hyperparams_path(path: Path | str) -> Path:
    """``path`` itself, or the shipped file of that name (``replication`` ->
    ``acas_marl/hyperparams/replication.yaml``) when ``path`` is not a file (a folder of the
    same name in the working directory does not hide the shipped file)."""
    p = Path(path)
    if not p.is_file() and p.suffix == "" and (HYPERPARAMS_DIR / f"{p}.yaml").is_file():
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
                raise UserError(f"{where}: {key} must be true or false, got {show(value)}")
            out[key] = value
        elif key in ("n_steps", "batch_size", "n_epochs", "sde_sample_freq",
                     "stats_window_size"):
            low = -1 if key == "sde_sample_freq" else 1
            if not isinstance(value, int) or isinstance(value, bool) or not (
                low <= value <= MAX_INT
            ):
                what = "an integer >= -1" if low < 0 else "a positive integer"
                raise UserError(f"{where}: {key} must be {what} and at most {MAX_INT}, "
                                f"got {show(value)}")
            out[key] = value
        else:
            if value is None and key == "target_kl":
                out[key] = None
                continue
            lo, hi, what = NUMBER_RANGES[key]
            if not _is_number(value) or not (lo <= value <= hi) or (
                value == 0 and key in ("max_grad_norm", "target_kl")
            ):
                raise UserError(f"{where}: {key} must be {what}, got {show(value)}")
            out[key] = float(value)
    return out


#: Largest value of an integer PPO argument (rollout buffers are allocated from them).
MAX_INT = 2**24
#: (low, high, what) of the float PPO arguments.
NUMBER_RANGES: dict[str, tuple[float, float, str]] = {
    "gamma": (0.0, 1.0, "a discount factor in [0, 1]"),
    "gae_lambda": (0.0, 1.0, "a GAE lambda in [0, 1]"),
    "ent_coef": (0.0, math.inf, "a non-negative number"),
    "vf_coef": (0.0, math.inf, "a non-negative number"),
    "max_grad_norm": (0.0, math.inf, "a positive number"),
    "target_kl": (0.0, math.inf, "a positive number or null"),
}


def _is_number(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and finite(value))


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
    raise UserError(f"{where}: {key} must be a positive number or 'lin_<number>', "
                    f"got {show(value)}")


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
                        f"got {show(value)}")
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


def normalize_option(value: Any, where: str) -> bool:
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
    raise UserError(f"{where}: normalize must be {{norm_reward: true}} or false, got {show(value)}")
