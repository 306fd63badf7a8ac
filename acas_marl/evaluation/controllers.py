"""Controllers: what flies an aircraft in the batched engine.

A controller maps a batch of one aircraft's observations (and its raw outputs) to actions in
[-1, 1]. Scripted :class:`acas_marl.sim.policies.Policy` objects are controllers; so is
:class:`SB3Controller`, which runs a Stable-Baselines3 model's actor on the whole batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from acas_marl.errors import UserError
from acas_marl.sim.observation import observation_size
from acas_marl.sim.scenario import Scenario


class Controller(Protocol):
    """Anything that maps a batch of one aircraft's observations to actions (B,) in [-1, 1]."""

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray: ...


# --- SB3 policies on a batch --------------------------------------------------------------------
class SB3Controller:
    """Deterministic actions of a Stable-Baselines3 model, evaluated on a whole batch at once.

    For actor-critic policies (PPO, A2C) the actor is run directly: features, the policy half of
    the MLP extractor and the action head, in float32 under ``torch.no_grad`` (the mean of the
    Gaussian, which is what ``model.predict(deterministic=True)`` returns), clipped to the
    action space. Other policies go through ``policy._predict`` and the same post-processing as
    ``predict``.

    Args:
        model: a loaded SB3 model with a ``Box`` action space of shape (1,).
        name: how the policy is called in reports (a path, ``"pretrained"``).
    """

    #: The network reads the observations only.
    uses_info = False

    def __init__(self, model: Any, name: str = "policy") -> None:
        import torch

        self.model = model
        self.name = name
        self.policy = model.policy
        self.policy.set_training_mode(False)
        space = model.action_space
        self.low = float(np.asarray(space.low).reshape(-1)[0])
        self.high = float(np.asarray(space.high).reshape(-1)[0])
        self._torch = torch
        from stable_baselines3.common.policies import ActorCriticPolicy

        self._actor_critic = isinstance(self.policy, ActorCriticPolicy) and hasattr(
            self.policy, "action_net"
        )
        self._plan = self._fused_plan() if self._actor_critic else None
        # the fused plan's input and layer outputs, kept per batch size: a fresh 4096 x 64
        # float32 tensor per layer and step costs about as much as the matrix product itself
        self._buffers: dict[int, list[Any]] = {}

    def _fused_plan(self) -> list[tuple[str, Any, Any]] | None:
        """The actor as (op, weight^T, bias) steps, when it is Flatten -> [Linear, act]* ->
        Linear: ``addmm`` and in-place activations run about twice as fast as the modules on a
        4096 batch, with the same kernels and so the same numbers."""
        from stable_baselines3.common.torch_layers import FlattenExtractor
        from torch import nn

        p = self.policy
        if not isinstance(p.pi_features_extractor, FlattenExtractor):
            return None
        if len(self.model.observation_space.shape) != 1:
            return None
        acts = {nn.Tanh: "tanh", nn.ReLU: "relu", nn.Identity: "identity"}
        plan: list[tuple[str, Any, Any]] = []
        for mod in [*p.mlp_extractor.policy_net, p.action_net]:
            if isinstance(mod, nn.Linear) and mod.bias is not None:
                plan.append(("linear", mod.weight.detach().t(), mod.bias.detach()))
            elif type(mod) in acts:
                plan.append((acts[type(mod)], None, None))
            else:
                return None
        return plan

    def _plan_buffers(self, n: int) -> list[Any]:
        """The fused plan's float32 input (n, obs_dim) and one output per linear layer, made
        once per batch size (``addmm(..., out=)`` runs the same kernel, so the same numbers)."""
        bufs = self._buffers.get(n)
        if bufs is None:
            assert self._plan is not None
            torch = self._torch
            bufs = [torch.empty((n, self.obs_dim), dtype=torch.float32)]
            bufs += [torch.empty((n, w.shape[1]), dtype=torch.float32)
                     for op, w, _ in self._plan if op == "linear"]
            if len(self._buffers) >= 8:  # a few sizes (the batch, a tail, one encounter)
                self._buffers.clear()
            self._buffers[n] = bufs
        return bufs

    @property
    def obs_dim(self) -> int:
        return int(np.prod(self.model.observation_space.shape))

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        torch = self._torch
        p = self.policy
        if self._plan is not None:
            # detached weights and plain buffers: no graph is recorded, no_grad is not needed
            h, *outs = self._plan_buffers(obs.shape[0])
            h.numpy()[:] = obs
            k = 0
            for op, w, b in self._plan:
                if op == "linear":
                    h = torch.addmm(b, h, w, out=outs[k])
                    k += 1
                elif op == "tanh":
                    h = h.tanh_()
                elif op == "relu":
                    h = h.relu_()
            a = np.empty(obs.shape[0])  # a new array: callers may keep it
            np.copyto(a, h.numpy().reshape(-1))
            return np.clip(a, self.low, self.high, out=a)
        with torch.no_grad():
            x = torch.as_tensor(np.ascontiguousarray(obs, dtype=np.float32))
            if self._actor_critic:
                features = p.extract_features(x, p.pi_features_extractor)
                mean = p.action_net(p.mlp_extractor.forward_actor(features))
                a = mean.numpy().reshape(-1).astype(np.float64)
            else:
                a = p._predict(x, deterministic=True).numpy().reshape(-1).astype(np.float64)
                if getattr(p, "squash_output", False):
                    return self.low + 0.5 * (a + 1.0) * (self.high - self.low)
        return np.clip(a, self.low, self.high)

    def predict_one(self, obs: np.ndarray) -> np.ndarray:
        """One step of one encounter through ``model.predict`` (the one-encounter path)."""
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float64)


def load_policy(path: str | Path, scenario: Scenario | None = None,
                trust: bool = False) -> SB3Controller:
    """Load an SB3 model zip as a batched controller.

    By default the file is read by :func:`acas_marl.policy_file.load_safe`, which never
    unpickles: PPO and A2C ``MlpPolicy`` models load, anything else is refused. With
    ``trust=True`` SB3's own ``load`` of the algorithm the file names is used (PPO, A2C, SAC,
    TD3, DQN): it unpickles the file's objects, which can run code, so only for files you trust.

    Args:
        path: the ``.zip`` (the suffix may be left out).
        scenario: when given, the policy's observations must fit it; its observation space is
            also what the policy is built for when the file's own record cannot be read.
        trust: load with SB3's ``load`` (cloudpickle) instead of the safe loader.

    Raises:
        UserError: the file does not exist, is not a loadable model, or its observation space
            does not fit ``scenario``'s observation (for example the other heading encoding).
    """
    import torch

    from acas_marl.policy_file import describe, load_safe, load_trusted

    torch.set_num_threads(1)
    p = Path(path)
    if not p.exists() and p.suffix != ".zip" and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise UserError(f"policy file {str(path)!r} does not exist (give an SB3 .zip, "
                        "'pretrained' or 'baseline')")
    model: Any
    if trust:
        model = load_trusted(p)
    else:
        fallback = None
        if scenario is not None and describe(p).observation_space is None:
            fallback = _observation_space(scenario)
        model = load_safe(p, observation_space=fallback)
    ctrl = SB3Controller(model, name=str(path))
    shape = getattr(model.action_space, "shape", None)
    if shape not in ((1,), ()):
        raise UserError(f"policy {str(p)!r} has action space shape {shape}; expected (1,)")
    if scenario is not None:
        want = observation_size(scenario)
        if ctrl.obs_dim != want:
            raise UserError(
                f"policy {str(p)!r} expects observations of size {ctrl.obs_dim}, but scenario "
                f"{scenario.name!r} gives {want} (heading_encoding="
                f"{scenario.observation.heading_encoding!r}, n_intruders="
                f"{scenario.observation.n_intruders}); evaluate it on the scenario it was "
                "trained on (--scenario)"
            )
    return ctrl


def _observation_space(scenario: Scenario) -> Any:
    """The observation ``Box`` of ``scenario``'s first learning aircraft (what the policy of
    a run on it was built for)."""
    from gymnasium import spaces

    from acas_marl.sim.observation import observation_bounds

    learners = scenario.learning_agents
    index = scenario.index(learners[0]) if learners else 0
    low, high = observation_bounds(scenario, index)
    return spaces.Box(low, high, dtype=np.float32)
