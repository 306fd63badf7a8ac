"""Wrappers that compose: scripted aircraft out, then single-agent Gymnasium or SuperSuit."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper

from acas_marl.sim.policies import Policy, scenario_policies


class ScriptedAgents(BaseParallelWrapper):
    """Fly some agents with scripted policies and expose only the remaining (learning) ones.

    Args:
        env: an :class:`acas_marl.envs.parallel.AcasParallelEnv` (possibly wrapped).
        policies: ``{agent: Policy}``; default: every aircraft whose scenario control is not
            ``learn``, with the policy the scenario names.

    The scripted agents act on the same observations and raw outputs they would see as agents
    (:meth:`AcasParallelEnv.policy_input`). Their rewards and infos are dropped; the infos of
    the last step are kept in :attr:`scripted_infos`.
    """

    def __init__(self, env: ParallelEnv, policies: Mapping[str, Policy] | None = None) -> None:
        super().__init__(env)
        base = env.unwrapped
        if policies is None:
            policies = scenario_policies(base.scenario)
        unknown = [a for a in policies if a not in env.possible_agents]
        if unknown:
            raise KeyError(
                f"policies given for unknown agent(s) {unknown}; "
                f"the agents are {env.possible_agents}"
            )
        self.policies = dict(policies)
        self._base = base
        self.possible_agents = [a for a in env.possible_agents if a not in self.policies]
        self.agents: list[str] = []
        self.scripted_infos: dict[str, dict[str, Any]] = {}

    def _split(self, d: dict[str, Any]) -> dict[str, Any]:
        return {a: v for a, v in d.items() if a not in self.policies}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = [a for a in self.env.agents if a not in self.policies]
        self.scripted_infos = {a: infos[a] for a in self.policies if a in infos}
        return self._split(obs), self._split(infos)

    def step(self, actions: Mapping[str, Any]) -> tuple[dict[str, Any], ...]:
        full = dict(actions)
        for agent in self.env.agents:
            policy = self.policies.get(agent)
            if policy is not None:
                if agent in actions:
                    raise ValueError(f"agent {agent!r} is scripted; do not pass it an action")
                obs, info = self._base.policy_input(agent)
                full[agent] = np.asarray(policy.act(obs, info), dtype=np.float64)
        obs, rew, term, trunc, infos = self.env.step(full)
        self.agents = [a for a in self.env.agents if a not in self.policies]
        self.scripted_infos = {a: infos[a] for a in self.policies if a in infos}
        return (
            self._split(obs),
            self._split(rew),
            self._split(term),
            self._split(trunc),
            self._split(infos),
        )

    def observation_space(self, agent: str) -> Any:
        return self.env.observation_space(agent)

    def action_space(self, agent: str) -> Any:
        return self.env.action_space(agent)
