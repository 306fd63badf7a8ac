"""PettingZoo's own checkers and the env's contract (spaces, infos, bad input)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
)

import acas_marl
from acas_marl.envs.info import GOAL_KEYS, INFO_KEYS
from acas_marl.envs.parallel import EpisodeFinishedError
from acas_marl.envs.wrappers import ScriptedAgents

ZERO = np.zeros(1, dtype=np.float32)


def test_parallel_api():
    parallel_api_test(acas_marl.parallel_env(), num_cycles=1000)


def test_parallel_seed():
    parallel_seed_test(lambda: acas_marl.parallel_env(), num_cycles=1000)


@pytest.mark.filterwarnings("ignore:We recommend agents to be named")
def test_aec_api():
    api_test(acas_marl.env(), num_cycles=1000)


def test_max_cycles():
    max_cycles_test(acas_marl)


def test_render():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Agg cannot show a window in "human" mode
        render_test(lambda render_mode=None: acas_marl.env(render_mode=render_mode))


def test_rgb_array_frame():
    env = acas_marl.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something is drawn
    env.close()


def test_scripted_wrapper_api():
    env = ScriptedAgents(acas_marl.parallel_env())
    assert env.possible_agents == ["ownship"]
    parallel_api_test(env, num_cycles=1000)


def test_spaces_and_agents():
    env = acas_marl.parallel_env()
    assert env.possible_agents == ["ownship", "traffic_0"]
    for a in env.possible_agents:
        space = env.action_space(a)
        assert space.shape == (1,) and space.dtype == np.float32
        assert space.low[0] == -1 and space.high[0] == 1
        assert env.observation_space(a).shape == (8,)


def test_observations_inside_space_over_many_episodes():
    env = acas_marl.parallel_env()
    rng = np.random.default_rng(0)
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            for a, o in obs.items():
                assert env.observation_space(a).contains(o), (a, o)
            actions = {a: rng.uniform(-1, 1, 1) for a in env.agents}
            obs, *_ = env.step(actions)


def test_info_keys_every_step():
    env = acas_marl.parallel_env()
    _, infos = env.reset(seed=1)
    expected_own = set(INFO_KEYS) | {"intruder", "outcome"}
    expected_traffic = expected_own - set(GOAL_KEYS)
    steps = 0
    while env.agents:
        assert set(infos["ownship"]) == expected_own
        assert set(infos["traffic_0"]) == expected_traffic
        _, rewards, _term, _trunc, infos = env.step({a: ZERO for a in env.agents})
        steps += 1
        assert rewards["traffic_0"] == 0.0
    assert infos["ownship"]["outcome"] in ("goal", "collision", "timeout")
    assert infos["traffic_0"]["outcome"] in ("collision", "timeout")
    assert infos["ownship"]["t"] == pytest.approx(steps * 0.01)


def test_reward_matches_its_components():
    env = acas_marl.parallel_env()
    env.reset(seed=2)
    while env.agents:
        _, rewards, _, _, infos = env.step({a: np.array([0.3]) for a in env.agents})
        i = infos["ownship"]
        assert rewards["ownship"] == pytest.approx(i["d_t"] * i["r_step"] + i["r_terminal"])
        if i["v_closing"] <= 0:
            assert i["r_step"] == pytest.approx(i["r_phi_goal"] * i["r_d_cpa"] * i["r_d_dev"])
        else:
            assert i["r_step"] == pytest.approx(i["r_phi_goal"] * i["r_d_goal"])
        assert i["d_t"] == pytest.approx(1 - i["t"] / 10.0)


def test_collision_gives_minus_1000_and_ends_both():
    env = acas_marl.parallel_env()
    for seed in range(50):
        env.reset(seed=seed)
        while env.agents:
            _, rewards, term, _trunc, infos = env.step({a: ZERO for a in env.agents})
        if infos["ownship"]["outcome"] == "collision":
            assert term == {"ownship": True, "traffic_0": True}
            assert rewards["ownship"] == pytest.approx(
                -1000 + infos["ownship"]["d_t"] * infos["ownship"]["r_step"]
            )
            assert infos["ownship"]["d_sep"] < 19.2 + 0.8  # within one step of the threshold
            assert infos["traffic_0"]["outcome"] == "collision"
            return
    pytest.fail("no collision in 50 straight-flight encounters")


def test_cost_channel_flags_d_safe_violations():
    env = acas_marl.parallel_env()
    seen = False
    for seed in range(30):
        env.reset(seed=seed)
        while env.agents:
            _, _, _, _, infos = env.step({a: ZERO for a in env.agents})
            i = infos.get("ownship")
            if i is None:
                break
            if i["d_sep"] < 38.4 - 1.0:
                assert i["cost"] == 1.0
                seen = True
            elif i["d_sep"] > 38.4 + 1.0:
                assert i["cost"] == 0.0
    assert seen


def test_nan_action_names_the_agent():
    env = acas_marl.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="ownship"):
        env.step({"ownship": np.array([math.nan]), "traffic_0": ZERO})
    with pytest.raises(ValueError, match="traffic_0"):
        env.step({"ownship": ZERO, "traffic_0": np.array([math.inf])})


def test_out_of_range_action_is_clipped():
    e1, e2 = acas_marl.parallel_env(), acas_marl.parallel_env()
    e1.reset(seed=5)
    e2.reset(seed=5)
    _, _, _, _, i1 = e1.step({"ownship": np.array([7.0]), "traffic_0": np.array([-3.0])})
    _, _, _, _, i2 = e2.step({"ownship": np.array([1.0]), "traffic_0": np.array([-1.0])})
    assert i1 == i2


def test_unknown_and_missing_agents():
    env = acas_marl.parallel_env()
    env.reset(seed=0)
    with pytest.raises(KeyError, match="intruder_7"):
        env.step({"ownship": ZERO, "traffic_0": ZERO, "intruder_7": ZERO})
    with pytest.raises(ValueError, match=r"missing action.*traffic_0"):
        env.step({"ownship": ZERO})
    with pytest.raises(ValueError, match="shape"):
        env.step({"ownship": np.zeros(3), "traffic_0": ZERO})


def test_step_after_episode_end_and_before_reset():
    env = acas_marl.parallel_env()
    with pytest.raises(EpisodeFinishedError, match="reset"):
        env.step({})
    env.reset(seed=0)
    while env.agents:
        env.step({a: ZERO for a in env.agents})
    with pytest.raises(EpisodeFinishedError):
        env.step({"ownship": ZERO, "traffic_0": ZERO})


def test_bad_render_mode_and_override():
    with pytest.raises(ValueError, match="render_mode"):
        acas_marl.parallel_env(render_mode="ascii-art")
    with pytest.raises(TypeError, match="unknown scenario override"):
        acas_marl.parallel_env(dtt=0.1)
    with pytest.raises(ValueError, match="dt must be a positive"):
        acas_marl.parallel_env(dt=-1.0)


def test_same_seed_same_traffic_whatever_the_ownship_does():
    """Common random numbers: the traffic's track depends only on the seed."""
    tracks = []
    for action in (-1.0, 0.0, 1.0):
        env = acas_marl.parallel_env()
        _, infos = env.reset(seed=11)
        track = [(infos["traffic_0"]["x"], infos["traffic_0"]["y"])]
        for _ in range(150):
            if "traffic_0" not in env.agents:
                break
            acts = {a: (np.array([action]) if a == "ownship" else ZERO) for a in env.agents}
            _, _, _, _, infos = env.step(acts)
            if "traffic_0" in infos:
                track.append((infos["traffic_0"]["x"], infos["traffic_0"]["y"]))
        tracks.append(np.array(track))
    n = min(len(t) for t in tracks)
    assert n > 50
    assert np.array_equal(tracks[0][:n], tracks[1][:n])
    assert np.array_equal(tracks[1][:n], tracks[2][:n])


def test_importing_needs_no_display(tmp_path):
    import subprocess
    import sys

    code = (
        "import sys, acas_marl; e = acas_marl.parallel_env(); e.reset(seed=0);"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'"
    )
    env = {"PATH": "", "HOME": str(tmp_path)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_a_scenario_built_in_python_is_validated():
    from dataclasses import replace

    from acas_marl.errors import ScenarioError

    sc = acas_marl.paper()
    bad = replace(sc, aircraft=(replace(sc.aircraft[0], speed=-40.0), sc.aircraft[1]))
    with pytest.raises(ScenarioError, match="speed"):
        acas_marl.parallel_env(bad)


@pytest.mark.parametrize("name", acas_marl.sim.scenario_io.list_scenarios())
def test_observations_inside_space_for_every_shipped_scenario(name):
    """The space's bounds follow from the physics; random flying must never leave them."""
    env = acas_marl.parallel_env(scenario=name)
    rng = np.random.default_rng(1)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        while env.agents:
            for a, o in obs.items():
                assert env.observation_space(a).contains(o), (name, a, o)
            obs, *_ = env.step({a: rng.uniform(-1, 1, 1) for a in env.agents})
