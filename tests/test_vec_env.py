"""BatchedVecEnv: SB3's VecEnv contract, and step-for-step equality with DummyVecEnv."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

import acas_marl
from acas_marl.envs.single_agent import AcasGymEnv as _GymEnv
from acas_marl.envs.vec_env import BatchedVecEnv
from acas_marl.envs.wrappers import ScriptedAgents
from acas_marl.errors import UserError
from acas_marl.sim.policies import StraightFlight

torch.set_num_threads(1)


def _dummy(n: int, **overrides: Any) -> DummyVecEnv:
    return DummyVecEnv([lambda: Monitor(_GymEnv("paper", **overrides)) for _ in range(n)])


def _assert_same_info(batched: dict[str, Any], dummy: dict[str, Any]) -> None:
    for key, value in dummy.items():
        if key == "episode":
            assert batched[key]["r"] == value["r"]
            assert batched[key]["l"] == value["l"]
        elif key == "terminal_observation":
            np.testing.assert_array_equal(batched[key], value)
        else:
            assert batched[key] == value, key


def test_spaces_shapes_and_dtypes() -> None:
    env = BatchedVecEnv("paper", n_envs=5, seed=0)
    single = _GymEnv("paper")
    assert env.observation_space == single.observation_space
    assert env.action_space == single.action_space
    obs = env.reset()
    assert obs.shape == (5, *env.observation_space.shape)
    assert obs.dtype == np.float32
    assert all(env.observation_space.contains(o) for o in obs)
    obs, rewards, dones, infos = env.step(np.zeros((5, 1), dtype=np.float32))
    assert obs.shape == (5, *env.observation_space.shape) and obs.dtype == np.float32
    assert rewards.shape == (5,) and rewards.dtype == np.float32
    assert dones.shape == (5,) and dones.dtype == np.bool_
    assert isinstance(infos, list) and len(infos) == 5
    assert all(isinstance(i, dict) and i["TimeLimit.truncated"] is False for i in infos)
    # 1-D actions are accepted too
    env.step(np.zeros(5))


def test_same_episodes_as_dummy_vec_env() -> None:
    """Observations, rewards, dones and end-of-episode infos equal, step for step."""
    n = 4
    batched = BatchedVecEnv("paper", n_envs=n, seed=11)
    dummy = _dummy(n)
    dummy.seed(11)
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    for k in range(n):
        assert batched.reset_infos[k] == dummy.reset_infos[k]
    rng = np.random.default_rng(0)
    episodes = 0
    outcomes = set()
    for _ in range(2500):
        actions = rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32)
        ob, rb, db, ib = batched.step(actions)
        od, rd, dd, id_ = dummy.step(actions)
        np.testing.assert_array_equal(ob, od)
        np.testing.assert_array_equal(rb, rd)
        np.testing.assert_array_equal(db, dd)
        for k in range(n):
            assert ib[k]["TimeLimit.truncated"] == id_[k]["TimeLimit.truncated"]
            if dd[k]:
                episodes += 1
                outcomes.add(id_[k]["outcome"])
                _assert_same_info(ib[k], id_[k])
                assert batched.reset_infos[k] == dummy.reset_infos[k]
    assert episodes >= 8
    assert len(outcomes) >= 2
    # reset() without a seed continues each env's generator, as DummyVecEnv does
    np.testing.assert_array_equal(batched.reset(), dummy.reset())


@pytest.mark.parametrize(
    ("scenario", "agent"),
    [("two_intruders", None), ("random_encounters", None), ("cooperative_pair", "ownship_1")],
)
def test_same_episodes_as_dummy_on_other_scenarios(scenario: str, agent: str | None) -> None:
    """Several intruders (threat ordering), other encounter models, a second learner flown
    straight: still step for step the DummyVecEnv's episodes."""
    n = 3
    kwargs = {} if agent is None else {"agent": agent}
    batched = BatchedVecEnv(scenario, n_envs=n, seed=2, **kwargs)
    dummy = DummyVecEnv([lambda: Monitor(_GymEnv(scenario, **kwargs)) for _ in range(n)])
    dummy.seed(2)
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(1200):
        actions = rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32)
        ob, rb, db, ib = batched.step(actions)
        od, rd, dd, id_ = dummy.step(actions)
        np.testing.assert_array_equal(ob, od)
        np.testing.assert_array_equal(rb, rd)
        np.testing.assert_array_equal(db, dd)
        for k in np.flatnonzero(dd).tolist():
            ends += 1
            _assert_same_info(ib[k], id_[k])
    assert ends >= 3


def test_full_info_matches_every_step() -> None:
    n = 3
    batched = BatchedVecEnv("paper", n_envs=n, seed=5, full_info=True)
    dummy = _dummy(n)
    dummy.seed(5)
    batched.reset()
    dummy.reset()
    actions = np.full((n, 1), 0.3, dtype=np.float32)
    for _ in range(700):
        _, _, _, ib = batched.step(actions)
        _, _, _, id_ = dummy.step(actions)
        for k in range(n):
            assert set(ib[k]) == set(id_[k])
            _assert_same_info(ib[k], id_[k])


def test_first_episode_is_parallel_env_reset_with_seed_plus_k() -> None:
    n, seed = 3, 40
    env = BatchedVecEnv("paper", n_envs=n)
    env.seed(seed)
    obs = env.reset()
    for k in range(n):
        par = ScriptedAgents(acas_marl.parallel_env("paper"))
        first, _ = par.reset(seed=seed + k)
        np.testing.assert_array_equal(obs[k], first["ownship"])


def test_auto_reset_and_terminal_observation() -> None:
    """terminal_observation is the last real observation; the returned one starts anew."""
    env = BatchedVecEnv("paper", n_envs=2, seed=3)
    par = ScriptedAgents(acas_marl.parallel_env("paper"))
    par.reset(seed=3)
    env.reset()
    zeros = np.zeros((2, 1), dtype=np.float32)
    for step in range(1, 2000):
        obs, _, dones, infos = env.step(zeros)
        pobs, _, pterm, ptrunc, pinfos = par.step({"ownship": zeros[0]})
        if dones[0]:
            assert pterm["ownship"] or ptrunc["ownship"]
            np.testing.assert_array_equal(infos[0]["terminal_observation"], pobs["ownship"])
            assert infos[0]["outcome"] == pinfos["ownship"]["outcome"] is not None
            assert infos[0]["episode"]["l"] == step
            next_obs, _ = par.reset()  # continues the generator of seed 3
            np.testing.assert_array_equal(obs[0], next_obs["ownship"])
            assert obs[0][0] == 0.0  # t / T of a fresh episode
            assert env.core.steps[0] == 0
            return
        assert not (pterm["ownship"] or ptrunc["ownship"])
        np.testing.assert_array_equal(obs[0], pobs["ownship"])
    pytest.fail("no episode ended")


def test_time_limit_truncation() -> None:
    env = BatchedVecEnv("paper", n_envs=6, seed=0, max_cycles=30)
    env.reset()
    zeros = np.zeros((6, 1), dtype=np.float32)
    for _ in range(29):
        _, _, dones, infos = env.step(zeros)
        assert not dones.any()
        assert not any(i["TimeLimit.truncated"] for i in infos)
    _, _, dones, infos = env.step(zeros)
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["outcome"] == "timeout"
        assert info["episode"]["l"] == 30
    assert (env.core.steps == 0).all()


def test_goal_is_not_truncation() -> None:
    env = BatchedVecEnv("paper", n_envs=8, seed=1)
    env.reset()
    zeros = np.zeros((8, 1), dtype=np.float32)
    seen: set[str] = set()
    for _ in range(1000):
        _, _, dones, infos = env.step(zeros)
        for k in np.flatnonzero(dones):
            seen.add(infos[k]["outcome"])
            assert infos[k]["TimeLimit.truncated"] is False  # goal or collision
        if dones.all() or len(seen) == 2:
            break
    assert seen <= {"goal", "collision"} and seen


def test_bad_input() -> None:
    env = BatchedVecEnv("paper", n_envs=2, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 1)))
    with pytest.raises(UserError, match="n_envs"):
        BatchedVecEnv("paper", n_envs=0)
    with pytest.raises(UserError, match="not an aircraft"):
        BatchedVecEnv("paper", n_envs=2, agent="nobody")
    with pytest.raises(UserError, match="policies"):
        BatchedVecEnv("paper", n_envs=2, policies={"ownship": StraightFlight()})


def test_attributes_and_wrappers() -> None:
    env = BatchedVecEnv("paper", n_envs=3, seed=0)
    assert env.get_attr("agent") == ["ownship"] * 3
    assert env.env_is_wrapped(Monitor) == [True] * 3
    assert env.env_is_wrapped(gymnasium.Wrapper, indices=[0]) == [False]
    with pytest.warns(UserWarning, match="Monitor"):  # VecMonitor sees env_is_wrapped(Monitor)
        monitored = VecMonitor(BatchedVecEnv("paper", n_envs=3, seed=0, max_cycles=10))
    monitored.reset()
    for _ in range(10):
        _, _, dones, infos = monitored.step(np.zeros((3, 1), dtype=np.float32))
    assert dones.all() and all(i["episode"]["l"] == 10 for i in infos)


def test_ppo_learns_on_batched_env() -> None:
    env = BatchedVecEnv("paper", n_envs=4, seed=0, max_cycles=40)
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    assert model.get_env() is env  # SB3 takes it as a VecEnv: no DummyVecEnv around it
    model.learn(512)
    assert model.num_timesteps >= 512
    assert len(model.ep_info_buffer) > 0
    assert all(1 <= ep["l"] <= 40 for ep in model.ep_info_buffer)
