"""Reading a Stable-Baselines3 ``.zip`` without unpickling: its members, the plain JSON of its
``data`` entry, and what that JSON says about the policy (algorithm, spaces, network).

:mod:`acas_marl.policy_file` builds the policy from what this module reads.
"""

from __future__ import annotations

import io
import json
import math
import pickletools
import re
import warnings
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.errors import UserError

#: Largest ``data`` entry read (bytes, uncompressed): SB3 writes some tens of kB.
MAX_DATA_BYTES = 16 * 2**20
#: Largest ``.pth`` entry read (bytes, uncompressed).
MAX_WEIGHTS_BYTES = 1 * 2**30
#: Algorithms whose policy :func:`load_safe` rebuilds (both use ``ActorCriticPolicy``).
SAFE_ALGORITHMS = ("PPO", "A2C")
#: The one policy class :func:`load_safe` rebuilds (SB3's ``"MlpPolicy"`` of PPO and A2C).
ACTOR_CRITIC = "stable_baselines3.common.policies.ActorCriticPolicy"
#: ``policy_kwargs.activation_fn`` by class name (torch.nn), the list of
#: :data:`acas_marl.training.hyperparams.ACTIVATIONS` plus Identity.
ACTIVATION_NAMES = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU", "SELU", "Sigmoid",
                    "Identity")
#: The one features extractor rebuilt.
FLATTEN = "stable_baselines3.common.torch_layers.FlattenExtractor"
#: ``policy_kwargs`` keys read and passed on when rebuilding the policy, with their type.
_PASSED_KWARGS: dict[str, type | tuple[type, ...]] = {
    "ortho_init": bool, "log_std_init": (int, float), "full_std": bool, "use_expln": bool,
    "squash_output": bool, "share_features_extractor": bool, "normalize_images": bool,
}
#: ``policy_kwargs`` keys that do not change the actions (training only), skipped.
_SKIPPED_KWARGS = ("optimizer_class", "optimizer_kwargs", "device")
#: Pickle opcodes a class reference is made of (a name, nothing built or called).
_NAME_OPS = {"PROTO", "FRAME", "SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE",
             "MEMOIZE", "BINPUT", "LONG_BINPUT", "PUT", "STACK_GLOBAL", "GLOBAL", "STOP"}
_CLASS_REPR = re.compile(r"<class '([A-Za-z_][\w.]*)'>")
_NUMBER = re.compile(r"[-+]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|inf|nan)")


def one_line(text: str, limit: int = 200) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --- reading the zip --------------------------------------------------------------------------
def open_zip(path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise UserError(f"policy file {str(path)!r} is not a loadable Stable-Baselines3 model "
                        f"(not a zip file: {one_line(str(exc), 80)})") from None


def _member(archive: zipfile.ZipFile, path: Path, name: str, limit: int) -> bytes:
    try:
        info = archive.getinfo(name)
    except KeyError:
        raise UserError(f"policy file {str(path)!r} is not a loadable Stable-Baselines3 model "
                        f"(it has no {name!r} entry)") from None
    if info.file_size > limit:
        raise UserError(f"policy file {str(path)!r}: its {name!r} entry is {info.file_size} "
                        f"bytes, more than the {limit} read")
    try:
        return archive.read(info)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise UserError(f"policy file {str(path)!r}: cannot read its {name!r} entry "
                        f"({one_line(str(exc), 80)})") from None


def read_data(path: str | Path) -> dict[str, Any]:
    """The ``data`` entry of an SB3 zip as JSON, pickles left as the base64 text they are.

    Raises:
        UserError: not a zip, no ``data`` entry, or not a JSON object.
    """
    p = Path(path)
    with open_zip(p) as archive:
        raw = _member(archive, p, "data", MAX_DATA_BYTES)
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # deep nesting
        raise UserError(f"policy file {str(p)!r}: its 'data' entry is not JSON "
                        f"({one_line(str(exc), 80)})") from None
    if not isinstance(data, dict):
        raise UserError(f"policy file {str(p)!r}: its 'data' entry is not a JSON object")
    return data


def load_tensors(archive: zipfile.ZipFile, path: Path, name: str) -> Any:
    """``torch.load(weights_only=True)`` of entry ``name``: tensors and plain containers only,
    nothing else is unpickled."""
    import torch

    raw = _member(archive, path, name, MAX_WEIGHTS_BYTES)
    try:
        return torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, ValueError, ...
        raise UserError(f"policy file {str(path)!r}: {name} is not plain tensors "
                        f"(torch.load(weights_only=True) refused it: "
                        f"{one_line(f'{type(exc).__name__}: {exc}', 120)})") from None


def state_dict(archive: zipfile.ZipFile, path: Path) -> dict[str, Any]:
    import torch

    state = load_tensors(archive, path, "policy.pth")
    if not (isinstance(state, Mapping) and state and all(
            isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items())):
        raise UserError(f"policy file {str(path)!r}: policy.pth is not a state_dict "
                        "(names -> tensors)")
    return dict(state)


def _version(archive: zipfile.ZipFile) -> str | None:
    try:
        text = archive.read("_stable_baselines3_version").decode("utf-8", "replace")
    except (KeyError, zipfile.BadZipFile, OSError, ValueError):
        return None
    return one_line(text, 40) or None


# --- what the JSON says -----------------------------------------------------------------------
def pickled_class_name(entry: Any) -> str | None:
    """``"module.Class"`` when the cloudpickled ``entry`` of ``data`` is a bare class reference
    (what SB3 writes for ``policy_class``), else None.

    The pickle is only scanned (:func:`pickletools.genops`): no opcode is executed, no module
    imported. A pickle that does anything but name a class (builds, calls) gives None.
    """
    if not isinstance(entry, Mapping) or not isinstance(entry.get(":serialized:"), str):
        return None
    import base64
    import binascii

    try:
        raw = base64.b64decode(entry[":serialized:"].encode("ascii"), validate=True)
        ops = list(pickletools.genops(raw))
    except (binascii.Error, ValueError, UnicodeError):
        return None
    strings: list[str] = []
    name: str | None = None
    for op, arg, _ in ops:
        if op.name not in _NAME_OPS:
            return None
        if op.name in ("SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE"):
            strings.append(str(arg))
        elif op.name == "STACK_GLOBAL":
            if name is not None or len(strings) < 2:
                return None
            name = f"{strings[-2]}.{strings[-1]}"
        elif op.name == "GLOBAL":  # protocols 0-3: "module name"
            if name is not None:
                return None
            name = ".".join(str(arg).split(" ", 1))
    return name


def algorithm_of(data: Mapping[str, Any]) -> str | None:
    """The SB3 algorithm that wrote ``data`` ("PPO", "A2C", "SAC", "TD3", "DQN"), told by the
    attributes only it has (SB3 does not record the class); None if none fits."""
    if "clip_range" in data and "n_epochs" in data:
        return "PPO"
    if "n_steps" in data and "gae_lambda" in data:
        return "A2C"
    if "policy_delay" in data:
        return "TD3"
    if "target_entropy" in data or "ent_coef_optimizer" in data:
        return "SAC"
    if "exploration_fraction" in data:
        return "DQN"
    return None


def _parse_numbers(text: Any, n: int) -> np.ndarray | None:
    """The numbers of a printed numpy array (``'[-1.02 -0.01 ...]'``), or None when they are
    not exactly ``n`` plain numbers (summarised arrays print ``...``)."""
    if not isinstance(text, str):
        return None
    tokens = re.sub(r"[\[\]]", " ", text).split()
    if len(tokens) != n or not all(_NUMBER.fullmatch(t) for t in tokens):
        return None
    return np.array([float(t) for t in tokens], dtype=np.float64)


def _box_from_json(entry: Any) -> Any:
    """A ``gymnasium.spaces.Box`` from the JSON attributes SB3 writes beside a pickled Box
    (``dtype``, ``_shape``, ``low``, ``high``), or None when they are missing or unreadable."""
    if not isinstance(entry, Mapping):
        return None
    kind = entry.get(":type:")
    if not (isinstance(kind, str) and kind.endswith(".spaces.box.Box'>")):
        return None
    shape = entry.get("_shape", entry.get("shape"))
    dtype_name = entry.get("dtype")
    if not (isinstance(shape, list) and shape and all(
            isinstance(s, int) and not isinstance(s, bool) and s > 0 for s in shape)):
        return None
    if dtype_name not in ("float16", "float32", "float64"):
        return None
    n = math.prod(shape)
    low, high = _parse_numbers(entry.get("low"), n), _parse_numbers(entry.get("high"), n)
    if low is None or high is None:
        return None
    from gymnasium import spaces

    dtype = np.dtype(dtype_name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return spaces.Box(low.reshape(shape).astype(dtype), high.reshape(shape).astype(dtype),
                          dtype=dtype)


def space_kind(entry: Any) -> str:
    kind = entry.get(":type:") if isinstance(entry, Mapping) else None
    m = _CLASS_REPR.fullmatch(kind) if isinstance(kind, str) else None
    return m.group(1).rsplit(".", 1)[-1] if m else "unknown"


@dataclass(frozen=True)
class PolicyInfo:
    """What an SB3 zip says about itself, read as plain JSON (see the module docstring).

    Attributes:
        path: the file.
        algorithm: "PPO", "A2C", "SAC", "TD3", "DQN", or None when ``data`` does not tell.
        policy_class: ``"module.Class"`` of the policy, or None when the pickle is not a plain
            class reference.
        observation_space: the ``Box`` rebuilt from its printed attributes, or None.
        action_space: likewise.
        num_timesteps: steps trained, or None.
        sb3_version: the version of SB3 that wrote the file, or None.
        data: the whole ``data`` JSON (pickles as base64 text, never decoded).
    """

    path: Path
    algorithm: str | None
    policy_class: str | None
    observation_space: Any
    action_space: Any
    num_timesteps: int | None
    sb3_version: str | None
    data: dict[str, Any] = field(repr=False)


def describe(path: str | Path) -> PolicyInfo:
    """Read what the SB3 zip ``path`` says about itself, without unpickling anything.

    Raises:
        UserError: not a zip, or no JSON ``data`` entry.
    """
    p = Path(path)
    data = read_data(p)
    with open_zip(p) as archive:
        version = _version(archive)
    steps = data.get("num_timesteps")
    return PolicyInfo(
        path=p, algorithm=algorithm_of(data),
        policy_class=pickled_class_name(data.get("policy_class")),
        observation_space=_box_from_json(data.get("observation_space")),
        action_space=_box_from_json(data.get("action_space")),
        num_timesteps=steps if isinstance(steps, int) and not isinstance(steps, bool) else None,
        sb3_version=version, data=data,
    )


def _activation(value: Any, where: str) -> Any:
    from torch import nn

    m = _CLASS_REPR.fullmatch(value) if isinstance(value, str) else None
    name = m.group(1) if m else None
    short = name.rsplit(".", 1)[-1] if name else None
    if name is None or not name.startswith("torch.nn.") or short not in ACTIVATION_NAMES:
        raise UserError(f"{where}: activation_fn {one_line(repr(value), 80)} is not supported "
                        f"by the safe loader (supported: torch.nn {', '.join(ACTIVATION_NAMES)})")
    return getattr(nn, short)


#: The largest network the safe loader builds (it is built before its weights are checked
#: against policy.pth, so a crafted net_arch must not make it allocate gigabytes).
MAX_LAYER_UNITS = 4096
MAX_LAYERS = 16


def _layers(x: Any) -> bool:
    return isinstance(x, list) and len(x) <= MAX_LAYERS and all(
        isinstance(n, int) and not isinstance(n, bool) and 0 < n <= MAX_LAYER_UNITS for n in x)


def _net_arch(value: Any, where: str) -> Any:
    # SB3 < 1.8 wrote [dict(pi=..., vf=...)]; SB3's own load converts it the same way
    if isinstance(value, list) and len(value) == 1 and isinstance(value[0], dict):
        value = value[0]
    if value is None or _layers(value):
        return value
    if isinstance(value, dict) and set(value) <= {"pi", "vf"} and all(
            _layers(v) for v in value.values()):
        return {k: list(v) for k, v in value.items()}
    raise UserError(f"{where}: net_arch {one_line(repr(value), 80)} is not supported by the "
                    f"safe loader (a list of at most {MAX_LAYERS} layer sizes of at most "
                    f"{MAX_LAYER_UNITS} units, or {{pi: [...], vf: [...]}}; shared layers of "
                    "SB3 < 1.8 are not)")


def policy_kwargs(data: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The ``policy_kwargs`` recorded in ``data``, rebuilt from plain JSON: classes from their
    printed names (activation functions from a fixed list, the flatten extractor), keys that
    only matter for training dropped, anything else refused.

    Raises:
        UserError: a key or value the safe loader does not rebuild.
    """
    raw = data.get("policy_kwargs", {})
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise UserError(f"{where}: policy_kwargs is not a mapping")
    if ":serialized:" in raw:  # pickled because of a class; its items are printed beside it
        if raw.get(":type:") != "<class 'dict'>":
            raise UserError(f"{where}: policy_kwargs of type {raw.get(':type:')!r} is not "
                            "supported by the safe loader")
        raw = {k: v for k, v in raw.items() if k not in (":type:", ":serialized:")}
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if key in _SKIPPED_KWARGS:
            continue
        if key == "net_arch":
            arch = _net_arch(value, where)
            if arch is not None:
                out[key] = arch
        elif key == "activation_fn":
            out[key] = _activation(value, where)
        elif key == "features_extractor_class":
            if value != f"<class '{FLATTEN}'>":
                raise UserError(f"{where}: features_extractor_class "
                                f"{one_line(str(value), 80)} is not supported by the safe "
                                "loader (only FlattenExtractor)")
        elif key == "features_extractor_kwargs":
            if value not in (None, {}):
                raise UserError(f"{where}: features_extractor_kwargs {one_line(str(value), 80)}"
                                " are not supported by the safe loader")
        elif key in _PASSED_KWARGS:
            kind = _PASSED_KWARGS[key]
            if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
                raise UserError(f"{where}: policy_kwargs.{key} = {one_line(repr(value), 60)} "
                                "is not a plain value")
            out[key] = value
        else:
            raise UserError(f"{where}: policy_kwargs.{key} is not supported by the safe loader "
                            f"(supported: net_arch, activation_fn, features_extractor_class "
                            f"(FlattenExtractor), {', '.join(_PASSED_KWARGS)})")
    return out


