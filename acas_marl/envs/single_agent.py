"""The single-agent Gymnasium reduction: one aircraft learns, every other one is scripted."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from acas_marl.envs.parallel import AcasParallelEnv, EpisodeFinishedError
from acas_marl.envs.wrappers import ScriptedAgents
from acas_marl.sim.policies import single_learner_policies
from acas_marl.sim.scenario import Scenario

#: The id registered on ``import acas_marl``.
ENV_ID = "acas_marl/Acas2D-v0"


class AcasGymEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """
    | Import             | ``gymnasium.make("acas_marl/Acas2D-v0", scenario="paper")``      |
    |--------------------|-------------------------------------------------------------------|
    | Agent              | the scenario's one learning aircraft (``ownship`` in the paper)   |
    | Action space       | ``Box(-1, 1, (1,), float32)``                                     |
    | Observation space  | ``Box((5 + 3 K,))``, ``(7 + 3 K,)`` with ``sincos`` headings      |

    ## Description
    The paper's training problem: one aircraft (the *ownship*) learns to reach its waypoint
    without a near mid-air collision while every other aircraft is flown by its scenario policy
    (the paper's traffic flies straight). This is
    ``acas_marl.envs.wrappers.ScriptedAgents(acas_marl.parallel_env(...))`` seen from the learning
    aircraft: the physics, rewards, observations and infos are those of
    :class:`acas_marl.envs.parallel.AcasParallelEnv`, whose docstring documents them in full.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the commanded lateral acceleration as a fraction of the
    aircraft's limit (4 g in the paper). Values outside [-1, 1] are clipped by the core.

    ## Observation Space
    Eq. 21 of the learning aircraft relative to its most threatening intruder (then K - 1
    further intruders), normalised as the authors did; see :class:`AcasParallelEnv`.
    ``heading_encoding="sincos"`` (``observation=ObservationParams(heading_encoding="sincos")``)
    replaces psi and phi_goal with their sine and cosine.

    ## Rewards
    The learning aircraft's reward of eqs. 23-30 as intended (docs/model.md#reading-the-paper): a
    time-discounted shaping term while flying, +1000 on reaching the goal, -1000 on a collision.

    ## Starting State
    The scenario's encounter model, drawn by the parallel env's generator. ``reset(seed=s)``
    gives the same encounter as ``AcasParallelEnv.reset(seed=s)``, i.e.
    ``scenario.sample_encounter(gymnasium.utils.seeding.np_random(s)[0])``; the scripted
    aircraft's tracks depend only on that draw and on their policies, so two policies reset with
    the same seeds meet the same traffic.

    ## Episode End
    ``terminated``: the learning aircraft reached its goal or collided. ``truncated``: it ran
    out of time (``T_episode``, 10 s = 1000 steps in the paper). ``info["outcome"]`` says which
    (``"goal"``, ``"collision"``, ``"timeout"``; None while flying).

    ## Info
    The learning aircraft's info dict of the parallel env, every step and at reset (raw SI:
    ``t``, ``x``, ``y``, ``psi``, ``d_goal``, ``d_dev``, ``phi_goal``, ``d_sep``, ``d_cpa``,
    ``v_closing``, the reward components, ``cost``, ``intruder``, ``outcome``).

    ## Arguments
    ``scenario``: a :class:`acas_marl.sim.scenario.Scenario`, a shipped name or a YAML path.
    ``render_mode``: None, ``"rgb_array"`` or ``"human"``. ``agent``: the learning aircraft;
    required when the scenario has more than one learning aircraft (the others then fly
    straight, like the paper's baseline). ``**overrides``: scenario fields to replace
    (``dt``, ``t_episode``, ``observation``, ``reward``, ...) and ``max_cycles``.

    ## Version History
    * v0: initial release.
    """

    metadata: dict[str, Any] = {
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
    }

    def __init__(
        self,
        scenario: Scenario | str | None = "paper",
        render_mode: str | None = None,
        agent: str | None = None,
        **overrides: Any,
    ) -> None:
        base = AcasParallelEnv(scenario=scenario, render_mode=render_mode, **overrides)
        sc = base.scenario
        agent, policies = single_learner_policies(sc, agent, "the single-agent env")
        self.scenario = sc
        self.agent = agent
        self.render_mode = render_mode
        self.parallel_env = base
        self.scripted_agents = ScriptedAgents(base, policies)
        self.observation_space: spaces.Box = base.observation_space(agent)
        self.action_space: spaces.Box = base.action_space(agent)
        self._action_dict: dict[str, Any] = {agent: None}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, infos = self.scripted_agents.reset(seed=seed, options=options)
        # one generator: the parallel env's, which draws the encounter
        self._np_random = self.parallel_env.np_random
        self._np_random_seed = self.parallel_env.np_random_seed
        return obs[self.agent], infos[self.agent]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        acts = self._action_dict
        acts[self.agent] = action
        obs, rew, term, trunc, infos = self.scripted_agents.step(acts)
        a = self.agent
        if a not in obs:
            raise EpisodeFinishedError(
                f"step() called after {a!r} finished its episode; call reset() first"
            )
        return obs[a], rew[a], term[a], trunc[a], infos[a]

    def render(self) -> np.ndarray | None:
        return self.parallel_env.render()

    def close(self) -> None:
        self.parallel_env.close()
