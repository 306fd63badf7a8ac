"""TorchRL environments (extra ``[torchrl]``): the PettingZoo env through TorchRL's wrapper, and
a native batched env over the compiled core.

* :func:`pettingzoo_env`: ``acas_marl.parallel_env`` with numeric infos in TorchRL's
  ``PettingZooWrapper`` (one encounter, every aircraft an agent, groups by name prefix). Easy,
  and as slow as one encounter per step through PettingZoo and TorchRL's per-step dict
  handling.
* :class:`AcasTorchRLEnv`: ``num_envs`` encounters in one :class:`acas_marl.sim.core.Core`,
  stepped by one kernel call; TensorDicts in and out with batch size ``(num_envs,)``; the
  learning aircraft form one group (``"agents"``: shape ``(num_envs, n_agents)``), the scripted
  ones are flown inside by their scenario policies, as in
  :class:`acas_marl.envs.vec_env.BatchedVecEnv`. This is what multi-agent training with shared
  parameters (MAPPO on ``cooperative_pair``, ``cooperative_four``) steps.

Importing this module needs torchrl and tensordict: ``pip install acas_marl[torchrl]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from gymnasium.utils import seeding
from numba import njit
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from acas_marl.envs.parallel import AcasParallelEnv
from acas_marl.sim.core import ACTIVE, COLLISION, GOAL, O_COST, O_REWARD, TIMEOUT, Core
from acas_marl.sim.observation import observation_bounds
from acas_marl.sim.policies import Policy, scenario_policies
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import resolve_scenario


def pettingzoo_env(scenario: Scenario | str | None = "paper", seed: int | None = None,
                   **kwargs: Any) -> Any:
    """TorchRL's ``PettingZooWrapper`` around ``acas_marl.parallel_env(scenario,
    numeric_infos=True)`` with ``use_mask=True`` (aircraft finish at different steps) and
    continuous actions; ``kwargs`` go to the wrapper (``group_map``, ``done_on_any``, ...)."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    kwargs.setdefault("use_mask", True)
    kwargs.setdefault("categorical_actions", False)
    return PettingZooWrapper(AcasParallelEnv(scenario, numeric_infos=True), seed=seed, **kwargs)


class AcasTorchRLEnv(EnvBase):
    """
    | Import        | ``acas_marl.torchrl.AcasTorchRLEnv("cooperative_pair", num_envs=1024)`` |
    |---------------|----------------------------------------------------------------------|
    | Batch size    | ``(num_envs,)``: one encounter per row                               |
    | Group         | ``"agents"``: the learning aircraft, shape ``(num_envs, n_agents)``  |
    | Action        | ``("agents", "action")``: (num_envs, n_agents, 1) in [-1, 1]         |
    | Observation   | ``("agents", "observation")``: (num_envs, n_agents, obs_dim) float32 |

    ## Description
    The encounters of :class:`acas_marl.envs.parallel.AcasParallelEnv` (same physics, rewards,
    observations, encounter draws: one compiled core), ``num_envs`` at a time. The learning
    aircraft (``control: learn``) are the agents of the group, in scenario order
    (``self.agents``); every other aircraft flies its scenario policy, on the whole batch.

    ## Keys
    Under the group, per agent: ``observation`` (eq. 21, the env's layout and bounds),
    ``action`` (the commanded lateral acceleration as a fraction of its limit), ``reward``
    (the env's reward; 0 after the agent finished), ``cost`` (1.0 when some aircraft was within
    D_safe during the step: the safe-RL cost), ``terminated`` (goal or collision),
    ``truncated`` (time limit, or no aircraft with a goal left flying), ``done`` (either; all
    three stay True once the agent finished, until its encounter is reset) and ``mask`` (True
    while the agent flies: after a step, whether it took part in it, so its reward and done are
    real; finished agents are masked out of losses). At the root, per encounter, ``done``,
    ``terminated``, ``truncated``: every agent has finished (``truncated`` when some agent was
    truncated, ``terminated`` otherwise).

    ## Resets
    ``reset()`` starts every encounter; a TensorDict with a root ``"_reset"`` of shape
    (num_envs, 1) starts only those (TorchRL's collectors and ``step_and_maybe_reset`` do this
    for the finished encounters). Encounter draws follow ``BatchedVecEnv``: after
    ``set_seed(s)``, encounter row k draws from ``gymnasium.utils.seeding.np_random(s + k)``, so
    its first encounter is ``AcasParallelEnv.reset(seed=s + k)``'s.

    ## Arguments
    ``scenario``: a :class:`Scenario`, a shipped name or a YAML path. ``num_envs``: encounters
    stepped together. ``seed``: as :meth:`set_seed`. ``policies``: ``{aircraft: Policy}`` to
    replace scripted aircraft's policies. ``group``: the group's key. ``device``: where the
    TensorDicts live (the core runs on the CPU). ``**overrides``: scenario fields to replace.
    """

    def __init__(self, scenario: Scenario | str | None = "paper", num_envs: int = 1024,
                 seed: int | None = None, policies: Mapping[str, Policy] | None = None,
                 group: str = "agents", device: str | torch.device = "cpu",
                 **overrides: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) \
                or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        sc = resolve_scenario(scenario, overrides)
        E = int(num_envs)
        super().__init__(device=device, batch_size=torch.Size([E]))
        self.scenario = sc
        self.group = group
        self.learners = np.array([i for i, ac in enumerate(sc.aircraft) if ac.control == "learn"],
                                 dtype=np.int64)
        if self.learners.size == 0:
            raise ValueError(f"scenario {sc.name!r} has no learning aircraft to be agents")
        self.agents = [sc.aircraft[i].name for i in self.learners.tolist()]
        scripted = scenario_policies(sc)
        for name, pol in (policies or {}).items():
            if name not in scripted:
                raise ValueError(f"policies given for {name!r}: not a scripted aircraft of "
                                 f"scenario {sc.name!r} (scripted: {sorted(scripted)})")
            scripted[name] = pol
        self.core = Core(sc, E)
        self._scripted = [(sc.index(n), p, self.core.obs[:, sc.index(n)],
                           self.core.policy_input(sc.index(n))) for n, p in scripted.items()]
        # a slice when the learners are contiguous (they usually are): views, not gathers
        lo, hi = int(self.learners[0]), int(self.learners[-1]) + 1
        self._sel: slice | np.ndarray = (slice(lo, hi) if hi - lo == self.learners.size
                                         else self.learners)
        self._actions = np.zeros((E, len(sc.aircraft)))
        self._rngs: list[np.random.Generator | None] = [None] * E
        self._seed: int | None = None
        n = int(self.learners.size)
        bounds = [observation_bounds(sc, int(i)) for i in self.learners.tolist()]
        low = torch.as_tensor(np.stack([b[0] for b in bounds]), dtype=torch.float32)
        high = torch.as_tensor(np.stack([b[1] for b in bounds]), dtype=torch.float32)
        shape = (E, n)

        def flags(*s: int) -> Categorical:
            return Categorical(2, shape=torch.Size(s), dtype=torch.bool, device=self.device)

        self.observation_spec = Composite({group: Composite({
            "observation": Bounded(low.expand(E, n, -1), high.expand(E, n, -1),
                                   shape=(E, n, self.core.obs_dim), dtype=torch.float32,
                                   device=self.device),
            "cost": Unbounded(shape=(E, n, 1), dtype=torch.float32, device=self.device),
            "mask": flags(E, n),
        }, shape=shape)}, shape=(E,))
        self.action_spec = Composite({group: Composite({
            "action": Bounded(-1.0, 1.0, shape=(E, n, 1), dtype=torch.float32,
                              device=self.device)}, shape=shape)}, shape=(E,))
        self.reward_spec = Composite({group: Composite({
            "reward": Unbounded(shape=(E, n, 1), dtype=torch.float32, device=self.device)},
            shape=shape)}, shape=(E,))
        self.done_spec = Composite({
            "done": flags(E, 1), "terminated": flags(E, 1), "truncated": flags(E, 1),
            group: Composite({"done": flags(E, n, 1), "terminated": flags(E, n, 1),
                              "truncated": flags(E, n, 1)}, shape=shape),
        }, shape=(E,))
        if seed is not None:
            self.set_seed(seed)

    # -- EnvBase ----------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        """Row k draws from ``np_random(seed + k)`` from its next reset on."""
        self._seed = seed
        self._rngs = [None] * self.core.n_encounters
        if seed is not None:
            self._rngs = [seeding.np_random(int(seed) + k)[0]
                          for k in range(self.core.n_encounters)]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        core = self.core
        idx = np.arange(core.n_encounters)
        if tensordict is not None:
            r = tensordict.get("_reset", None)
            if r is None:  # only per-agent flags: an encounter restarts when all are set
                r = tensordict.get((self.group, "_reset"), None)
                r = None if r is None else r.reshape(core.n_encounters, -1).all(-1)
            if r is not None:
                idx = np.flatnonzero(r.reshape(core.n_encounters).cpu().numpy())
        if idx.size:
            init = np.empty((idx.size, core.n_aircraft, 3))
            for m, k in enumerate(idx.tolist()):
                rng = self._rngs[k]
                if rng is None:
                    rng = self._rngs[k] = seeding.np_random(None)[0]
                init[m] = self.scenario.sample_encounter(rng)
            core.reset(init, idx)
        status = core.status[:, self._sel]
        return self._output(status == ACTIVE, status, with_reward=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        core = self.core
        act = tensordict.get((self.group, "action"))
        a = act.detach().reshape(core.n_encounters, -1).cpu().numpy()
        if not np.isfinite(a).all():
            raise ValueError("actions are not finite (NaN or inf) in encounter(s) "
                             f"{np.flatnonzero(~np.isfinite(a).all(1)).tolist()[:10]}")
        acts = self._actions
        acts[:, self._sel] = a
        for i, pol, obs_i, info_i in self._scripted:
            acts[:, i] = pol.act(obs_i, info_i)
        flying = core.status[:, self._sel] == ACTIVE
        core.step(acts)
        return self._output(flying, core.status[:, self._sel], with_reward=True)

    def _step_proc_data(self, next_tensordict_out: TensorDictBase) -> TensorDictBase:
        """Nothing to complete: :meth:`_step` returns every reward and done key of the specs in
        their shapes (``check_env_specs`` checks it), so TorchRL's per-step pass that reshapes
        rewards and fills missing done keys (a third of the env's own time at 1,024
        encounters) is skipped. Should TorchRL rename the hook, its generic pass runs again:
        slower, same data."""
        return next_tensordict_out

    def _output(self, mask: np.ndarray, status: np.ndarray, with_reward: bool) -> TensorDict:
        """The group's and the root's entries from the core's arrays (fresh arrays, filled by
        one compiled call: the collector keeps every step's TensorDict)."""
        core, E, n = self.core, self.core.n_encounters, int(self.learners.size)
        obs, cost, reward, flags, root = _pack(core.obs, core.O, status, mask, self.learners)
        g: dict[Any, Any] = {
            "observation": torch.from_numpy(obs),
            "cost": torch.from_numpy(cost),
            "mask": torch.from_numpy(mask.copy()),
            "done": torch.from_numpy(flags[:, :, 0:1]),
            "terminated": torch.from_numpy(flags[:, :, 1:2]),
            "truncated": torch.from_numpy(flags[:, :, 2:3]),
        }
        if with_reward:
            g["reward"] = torch.from_numpy(reward)
        root_entries: dict[Any, Any] = {
            "done": torch.from_numpy(root[:, 0:1]),
            "terminated": torch.from_numpy(root[:, 1:2]),
            "truncated": torch.from_numpy(root[:, 2:3]),
        }
        if self.device == _CPU:  # the tensors are on it already: no checks, no moves, and
            # TorchRL's set("next", ...) finds the env's device and copies nothing either
            root_entries[self.group] = TensorDict._new_unsafe(
                g, batch_size=torch.Size((E, n)), device=_CPU)
            return TensorDict._new_unsafe(root_entries, batch_size=torch.Size((E,)), device=_CPU)
        root_entries[self.group] = TensorDict(g, batch_size=(E, n))
        return TensorDict(root_entries, batch_size=(E,)).to(self.device)


_CPU = torch.device("cpu")


@njit(cache=True)
def _pack(obs_all: np.ndarray, O: np.ndarray, status: np.ndarray, mask: np.ndarray,
          learners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                         np.ndarray]:
    """Per agent: observation, cost and reward (0 where not ``mask``), flags (done,
    terminated, truncated); per encounter: (done, terminated, truncated) of every agent."""
    E, n, D = obs_all.shape[0], learners.shape[0], obs_all.shape[2]
    obs = np.empty((E, n, D), dtype=np.float32)
    cost = np.zeros((E, n, 1), dtype=np.float32)
    reward = np.zeros((E, n, 1), dtype=np.float32)
    flags = np.zeros((E, n, 3), dtype=np.bool_)
    root = np.zeros((E, 3), dtype=np.bool_)
    for e in range(E):
        all_done = True
        any_trunc = False
        for a in range(n):
            i = learners[a]
            for d in range(D):
                obs[e, a, d] = obs_all[e, i, d]
            if mask[e, a]:
                cost[e, a, 0] = O[e, i, O_COST]
                reward[e, a, 0] = O[e, i, O_REWARD]
            s = status[e, a]
            term = (s == GOAL) | (s == COLLISION)
            trunc = s == TIMEOUT
            flags[e, a, 0] = term or trunc
            flags[e, a, 1] = term
            flags[e, a, 2] = trunc
            all_done = all_done and (term or trunc)
            any_trunc = any_trunc or trunc
        root[e, 0] = all_done
        root[e, 1] = all_done and not any_trunc
        root[e, 2] = all_done and any_trunc
    return obs, cost, reward, flags, root
