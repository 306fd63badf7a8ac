"""Policy files read without unpickling: Stable-Baselines3 ``.zip`` models, loaded safely.

A policy file is the ``.zip`` that SB3's ``model.save`` writes (``acas-marl train`` writes its
best, final and checkpoint models that way, and ``acas_marl/pretrained/paper.zip`` is one)::

    data                        JSON: the model's attributes. Those that are not JSON (classes,
                                spaces, schedules, numpy arrays, deques) are cloudpickled, in
                                base64, with their type and first-level attributes as plain
                                JSON beside the pickle
    policy.pth                  the policy's ``state_dict`` (tensors), written by ``torch.save``
    policy.optimizer.pth        the optimizer's ``state_dict`` (tensors, numbers, lists)
    pytorch_variables.pth       further tensors (none for PPO)
    _stable_baselines3_version  e.g. ``2.9.2``

``PPO.load`` unpickles every cloudpickled field of ``data``, so a crafted file runs any code
it likes. :func:`load_safe` reads the same file without ``pickle`` or ``cloudpickle``:

* from ``data`` only plain JSON: ``use_sde``, ``num_timesteps``, ``policy_kwargs`` (its JSON
  values; its classes by their printed name, ``"<class 'torch.nn.modules.activation.ReLU'>"``,
  matched against a fixed list) and the spaces' printed ``dtype``, shape and bounds;
* the policy class: the module and class *names* inside its pickle, found by scanning the
  pickle's opcodes with :mod:`pickletools` (nothing is imported or called) and compared with
  ``stable_baselines3.common.policies.ActorCriticPolicy`` (``"MlpPolicy"``);
* the weights with ``torch.load(..., weights_only=True)``, which accepts tensors and plain
  containers only.

It then rebuilds the SB3 ``ActorCriticPolicy`` (so :class:`acas_marl.evaluation.SB3Controller`
runs exactly the same arithmetic as after ``PPO.load``) and refuses, with a one-line
:class:`acas_marl.errors.UserError`, whatever it cannot rebuild. The full ``PPO.load`` is
:func:`load_trusted`, for files one trusts.
:func:`acas_marl.training.checkpoint.load_checkpoint` resumes training from a checkpoint in the
same way, with a PPO built from the run's recorded hyperparameters.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.errors import UserError
from acas_marl.policy_zip import (
    ACTOR_CRITIC,
    SAFE_ALGORITHMS,
    PolicyInfo,
    describe,
    one_line,
    open_zip,
    policy_kwargs,
    space_kind,
    state_dict,
)


# --- loading ----------------------------------------------------------------------------------
class SafePolicyModel:
    """A policy loaded by :func:`load_safe`: what :class:`acas_marl.evaluation.SB3Controller`
    and ``model.predict`` callers use of an SB3 model.

    Attributes:
        policy: the rebuilt ``stable_baselines3.common.policies.ActorCriticPolicy`` (eval mode).
        observation_space: the policy's observation space.
        action_space: the policy's action space.
        algorithm: the algorithm that trained it ("PPO" or "A2C").
        num_timesteps: steps trained (0 when the file does not say).
        sb3_version: the SB3 version that wrote the file, or None.
        path: the file.
    """

    def __init__(self, policy: Any, info: PolicyInfo) -> None:
        self.policy = policy
        self.observation_space = policy.observation_space
        self.action_space = policy.action_space
        self.algorithm = info.algorithm
        self.num_timesteps = info.num_timesteps or 0
        self.sb3_version = info.sb3_version
        self.path = info.path

    def __repr__(self) -> str:
        return f"SafePolicyModel({str(self.path)!r}, {self.algorithm})"

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """``BaseAlgorithm.predict``: the action (and recurrent state, None) for ``observation``
        (one or a batch), as SB3 computes it."""
        action, new_state = self.policy.predict(observation, state, episode_start, deterministic)
        return action, new_state


def _zero_schedule(_progress: float) -> float:
    return 0.0


def _rebuild_policy(state: Mapping[str, Any], info: PolicyInfo, observation_space: Any,
                    action_space: Any, kwargs: Mapping[str, Any], where: str) -> Any:
    from stable_baselines3.common.policies import ActorCriticPolicy

    use_sde = info.data.get("use_sde", False)
    if not isinstance(use_sde, bool):
        raise UserError(f"{where}: use_sde is not true or false")
    try:
        policy = ActorCriticPolicy(observation_space, action_space, _zero_schedule,
                                   use_sde=use_sde, **kwargs)
    except Exception as exc:
        raise UserError(f"{where}: cannot rebuild its policy "
                        f"({one_line(f'{type(exc).__name__}: {exc}', 120)})") from None
    try:
        policy.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise UserError(f"{where}: policy.pth does not fit the policy its data describes "
                        f"({one_line(str(exc), 160)})") from None
    policy.set_training_mode(False)
    return policy


def load_safe(path: str | Path, observation_space: Any = None,
              action_space: Any = None) -> SafePolicyModel:
    """Load the PPO (or A2C) ``MlpPolicy`` of an SB3 zip without unpickling anything.

    Args:
        path: the SB3 ``.zip``.
        observation_space: the observation ``Box`` to build the policy for when the file's own
            record of it cannot be read (old gym spaces); when it can, the file's is used and a
            given space must have its shape.
        action_space: likewise for the action space.

    Returns:
        a :class:`SafePolicyModel` whose ``policy`` is the rebuilt ``ActorCriticPolicy``:
        ``predict(obs, deterministic=True)`` gives the same actions as ``PPO.load(path)``'s.

    Raises:
        UserError: (one line, naming the file) not an SB3 zip, another algorithm or policy
            class, a setting the loader does not rebuild, weights that are not plain tensors
            or do not fit.
    """
    p = Path(path)
    where = f"policy file {str(p)!r}"
    info = describe(p)
    if info.algorithm not in SAFE_ALGORITHMS:
        what = (f"a {info.algorithm} model" if info.algorithm else
                "a model of an unknown algorithm")
        raise UserError(f"{where} is {what}; the safe loader reads PPO and A2C MlpPolicy "
                        "models only (--trust-policy loads it with SB3, unpickling it: only for "
                        "files you trust)")
    if info.policy_class != ACTOR_CRITIC:
        got = info.policy_class or "not a plain class reference"
        raise UserError(f"{where}: policy class {got!r} is not supported by the safe loader "
                        f"(only MlpPolicy, {ACTOR_CRITIC})")
    spaces: list[Any] = []
    for name, given, recorded in (("observation", observation_space, info.observation_space),
                                  ("action", action_space, info.action_space)):
        if recorded is None and given is None:
            kind = space_kind(info.data.get(f"{name}_space"))
            raise UserError(f"{where}: cannot read its {name} space ({kind}) from plain JSON; "
                            f"the safe loader needs a Box with printed bounds")
        if recorded is not None and given is not None and tuple(given.shape) != recorded.shape:
            raise UserError(f"{where} expects {name}s of shape {recorded.shape}, not "
                            f"{tuple(given.shape)}")
        spaces.append(recorded if recorded is not None else given)
    kwargs = policy_kwargs(info.data, where)
    with open_zip(p) as archive:
        state = state_dict(archive, p)
    policy = _rebuild_policy(state, info, spaces[0], spaces[1], kwargs, where)
    return SafePolicyModel(policy, info)


def load_trusted(path: str | Path) -> Any:
    """``ALGO.load(path)`` of SB3, for the one algorithm the file's ``data`` names: this
    unpickles the file's objects and so runs whatever code they carry. Only for files you
    trust.

    Raises:
        UserError: the algorithm cannot be told, or SB3 fails to load the file.
    """
    p = Path(path)
    info = describe(p)
    import stable_baselines3 as sb3

    classes: dict[str, Callable[..., Any]] = {
        "PPO": sb3.PPO.load, "A2C": sb3.A2C.load, "SAC": sb3.SAC.load, "TD3": sb3.TD3.load,
        "DQN": sb3.DQN.load,
    }
    if info.algorithm is None:
        raise UserError(f"policy file {str(p)!r} is not a loadable Stable-Baselines3 model "
                        "(its data names none of PPO, A2C, SAC, TD3, DQN)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return classes[info.algorithm](str(p), device="cpu")
    except Exception as exc:
        raise UserError(f"policy file {str(p)!r} is not a loadable Stable-Baselines3 "
                        f"{info.algorithm} model ({one_line(f'{type(exc).__name__}: {exc}', 160)})"
                        ) from None


#: The ``format`` in the ``architecture.json`` of a MAPPO / IPPO policy file
#: (:func:`acas_marl.training.mappo.save_policy`), which is not an SB3 zip.
MAPPO_POLICY_FORMAT = "acas_marl.mappo/1"


def is_mappo_policy(path: str | Path) -> bool:
    """Whether ``path`` is a MAPPO / IPPO policy file (a zip whose ``architecture.json``
    names :data:`MAPPO_POLICY_FORMAT`); reads that JSON member only."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            if "architecture.json" not in z.namelist():
                return False
            data = json.loads(z.read("architecture.json"))
    except (OSError, zipfile.BadZipFile, ValueError, RecursionError):
        return False
    return isinstance(data, dict) and data.get("format") == MAPPO_POLICY_FORMAT
