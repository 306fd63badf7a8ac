"""RLlib: the adapter's episodes, and multi-agent PPO with a shared policy on it.

``ray[rllib]`` pins its own gymnasium, so these run in a venv of their own (.ci/run makes it)
and are skipped where RLlib is not installed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason="needs acas_marl[rllib]")

from acas_marl.rllib import SHARED, AcasRLlibEnv, shared_policy_ppo


@pytest.mark.parametrize("scenario", ["paper", "cooperative_pair", "two_intruders"])
def test_episodes_end_for_rllib_whichever_way_agents_finish(scenario: str) -> None:
    env = AcasRLlibEnv({"scenario": scenario})
    assert env.possible_agents == [a for a in env.base.possible_agents
                                   if env.base.scenario.aircraft[env.base.scenario.index(a)]
                                   .control == "learn"]
    rng = np.random.default_rng(0)
    endings = set()
    for seed in range(12):
        obs, _ = env.reset(seed=seed)
        assert set(obs) == set(env.possible_agents)
        finished: set[str] = set()
        for _ in range(2000):
            acts = {a: rng.uniform(-1, 1, 1).astype(np.float32) for a in obs}
            obs, _, term, trunc, _ = env.step(acts)
            assert not finished & set(obs)  # a finished agent never comes back
            for a in obs:
                assert env.observation_spaces[a].contains(obs[a])
                if term[a] or trunc[a]:
                    finished.add(a)
                    endings.add("terminated" if term[a] else "truncated")
            if term["__all__"] or trunc["__all__"]:
                break
        assert term["__all__"] != trunc["__all__"]
        assert finished == set(env.possible_agents) and not env.agents
    assert "terminated" in endings


def test_render_takes_rllibs_argument() -> None:
    env = AcasRLlibEnv({"scenario": "paper", "render_mode": "rgb_array"})
    env.reset(seed=0)
    frame = env.render("rgb_array")
    assert frame is not None and frame.ndim == 3
    env.close()


def test_rllib_env_checker_accepts_it() -> None:
    from ray.rllib.utils.pre_checks.env import check_multiagent_environments

    check_multiagent_environments(AcasRLlibEnv({"scenario": "cooperative_pair"}))


@pytest.fixture(scope="module")
def ray_local():  # type: ignore[no-untyped-def]
    import ray
    import torch

    torch.set_num_threads(1)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["cooperative_pair", "paper"])
def test_two_iterations_of_shared_policy_ppo(ray_local, scenario: str) -> None:  # type: ignore[no-untyped-def]
    import torch

    config = shared_policy_ppo(scenario).training(
        train_batch_size_per_learner=500, minibatch_size=250, num_epochs=1)
    algo = config.build_algo()
    try:
        module = algo.get_module(SHARED)
        before = [p.detach().clone() for p in module.parameters()]
        results = [algo.train() for _ in range(2)]
        after = list(module.parameters())
        # one module for every agent: the pair's two aircraft both fed it
        assert set(algo.config.policies) == {SHARED}
        assert results[-1]["num_env_steps_sampled_lifetime"] >= 1000
        loss = results[-1]["learners"][SHARED]["total_loss"]
        assert math.isfinite(float(loss))
        assert any(not torch.equal(b, a.detach()) for b, a in zip(before, after, strict=True))
        if scenario == "cooperative_pair":
            steps = results[-1]["env_runners"]["num_agent_steps_sampled_lifetime"]
            assert set(steps) == {"ownship_0", "ownship_1"}
    finally:
        algo.stop()
