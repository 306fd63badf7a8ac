"""The one-encounter reference path: the episodes of :func:`acas_marl.evaluation.engine.run_batched`
played one at a time through ``acas_marl.parallel_env`` (tests and benchmarks check the batched
engine against it)."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

import numpy as np

from acas_marl.envs.parallel import AcasParallelEnv
from acas_marl.envs.wrappers import ScriptedAgents
from acas_marl.evaluation.controllers import Controller, SB3Controller
from acas_marl.evaluation.engine import EpisodeResults, all_controllers
from acas_marl.sim.core import A_PATH, A_T_END, TIMEOUT
from acas_marl.sim.outcome import Outcome
from acas_marl.sim.policies import Policy
from acas_marl.sim.scenario import Scenario

__all__ = ["run_reference"]


def run_reference(
    scenario: Scenario,
    seeds: np.ndarray | Sequence[int],
    controllers: Mapping[int, Controller],
    use_predict: bool = False,
) -> EpisodeResults:
    """The same episodes, one at a time, through ``acas_marl.parallel_env`` + ``ScriptedAgents``.

    Scripted :class:`acas_marl.sim.policies.Policy` controllers are flown by
    :class:`acas_marl.envs.wrappers.ScriptedAgents`; any other controller (an
    :class:`SB3Controller`) is called once per step on the agent's observation from the env
    (a batch of one), or, with
    ``use_predict``, through ``model.predict(obs, deterministic=True)`` as a user would (about
    five times slower). Outcomes and episode lengths come from the env's infos and its step
    count; the accumulators from the env's own one-encounter core. Slow: for tests and
    benchmarks.
    """

    t0 = time.perf_counter()
    seeds = np.asarray(seeds, dtype=np.int64)
    n = int(seeds.shape[0])
    ctrl = all_controllers(scenario, controllers)
    base = AcasParallelEnv(scenario)
    names = base.possible_agents
    scripted = {names[i]: c for i, c in ctrl.items() if isinstance(c, Policy)}
    learned = {names[i]: c for i, c in ctrl.items() if not isinstance(c, Policy)}

    def call(agent: str, obs: np.ndarray) -> np.ndarray:
        c = learned[agent]
        if use_predict and isinstance(c, SB3Controller):
            return c.predict_one(obs)
        _, info = base.policy_input(agent)
        return np.asarray(c.act(obs[None], info), dtype=np.float64).reshape(1)

    env = ScriptedAgents(base, policies=scripted)
    N = len(names)
    outcome = np.zeros((n, N), dtype=np.int8)
    steps_out = np.zeros(n, dtype=np.int64)
    acc = np.zeros((n, N, A_T_END + 1 - A_PATH))
    for k, s in enumerate(seeds.tolist()):
        obs, _ = env.reset(seed=int(s))
        final: dict[str, int] = {}
        n_steps = 0
        while base.agents:
            actions = {a: call(a, obs[a]) for a in env.agents}
            obs, _, _, _, infos = env.step(actions)
            n_steps += 1
            for a, info in {**infos, **env.scripted_infos}.items():
                if info["outcome"] is not None:
                    final[a] = int(Outcome.from_label(info["outcome"]))
        for i, a in enumerate(names):
            outcome[k, i] = final.get(a, TIMEOUT)
        steps_out[k] = n_steps
        acc[k] = base.core.S[0, :, A_PATH : A_T_END + 1]
    return EpisodeResults(
        scenario, seeds, outcome, steps_out, acc, wall_s=time.perf_counter() - t0
    )


# --- summaries ----------------------------------------------------------------------------------
