"""RLlib (extra ``[rllib]``): the airspace as an RLlib ``MultiAgentEnv`` of the new API stack.

RLlib's own ``ParallelPettingZooEnv`` does not fit this env: it ends an episode only when every
agent is terminated (``terminateds["__all__"] = all(terminateds)``) or every agent truncated,
each separately, so an encounter whose ownship reaches its goal (terminated) while the traffic
is truncated never ends for RLlib, which steps the finished env and stops with
``EpisodeFinishedError``; and it calls ``render(self.render_mode)``, which our ``render()``
does not take. :class:`AcasRLlibEnv` ends the episode when no agent is left, whichever way each
finished; takes its agents and spaces from the env's ``possible_agents`` (the learning
aircraft: the scripted ones are flown inside by
:class:`acas_marl.envs.wrappers.ScriptedAgents`); and renders with the env's mode.

Multi-agent PPO with one policy shared by every learning aircraft::

    from ray.rllib.algorithms.ppo import PPOConfig
    from acas_marl.rllib import AcasRLlibEnv, shared_policy_ppo

    config = shared_policy_ppo("cooperative_pair")   # a PPOConfig, ready to tune
    algo = config.build_algo()
    for _ in range(10):
        print(algo.train()["env_runners"]["episode_return_mean"])

``examples/`` style script: ``python -m acas_marl.rllib cooperative_pair 5`` trains 5
iterations and prints their mean episode returns.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any

from ray.rllib.env.multi_agent_env import MultiAgentEnv

from acas_marl.envs.parallel import AcasParallelEnv
from acas_marl.envs.wrappers import ScriptedAgents

#: The id of the policy (RLModule) every learning aircraft shares in :func:`shared_policy_ppo`.
SHARED = "shared"


class AcasRLlibEnv(MultiAgentEnv):
    """The learning aircraft of a scenario as the agents of an RLlib ``MultiAgentEnv``.

    Args:
        config: RLlib's ``env_config``: ``scenario`` (a name, a YAML path or a
            :class:`acas_marl.sim.scenario.Scenario`; default ``"paper"``), ``render_mode``,
            ``numeric_infos`` (see :class:`AcasParallelEnv`), and any scenario override
            (``dt``, ``t_episode``, ...).

    Episodes are those of ``ScriptedAgents(acas_marl.parallel_env(scenario))``: the same
    observations, rewards and infos. ``terminateds["__all__"]`` or ``truncateds["__all__"]``
    is True on the step after which no agent flies (truncated when some agent's episode ended
    by the time limit in that last step, terminated otherwise); a finished agent is not
    returned again.
    """

    def __init__(self, config: Mapping[str, Any] | None = None) -> None:
        cfg = dict(config or {})
        scenario = cfg.pop("scenario", "paper")
        render_mode = cfg.pop("render_mode", None)
        self.base = AcasParallelEnv(scenario, render_mode=render_mode, **cfg)
        self.env = ScriptedAgents(self.base)
        names: list[str] = list(self.env.possible_agents)
        self.possible_agents = list(names)
        self.agents: list[Any] = []  # RLlib types it list[AgentID]
        self.observation_spaces = {a: self.base.observation_space(a) for a in names}
        self.action_spaces = {a: self.base.action_space(a) for a in names}
        self.render_mode = render_mode
        super().__init__()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[Any, Any], dict[Any, Any]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.agents)
        return obs, infos

    def step(  # type: ignore[override]  # RLlib's dicts, not gymnasium.Env's tuple
        self, action_dict: dict[Any, Any]
    ) -> tuple[dict[Any, Any], dict[Any, Any], dict[Any, Any], dict[Any, Any], dict[Any, Any]]:
        obs, rewards, terms, truncs, infos = self.env.step(dict(action_dict))
        self.agents = list(self.env.agents)
        over = not self.agents
        truncated = over and any(truncs.values())
        terminateds: dict[Any, Any] = {**terms, "__all__": over and not truncated}
        truncateds: dict[Any, Any] = {**truncs, "__all__": truncated}
        return obs, rewards, terminateds, truncateds, infos

    def render(self, *args: Any, **kwargs: Any) -> Any:  # type: ignore[override]
        """The env's frame in its own ``render_mode`` (arguments, as RLlib passes, ignored)."""
        return self.base.render()

    def close(self) -> None:
        self.env.close()


def shared_policy_ppo(scenario: str = "cooperative_pair", **env_config: Any) -> Any:
    """A ``PPOConfig`` (new API stack) of multi-agent PPO on ``scenario`` in which every
    learning aircraft acts with one shared policy (parameter sharing), sampled in the driver
    (``num_env_runners=0``) with small batches suited to one machine; change it as any
    ``PPOConfig`` (``.env_runners(num_env_runners=8)``, ``.training(...)``)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    return (
        PPOConfig()
        .environment(AcasRLlibEnv, env_config={"scenario": scenario, **env_config})
        .multi_agent(policies={SHARED}, policy_mapping_fn=lambda agent_id, *a, **k: SHARED)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={SHARED: RLModuleSpec()}))
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
        .training(train_batch_size_per_learner=2000, minibatch_size=250, num_epochs=2, lr=3e-4)
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m acas_marl.rllib [SCENARIO] [ITERATIONS]``: train and print each iteration."""
    import ray

    args = list(sys.argv[1:] if argv is None else argv)
    scenario = args[0] if args else "cooperative_pair"
    iterations = int(args[1]) if len(args) > 1 else 5
    ray.init(include_dashboard=False, log_to_driver=False)
    try:
        algo = shared_policy_ppo(scenario).build_algo()
        for k in range(iterations):
            r = algo.train()["env_runners"]
            print(f"iteration {k + 1}: {r.get('num_episodes', 0)} episodes, mean return "
                  f"{r.get('episode_return_mean', float('nan')):.1f}", flush=True)
        algo.stop()
    finally:
        ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
