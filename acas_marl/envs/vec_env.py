"""A batched Stable-Baselines3 ``VecEnv``: ``n_envs`` encounters stepped together by one core.

``DummyVecEnv([AcasGymEnv] * n)`` steps n one-encounter cores one after the other, each through
the PettingZoo env, the scripted-agents wrapper and the Gymnasium reduction. :class:`BatchedVecEnv`
puts the n encounters in one :class:`acas_marl.sim.core.Core` and steps them with one kernel call;
the scripted aircraft's policies act on the whole batch at once. Episodes, rewards, observations
and seeds are those of the one-encounter path (tested against it).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from acas_marl.envs.info import InfoBuilder
from acas_marl.errors import UserError
from acas_marl.sim.core import (
    A_RETURN,
    ACTIVE,
    O_REWARD,
    TIMEOUT,
    Core,
)
from acas_marl.sim.observation import observation_bounds
from acas_marl.sim.policies import Policy, single_learner_policies
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import resolve_scenario


class BatchedVecEnv(VecEnv):
    """
    | Import             | ``acas_marl.envs.vec_env.BatchedVecEnv(scenario="paper", n_envs=8)``  |
    |--------------------|-------------------------------------------------------------------|
    | Agent              | the scenario's one learning aircraft (``ownship`` in the paper)   |
    | Action shape       | (n_envs, 1), values in [-1, 1]                                    |
    | Observation shape  | (n_envs, 5 + 3 K), float32                                        |

    ## Description
    A Stable-Baselines3 vector env of the single-agent problem of
    :class:`acas_marl.envs.single_agent.AcasGymEnv` (one learning aircraft, every other
    aircraft flown by its scenario policy; other learning aircraft fly straight, as in
    ``AcasGymEnv``) whose
    ``n_envs`` encounters live in one :class:`acas_marl.sim.core.Core`. Spaces, rewards,
    observations, episode ends and encounter draws are those of ``AcasGymEnv``:
    ``BatchedVecEnv(sc, n, seed=s)`` gives the same observations, rewards and dones, step for
    step, as ``DummyVecEnv([lambda: AcasGymEnv(sc)] * n)`` seeded with ``seed(s)``.

    ## Auto-reset
    As in SB3's ``DummyVecEnv``: when env k's episode ends, ``infos[k]["terminal_observation"]``
    holds its last observation, the returned observation is the first one of the next episode,
    and ``infos[k]["TimeLimit.truncated"]`` is True when the episode ran out of time (not on a
    goal or collision). The encounter is replaced in the core by ``core.reset(init, idx)``.

    ## Seeding
    ``seed(s)`` (or the ``seed`` argument) seeds env k with
    ``gymnasium.utils.seeding.np_random(s + k)`` at the next :meth:`reset`; env k's first
    encounter is then ``AcasParallelEnv.reset(seed=s + k)``'s and later ones continue that
    generator, as ``DummyVecEnv`` with ``AcasGymEnv`` does. Unseeded envs draw fresh entropy on
    their first reset; :meth:`reset` without a new seed continues every env's generator.

    ## Info
    Every step ``infos[k]`` has ``TimeLimit.truncated``. At the end of an episode it also has
    ``terminal_observation``, the learning aircraft's raw info of its last step (the keys of
    ``AcasGymEnv``'s info: ``t``, ``x``, ``y``, ``psi``, ``d_goal``, ..., ``cost``,
    ``intruder``, ``outcome``) and ``episode`` = ``{"r": return, "l": length, "t": seconds since
    the env was made}`` exactly as SB3's ``Monitor`` writes it, so ``model.ep_info_buffer`` and
    ``evaluate_policy`` work without a wrapper (``env_is_wrapped(Monitor)`` answers True for
    that reason; wrapping in ``VecMonitor`` also works). With ``full_info=True`` every step
    carries the raw info (slower: one dict per env per step). ``reset_infos[k]`` holds the raw
    info at the start of env k's current episode.

    ## Arguments
    ``scenario``: a :class:`acas_marl.sim.scenario.Scenario`, a shipped name or a YAML path.
    ``n_envs``: encounters stepped together. ``seed``: as :meth:`seed`, used at the first
    :meth:`reset`. ``agent``: the learning aircraft (required when the scenario has several).
    ``policies``: ``{aircraft: Policy}`` to replace scripted policies; policies act on whole
    batches and must be stateless (``act`` may be called for encounters whose aircraft has
    finished; those actions are ignored). ``full_info``: see Info. ``**overrides``: scenario
    fields to replace, as for ``AcasGymEnv``.

    ## Version History
    * v0: initial release.
    """

    def __init__(
        self,
        scenario: Scenario | str | None = "paper",
        n_envs: int = 8,
        seed: int | None = None,
        agent: str | None = None,
        policies: Mapping[str, Policy] | None = None,
        full_info: bool = False,
        **overrides: Any,
    ) -> None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise UserError(f"n_envs must be a positive integer, got {n_envs!r}")
        sc = resolve_scenario(scenario, overrides)  # validated after the overrides
        agent, scripted = single_learner_policies(sc, agent, "the batched vector env")
        if policies is not None:
            unknown = [a for a in policies if a not in sc.agents or a == agent]
            if unknown:
                raise UserError(
                    f"policies given for {unknown}: not scripted aircraft of scenario "
                    f"{sc.name!r} (aircraft {sc.agents}, learning aircraft {agent!r})"
                )
            scripted.update(policies)
        n = int(n_envs)
        self.scenario = sc
        self.agent = agent
        self.agent_index = sc.index(agent)
        self.full_info = bool(full_info)
        self.render_mode: str | None = None
        self.core = Core(sc, n)
        core = self.core
        self._scripted: list[tuple[int, Policy, tuple[np.ndarray, dict[str, np.ndarray]]]] = []
        for name, policy in scripted.items():
            i = sc.index(name)
            self._scripted.append((i, policy, (core.obs[:, i], core.policy_input(i))))
        low, high = observation_bounds(sc, self.agent_index)
        observation_space = spaces.Box(low, high, dtype=np.float32)
        action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        super().__init__(n, observation_space, action_space)
        self._info = InfoBuilder(sc, self.agent_index)
        self._actions = np.zeros((n, len(sc.aircraft)))
        self._pending: np.ndarray | None = None
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._t_start = time.time()
        if seed is not None:
            self.seed(seed)

    # -- VecEnv API -------------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        """Start a new episode in every env (with the seeds of the last :meth:`seed`, if any)."""
        n = self.num_envs
        init = np.empty((n, self.core.n_aircraft, self.scenario.encounter_columns))
        for k in range(n):
            s = self._seeds[k]
            rng = self._rngs[k]
            if s is not None or rng is None:
                rng = self._rngs[k] = seeding.np_random(s)[0]
            init[k] = self.scenario.sample_encounter(rng)
        self.core.reset(init)
        self._reset_seeds()
        self._reset_options()
        self._pending = None
        for k in range(n):
            self.reset_infos[k] = self._raw_info(k)
        return self.core.obs[:, self.agent_index].copy()

    def step_async(self, actions: np.ndarray) -> None:
        """Store the learning aircraft's actions, shape (n_envs, 1) or (n_envs,)."""
        a = np.asarray(actions, dtype=np.float64)
        if a.size != self.num_envs:
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 1) (one per env), got shape {a.shape}"
            )
        a = a.reshape(self.num_envs)
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ValueError(f"action for agent {self.agent!r} is not finite in env(s) {bad}")
        self._pending = a

    def step_wait(self) -> VecEnvStepReturn:
        """Step every encounter; auto-reset the finished ones (see the class docstring)."""
        if self._pending is None:
            raise RuntimeError("step_wait() called without step_async(); call reset() first")
        core = self.core
        ai = self.agent_index
        acts = self._actions
        acts[:, ai] = self._pending
        self._pending = None
        for i, policy, (obs_i, info_i) in self._scripted:
            acts[:, i] = policy.act(obs_i, info_i)
        core.step(acts)
        obs = core.obs[:, ai].copy()
        rewards = core.O[:, ai, O_REWARD].astype(np.float32)
        status = core.status[:, ai]
        dones = status != ACTIVE
        if self.full_info:
            infos = self._raw_infos()
            for info in infos:
                info["TimeLimit.truncated"] = False
        else:
            infos = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        if dones.any():
            idx = np.flatnonzero(dones)
            now = round(time.time() - self._t_start, 6)
            S = core.S
            init = np.empty((idx.shape[0], core.n_aircraft, self.scenario.encounter_columns))
            for m, k in enumerate(idx.tolist()):
                info = infos[k] if self.full_info else self._raw_info(k)
                info["TimeLimit.truncated"] = bool(status[k] == TIMEOUT)
                info["terminal_observation"] = obs[k].copy()
                info["episode"] = {
                    "r": round(float(S[k, ai, A_RETURN]), 6),
                    "l": int(core.steps[k]),
                    "t": now,
                }
                infos[k] = info
                rng = self._rngs[k]
                assert rng is not None
                init[m] = self.scenario.sample_encounter(rng)
            core.reset(init, idx)
            obs[idx] = core.obs[idx, ai]
            for k in idx.tolist():
                self.reset_infos[k] = self._raw_info(k)
        return obs, rewards, dones, infos

    def close(self) -> None:
        """Nothing to release: the env holds arrays only."""

    def get_images(self) -> Sequence[np.ndarray | None]:
        """No rendering: render one encounter with ``acas_marl.parallel_env`` instead."""
        return [None] * self.num_envs

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of this env (shared by every sub-env), once per index."""
        value = getattr(self, attr_name)
        return [value] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of this env; the sub-envs share it, so ``indices`` must be all."""
        if len(self._indices(indices)) != self.num_envs:
            raise ValueError("BatchedVecEnv sub-envs share their attributes; set them for all")
        setattr(self, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call a method of this env once and return its result once per index."""
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type[Any], indices: VecEnvIndices = None) -> list[bool]:
        """True for SB3's ``Monitor`` only: infos carry its ``episode`` entries (see Info)."""
        return [wrapper_class is Monitor] * len(self._indices(indices))

    # -- helpers ----------------------------------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        assert isinstance(indices, Iterable)
        return [int(i) for i in indices]

    def _raw_info(self, k: int) -> dict[str, Any]:
        """The learning aircraft's info in env k, as ``AcasParallelEnv`` writes it."""
        return self._info.one(self.core, k)

    def _raw_infos(self) -> list[dict[str, Any]]:
        return self._info.many(self.core)
