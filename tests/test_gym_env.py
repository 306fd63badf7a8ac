"""The single-agent Gymnasium env: checkers, determinism, common random numbers, episode end."""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env

import acas_marl
from acas_marl.envs.parallel import EpisodeFinishedError
from acas_marl.envs.single_agent import ENV_ID, AcasGymEnv
from acas_marl.errors import UserError
from acas_marl.sim.scenario import ObservationParams, paper


def test_registered_and_gymnasium_checker_passes() -> None:
    assert ENV_ID in gymnasium.registry
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(AcasGymEnv(scenario="paper"), skip_render_check=True)
    env = gymnasium.make(ENV_ID, scenario="paper")
    assert isinstance(env.unwrapped, AcasGymEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # the only warning allowed: gymnasium recommends checking the unwrapped env
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("encoding", ["paper", "sincos", "ego"])
def test_sb3_checker_no_warnings(encoding: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = AcasGymEnv(observation=ObservationParams(heading_encoding=encoding))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
    assert env.observation_space.shape == ((10,) if encoding == "sincos" else (8,))


def _rollout(env: gymnasium.Env, seed: int, steps: int) -> list[tuple]:
    rng = np.random.default_rng(123)
    obs, info = env.reset(seed=seed)
    out: list[tuple] = [(obs.copy(), info)]
    for _ in range(steps):
        a = rng.uniform(-1, 1, size=(1,)).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.copy(), r, term, trunc, info))
        if term or trunc:
            obs, info = env.reset()
            out.append((obs.copy(), info))
    return out


def test_same_seed_same_rollout() -> None:
    a = _rollout(gymnasium.make(ENV_ID), seed=7, steps=1500)
    b = _rollout(gymnasium.make(ENV_ID), seed=7, steps=1500)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]
    c = _rollout(gymnasium.make(ENV_ID), seed=8, steps=10)
    assert not np.array_equal(a[0][0], c[0][0])


def _tracks(env: AcasGymEnv, seed: int, action: float) -> tuple[np.ndarray, np.ndarray, str]:
    """(ownship x,y per step, traffic x,y per step, outcome) of one episode at a constant
    action; ownship positions come from the learning aircraft's info."""
    _, info = env.reset(seed=seed)
    own = [(info["x"], info["y"])]
    traffic_info = env.scripted_agents.scripted_infos["traffic_0"]
    traffic = [(traffic_info["x"], traffic_info["y"])]
    done = False
    while not done:
        _, _, term, trunc, info = env.step(np.array([action], dtype=np.float32))
        done = term or trunc
        own.append((info["x"], info["y"]))
        t = env.scripted_agents.scripted_infos.get("traffic_0")
        if t is not None:
            traffic.append((t["x"], t["y"]))
    return np.array(own), np.array(traffic), info["outcome"]


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 1_000_000_000])
def test_policy_and_baseline_see_identical_encounters(seed: int) -> None:
    """Common random numbers: the traffic's track depends only on the reset seed, whatever the
    ownship does (straight like the baseline, or a hard turn)."""
    env = AcasGymEnv()
    own_a, traffic_a, _ = _tracks(env, seed, 0.0)
    own_b, traffic_b, _ = _tracks(env, seed, 1.0)
    n = min(len(traffic_a), len(traffic_b))
    assert n > 10
    np.testing.assert_array_equal(traffic_a[:n], traffic_b[:n])
    np.testing.assert_array_equal(own_a[0], own_b[0])
    assert not np.allclose(own_a[5], own_b[5])  # the ownships did fly differently
    # and the encounter is the documented function of the seed
    init = paper().sample_encounter(seeding.np_random(seed)[0])
    np.testing.assert_allclose(traffic_a[0], init[1, :2])
    np.testing.assert_allclose(own_a[0], init[0, :2])
    # the same as the parallel env's, whose ownship is the baseline here
    par = acas_marl.parallel_env()
    _, infos = par.reset(seed=seed)
    assert (infos["traffic_0"]["x"], infos["traffic_0"]["y"]) == tuple(traffic_a[0])


def test_info_keys_match_parallel_env_and_episode_end() -> None:
    par = acas_marl.parallel_env()
    _, pinfos = par.reset(seed=3)
    env = AcasGymEnv()
    _, info = env.reset(seed=3)
    assert list(info) == list(pinfos["ownship"])
    assert info == pinfos["ownship"]
    done = False
    while not done:
        _, r, term, trunc, info = env.step(np.zeros(1, np.float32))
        done = term or trunc
        assert list(info) == list(pinfos["ownship"])
        assert isinstance(r, float)
    assert info["outcome"] in ("goal", "collision")
    assert term and not trunc
    with pytest.raises(EpisodeFinishedError):
        env.step(np.zeros(1, np.float32))


def test_truncation_on_timeout() -> None:
    env = gymnasium.make(ENV_ID, max_cycles=5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, np.float32))[2:4] for _ in range(5)]
    assert flags[:4] == [(False, False)] * 4
    assert flags[4] == (False, True)


def test_learning_aircraft_must_be_unique_or_named() -> None:
    sc = paper()
    two = dataclasses.replace(
        sc, aircraft=(sc.aircraft[0], dataclasses.replace(sc.aircraft[1], control="learn"))
    )
    with pytest.raises(UserError, match="exactly one"):
        AcasGymEnv(scenario=two)
    env = AcasGymEnv(scenario=two, agent="ownship")
    _, info = env.reset(seed=0)
    assert env.agent == "ownship" and "d_goal" in info
    env.step(np.zeros(1, np.float32))
    with pytest.raises(UserError, match="not an aircraft"):
        AcasGymEnv(agent="nobody")


def test_render_rgb_array() -> None:
    env = AcasGymEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(1, np.float32))
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3
    env.close()
