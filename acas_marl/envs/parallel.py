"""The ACAS 2D airspace as a PettingZoo parallel environment (every aircraft is an agent)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from acas_marl.envs.info import InfoBuilder
from acas_marl.envs.rendering import Renderer
from acas_marl.sim.core import (
    ACTIVE,
    O_REWARD,
    Core,
)
from acas_marl.sim.observation import observation_bounds, observation_names
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import resolve_scenario


class EpisodeFinishedError(RuntimeError):
    """``step()`` was called before ``reset()`` or after every agent finished."""


class AcasParallelEnv(ParallelEnv):
    """
    | Import             | ``acas_marl.parallel_env(scenario="paper")``                      |
    |--------------------|-------------------------------------------------------------------|
    | Agents             | one per aircraft: ``ownship``, ``traffic_0`` in the paper scenario |
    | Parallel API       | yes (``acas_marl.env()`` is the AEC version)                      |
    | Action shape       | (1,)                                                              |
    | Action values      | [-1, 1]                                                           |
    | Observation shape  | (5 + 3 K,), (7 + 3 K,) with the ``sincos`` heading encoding       |

    ## Description
    The 2D airspace of "Towards Safe Deep Reinforcement Learning for Autonomous Airborne
    Collision Avoidance Systems" (AIAA SciTech 2022): aircraft fly at constant speed and steer by
    commanding lateral acceleration; an aircraft with a goal tries to reach its waypoint without
    a near mid-air collision (NMAC). Geometry and the intended form of the paper's misprinted
    reward equations follow docs/model.md#reading-the-paper. Frame: x East, y North (m);
    headings in degrees counter-clockwise from East.

    Every aircraft of the scenario is an agent. Scripted aircraft (the paper's straight-flying
    traffic) are agents too; :class:`acas_marl.envs.wrappers.ScriptedAgents` flies them and
    leaves the learning ones. All physics, rewards and observations come from
    :class:`acas_marl.sim.core.Core`, the same compiled code the batched engines use.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the commanded lateral acceleration as a fraction of the
    aircraft's limit (4 g in the paper), so the turn rate is ``a * a_lat_max / V`` rad/s (eq. 3).
    Values outside [-1, 1] are clipped; NaN or inf raise ``ValueError``.

    ## Observation Space
    Eq. 21 of the aircraft relative to its most threatening intruder, then K - 1 further
    intruders (K = ``observation.n_intruders``, 1 in the paper). Intruders are ordered by threat:
    those closing (v_closing <= 0) first, each group nearest first. With ``normalise`` (default)
    the authors' scaling is used:

    | Num | Feature    | Normalised as                     | Unit (raw) |
    |-----|------------|-----------------------------------|------------|
    | 0   | t          | t / T_episode                     | s          |
    | 1   | psi        | psi / 360                         | deg        |
    | 2   | d_dev      | d_dev / (V T_episode)             | m          |
    | 3   | d_goal     | d_goal / d_goalmax                | m          |
    | 4   | phi_goal   | phi_goal / 360                    | deg        |
    | 5   | d_sep      | d_sep / (D + 2 V_max T_episode)   | m          |
    | 6   | d_cpa      | d_cpa / D                         | m          |
    | 7   | v_closing  | v_closing / (V + V_max)           | m/s        |

    D is the airspace diagonal, d_goalmax = d_goal(0) + V T_episode, V the aircraft's speed and
    V_max the fastest aircraft's (both 40 m/s in the paper, so the last row is the authors'
    v_closing / 2V). ``heading_encoding="sincos"`` replaces psi and phi_goal with their sine and
    cosine (7 own features): the paper's psi/360 jumps from 1 to 0 at East, where the ownship
    starts. Missing intruders are padded with (1, 1, 1) (far, wide miss, diverging; raw: the
    maximum separation and closing speed). An aircraft without a goal sees 0 for d_dev, d_goal
    and phi_goal. The space's bounds follow from the physics (``core.observation_bounds``).

    ## Rewards
    For an aircraft with a goal, eq. 23: ``R = d_t R_step + R_terminal`` with
    ``d_t = 1 - t / T_episode`` (t after the step; 1 when ``time_discount`` is off),
    ``R_terminal`` = +1000 on reaching the goal, -1000 on a collision (eq. 25), and eq. 26:
    ``R_step = R_phi R_dcpa R_ddev`` while the most threatening intruder closes
    (v_closing <= 0) and ``R_phi R_dgoal`` once it diverges (or when there is none), where
    ``R_phi = (1 - Δφ/180)^4`` (eq. 27), ``R_dcpa = min(1, (|d_cpa| / D_safe)^4)`` with
    ``D_safe = 4 R_collision`` (eq. 28), ``R_ddev = (1 - |d_dev| / D_devmax)^0.5`` for
    ``|d_dev| <= D_devmax = d_goal(0) / 2``, else 0 (eq. 29 as intended), and
    ``R_dgoal = min(1, (1 - d_goal / d_goalmax)^4)`` (eq. 30 as intended). An aircraft without a
    goal gets 0. With ``reward_mode="shared"`` every learning aircraft with a goal receives the
    mean reward of those still flying at the start of the step (terminal rewards included).
    The reward at reset is 0.

    ## Starting State
    Drawn from the scenario's encounter model by the env's own generator, seeded by
    ``reset(seed=...)``. The paper: ownship at (9.6, 100) m heading at the goal (291.2, 100) m
    +- U(3) deg; traffic at the North-East corner (310.4, 190.4) m heading U(185, 245) deg or the
    South-East corner (310.4, 9.6) m heading U(115, 175) deg, with equal probability; 40 m/s.

    ## Episode End
    After all aircraft move, in this order (docs/model.md#reading-the-paper):
    1. Termination, collision: two aircraft come closer than the sum of their collision radii
       (19.2 m in the paper) at any time during the step (a pass-through within one large step
       counts). It ends the episode of both.
    2. Termination, goal: an aircraft comes closer than its goal radius (28.8 m) to its goal
       at any time during the step (the step's chord, like the collision test).
    3. Truncation: ``t >= T_episode`` (10 s: 1000 steps of 0.01 s). An aircraft without a goal
       is also truncated once no aircraft with a goal is flying (in the paper, the traffic's
       episode ends with the ownship's).
    Finished aircraft leave the airspace and the ``agents`` list.

    ## Info
    ``infos[agent]`` every step, raw SI values: ``t`` (s), ``x``, ``y`` (m), ``psi`` (deg),
    ``d_goal``, ``d_dev`` (m), ``phi_goal`` (deg) (aircraft with a goal only), ``d_sep``,
    ``d_cpa`` (m), ``v_closing`` (m/s) to the most threatening intruder (inf with none),
    ``r_phi_goal``, ``r_d_cpa``, ``r_d_dev``, ``r_d_goal`` (components, all reported whichever
    phase is active), ``r_step``, ``d_t``, ``r_terminal``, ``cost`` (1.0 when some intruder was
    closer than D_safe during the step, else 0.0: a safe-RL cost channel), ``intruder`` (name of
    the most threatening intruder, or None) and ``outcome`` (None while flying, then ``"goal"``,
    ``"collision"`` or ``"timeout"``; for an aircraft without a goal ``"timeout"`` also means
    the encounter ended).

    ## Arguments
    ``scenario``: a :class:`acas_marl.sim.scenario.Scenario`, a shipped name or a YAML path
    (default ``"paper"``). ``render_mode``: None, ``"rgb_array"`` or ``"human"``.
    ``**overrides``: scenario fields to replace (``dt``, ``t_episode``, ...), and
    ``max_cycles`` (steps per episode, PettingZoo's convention). ``numeric_infos``: every info
    value a number (``intruder`` the aircraft's index, -1 for none; ``outcome`` the
    ``Outcome`` code, 1 while flying), for consumers that stack infos into tensors such as
    TorchRL's ``PettingZooWrapper`` (``acas_marl.torchrl.pettingzoo_env``); default False: the
    names and labels above.

    ## Version History
    * v0: initial release.
    """

    metadata: dict[str, Any] = {
        "name": "acas2d_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: Scenario | str | None = "paper",
        render_mode: str | None = None,
        numeric_infos: bool = False,
        **overrides: Any,
    ) -> None:
        sc = resolve_scenario(scenario, overrides)  # validated after the overrides
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.scenario = sc
        self.render_mode = render_mode
        self.core = Core(sc, 1)
        self.possible_agents: list[str] = list(sc.agents)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._action_space = {
            a: spaces.Box(-1.0, 1.0, (1,), np.float32) for a in self.possible_agents
        }
        self._observation_space = {}
        for i, a in enumerate(self.possible_agents):
            low, high = observation_bounds(sc, i)
            self._observation_space[a] = spaces.Box(low, high, dtype=np.float32)
        self.observation_names = observation_names(sc)
        self.numeric_infos = bool(numeric_infos)
        self._info = [InfoBuilder(sc, i, self.numeric_infos) for i in range(len(sc.aircraft))]
        self._actions = np.zeros((1, len(self.possible_agents)))
        self.np_random, self.np_random_seed = seeding.np_random(None)
        self._seeded = False
        self._renderer: Any = None
        self._trails: list[list[tuple[float, float]]] = []

    # -- spaces ---------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_space[agent]

    # -- episode --------------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None or not self._seeded:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
            self._seeded = True
        init = self.scenario.sample_encounter(self.np_random)
        self.core.reset(init[None])
        flying = self.core.status[0] == ACTIVE  # traffic that sits this encounter out is not
        self.agents = [a for a in self.possible_agents if flying[self._index[a]]]
        obs, infos = self._observe(self.agents)
        if self.render_mode is not None:
            self._trails = [[(float(x), float(y))] for x, y in init[:, :2]]
        if self.render_mode == "human":
            self.render()
        return obs, infos

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise EpisodeFinishedError(
                "step() called with no live agents: the episode has finished (or reset() was "
                "never called); call reset() first"
            )
        index = self._index
        acts = self._actions
        acts[0, :] = 0.0
        for agent, action in actions.items():
            i = index.get(agent)
            if i is None:
                raise KeyError(
                    f"unknown agent {agent!r} in actions; the agents are {self.possible_agents}"
                )
            acts[0, i] = _scalar_action(agent, action)
        live = self.agents
        missing = [a for a in live if a not in actions]
        if missing:
            raise ValueError(f"missing action for live agent(s) {missing}")
        # finished agents' actions are ignored: the core only moves active aircraft
        self.core.step(acts)
        obs, infos = self._observe(live)
        status = self.core.status[0]
        rewards: dict[str, float] = {}
        terminations: dict[str, bool] = {}
        truncations: dict[str, bool] = {}
        O = self.core.O[0]
        still: list[str] = []
        for agent in live:
            i = index[agent]
            rewards[agent] = float(O[i, O_REWARD])
            s = int(status[i])
            terminations[agent] = s == 1 or s == 2
            truncations[agent] = s == 3
            if s == ACTIVE:
                still.append(agent)
        self.agents = still
        if self.render_mode is not None:
            S = self.core.S[0]
            for agent in live:
                i = index[agent]
                self._trails[i].append((float(S[i, 0]), float(S[i, 1])))
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _observe(
        self, agents: list[str]
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        obs_all = self.core.obs[0].copy()  # fresh array each step: returned views stay valid
        obs: dict[str, np.ndarray] = {}
        infos: dict[str, dict[str, Any]] = {}
        for agent in agents:
            i = self._index[agent]
            obs[agent] = obs_all[i]
            infos[agent] = self._info[i].one(self.core, 0)
        return obs, infos

    # -- rendering ------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        if self._renderer is None:

            self._renderer = Renderer(self.scenario, self.render_mode)
        return self._renderer.draw(self.core, self._trails, self.possible_agents)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers for wrappers and policies --------------------------------------------------------
    def policy_input(self, agent: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(observation batch of 1, raw output views) of ``agent``, for scripted policies."""
        i = self._index[agent]
        return self.core.obs[:, i], self.core.policy_input(i)


def _scalar_action(agent: str, action: Any) -> float:
    """One finite float from an action of shape (1,) (or a scalar); a clear error otherwise."""
    try:
        if isinstance(action, np.ndarray):
            if action.size != 1:
                raise ValueError
            value = float(action.reshape(-1)[0])
        elif isinstance(action, (list, tuple)):
            if len(action) != 1:
                raise ValueError
            value = float(action[0])
        else:
            value = float(action)
    except (TypeError, ValueError):
        shape = getattr(action, "shape", None)
        raise ValueError(
            f"action for agent {agent!r} must be one number in [-1, 1] (shape (1,)), got "
            f"{action!r}" + (f" with shape {shape}" if shape is not None else "")
        ) from None
    if not math.isfinite(value):
        raise ValueError(f"action for agent {agent!r} is not finite: {value}")
    return value
