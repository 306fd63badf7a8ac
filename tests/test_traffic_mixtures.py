"""Speeds drawn per encounter, a varying number of intruders (traffic_count) and fixed
observation scales: the format additions behind the general policy (docs/scenarios.md)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from gymnasium.utils import seeding

import acas_marl
from acas_marl.envs.vec_env import BatchedVecEnv
from acas_marl.evaluation.engine import encounters, run_batched
from acas_marl.sim.core import ACTIVE, IDLE, S_V, Core
from acas_marl.sim.policies import make_policy
from acas_marl.sim.scenario import (
    ObservationParams,
    RelativeStart,
    StartState,
    TrafficCount,
    Uniform,
    paper,
)
from acas_marl.sim.scenario_io import dump_scenario, load_scenario, load_scenario_text


def _three_intruders(counts: tuple[int, ...] = (0, 1, 2, 3)) -> acas_marl.Scenario:
    """The paper's ownship and three straight intruders from relative starts, 20-60 m/s."""
    sc = paper()
    own = sc.aircraft[0]
    rel = RelativeStart("ownship", Uniform(1.0, 6.0), Uniform(-40.0, 40.0), Uniform(-180, 180))
    traffic = tuple(
        replace(sc.aircraft[1], name=f"traffic_{k}", start=rel, speed=Uniform(20.0, 60.0))
        for k in range(3)
    )
    return replace(
        sc, name="three", aircraft=(own, *traffic), traffic_count=TrafficCount(counts),
        observation=ObservationParams(n_intruders=3, speed_scale=60.0),
    )


def test_drawn_speeds_are_per_encounter_and_flown() -> None:
    sc = _three_intruders(counts=(3,))
    assert sc.encounter_columns == 5
    init = encounters(sc, np.arange(300))
    v = init[:, 1:, 3]
    assert v.min() >= 20.0 and v.max() <= 60.0 and v.std() > 5.0  # drawn, not one value
    assert np.all(init[:, 0, 3] == 40.0)  # the ownship's fixed speed
    core = Core(sc, 300)
    core.reset(init)
    assert np.array_equal(core.S[:, :, S_V], init[:, :, 3])
    x0, y0 = core.S[:, :, 0].copy(), core.S[:, :, 1].copy()
    live = core.status == ACTIVE
    core.step(np.zeros((300, 4)))
    moved = np.hypot(core.S[:, :, 0] - x0, core.S[:, :, 1] - y0)
    # straight flight: each aircraft moves its own drawn speed times dt
    ok = live & (core.status == ACTIVE)
    np.testing.assert_allclose(moved[ok], (init[:, :, 3] * sc.dt)[ok], rtol=1e-9)


def test_relative_start_redraws_speed_with_the_geometry() -> None:
    # same heading from behind needs a faster intruder; the speed is redrawn until one fits
    sc = paper()
    own = replace(sc.aircraft[0], start=StartState(x=150.0, y=100.0, psi=0.0))
    tr = replace(sc.aircraft[1], speed=Uniform(20.0, 60.0),
                 start=RelativeStart("ownship", 2.0, 0.0, Uniform(-2.0, 2.0)))
    sc = replace(sc, aircraft=(own, tr))
    init = encounters(sc, np.arange(50))
    behind = init[:, 1, 0] < init[:, 0, 0]
    assert np.all(init[behind, 1, 3] > 40.0) and np.all(init[~behind, 1, 3] < 40.0)
    assert behind.any() and (~behind).any()


def test_traffic_count_sits_out_the_last_intruders() -> None:
    sc = _three_intruders()
    init = encounters(sc, np.arange(400))
    flies = init[:, 1:, 4]
    n = flies.sum(axis=1)
    assert set(n.tolist()) == {0.0, 1.0, 2.0, 3.0}
    # the first n intruders fly: a flying one never follows one that sits out
    assert np.all(np.diff(flies, axis=1) <= 0)
    assert np.all(init[:, 0, 4] == 1.0)  # the learner always flies
    core = Core(sc, 400)
    core.reset(init)
    assert np.array_equal(core.status[:, 1:] == IDLE, flies == 0.0)
    obs = core.obs[:, 0]
    # K = 3 triples after the 7 own sin/cos features: padding (1, 1, 1) where none flies
    for k in range(3):
        pad = np.all(obs[:, 7 + 3 * k : 10 + 3 * k] == 1.0, axis=1)
        assert np.array_equal(pad, n <= k)


def test_intruder_that_sits_out_never_collides() -> None:
    # the intruder starts on the ownship's track, head-on: flying, it collides; sat out, not
    sc = paper()
    tr = replace(sc.aircraft[1], start=StartState(x=200.0, y=100.0, psi=180.0))
    own = replace(sc.aircraft[0], start=StartState(x=9.6, y=100.0, psi=0.0))
    base = replace(sc, aircraft=(own, tr), t_episode=8.0)
    hit = run_batched(base, np.arange(4), {0: make_policy("straight", own, base)})
    assert np.all(hit.outcome[:, 0] == 2)  # COLLISION
    alone = replace(base, traffic_count=TrafficCount((0,)))
    res = run_batched(alone, np.arange(4), {0: make_policy("straight", own, alone)})
    assert np.all(res.outcome[:, 0] == 1) and np.all(res.outcome[:, 1] == IDLE)  # GOAL


def test_parallel_env_lists_only_flying_agents() -> None:
    sc = _three_intruders()
    env = acas_marl.parallel_env(scenario=sc)
    init = encounters(sc, np.arange(20))
    for seed in range(20):
        env.reset(seed=seed)
        want = ["ownship"] + [f"traffic_{k}" for k in range(3) if init[seed, k + 1, 4] > 0]
        assert env.agents == want


def test_batched_vec_env_matches_parallel_env_observations() -> None:
    sc = _three_intruders()
    vec = BatchedVecEnv(sc, n_envs=6, seed=10)
    obs = vec.reset()
    for k in range(6):
        env = acas_marl.parallel_env(scenario=sc)
        o, _ = env.reset(seed=10 + k)
        np.testing.assert_array_equal(obs[k], o["ownship"])


def test_speed_scale_fixes_the_features_across_scenarios() -> None:
    """With speed_scale and length_scale fixed, the paper's encounters give the same
    observation whatever the scenario's fastest aircraft and airspace."""
    sc = paper()
    fixed = replace(sc, observation=ObservationParams(speed_scale=40.0,
                                                      length_scale=sc.airspace.diagonal))
    fast = replace(fixed, aircraft=(*fixed.aircraft, replace(
        sc.aircraft[1], name="traffic_1", speed=70.0,
        start=StartState(x=160.0, y=190.0, psi=90.0))),
        traffic_count=TrafficCount((1,)))
    wide = replace(fixed, airspace=replace(sc.airspace, width=640.0, height=400.0))
    o0 = _first_obs(sc)
    for other in (fixed, fast, wide):
        np.testing.assert_allclose(_first_obs(other)[:, 0, :8], o0[:, 0, :8], rtol=1e-6)
    # without the fixed scale the fast scenario's features differ (V_max = 70 m/s)
    unfixed = replace(fast, observation=ObservationParams())
    assert not np.allclose(_first_obs(unfixed)[:, 0, 5:8], o0[:, 0, 5:8])


def _first_obs(sc: acas_marl.Scenario) -> np.ndarray:
    init = np.stack([sc.sample_encounter(seeding.np_random(s)[0]) for s in range(50)])
    core = Core(sc, 50)
    core.reset(init)
    return core.obs.copy()


def test_fixed_width_init_refused_where_speeds_are_drawn() -> None:
    sc = _three_intruders()
    core = Core(sc, 2)
    with pytest.raises(ValueError, match=r"init must have shape \(2, 4, 5\)"):
        core.reset(np.zeros((2, 4, 3)))


def test_round_trip_and_shipped_training_scenario() -> None:
    sc = _three_intruders()
    assert load_scenario_text(dump_scenario(sc)) == sc
    gen = load_scenario("general_train")
    assert load_scenario_text(dump_scenario(gen)) == gen
    assert gen.traffic_count is not None and gen.encounter_columns == 5
    assert gen.observation.n_intruders == 3 and gen.speed_scale == 60.0
    # every shipped scenario keeps its 3-column encounters (same episodes as before)
    for name in ("paper", "head_on", "crossing", "overtaking", "two_intruders"):
        assert load_scenario(name).encounter_columns == 3


def test_avoiders_refuse_drawn_speeds() -> None:
    sc = _three_intruders()
    with pytest.raises(ValueError, match="speed is drawn per encounter"):
        make_policy("mvp", sc.aircraft[0], sc)


def test_hyperparams_name_their_scenario() -> None:
    import argparse

    from acas_marl.cli.train import add_arguments
    from acas_marl.training import trainer

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    settings = trainer._resolve_settings(parser.parse_args(["--hyperparams", "general"]))
    assert settings["scenario"].name == "general_train"
    assert settings["scenario_arg"] == "general_train"
    # --scenario wins over the file's
    args = parser.parse_args(["--hyperparams", "general", "--scenario", "head_on"])
    assert trainer._resolve_settings(args)["scenario"].name == "head_on"


@pytest.mark.parametrize("r_timeout", [0.0, -250.0])
def test_r_timeout_is_the_terminal_reward_of_a_timeout(r_timeout: float) -> None:
    sc = paper()
    own = replace(sc.aircraft[0], start=StartState(x=150.0, y=100.0, psi=90.0))
    tr = replace(sc.aircraft[1], start=StartState(x=300.0, y=10.0, psi=270.0))
    sc = replace(sc, aircraft=(own, tr), t_episode=0.5, reward=replace(sc.reward,
                                                                      r_timeout=r_timeout))
    env = acas_marl.parallel_env(scenario=sc)
    env.reset(seed=0)
    terms: list[float] = []
    while env.agents:
        *_, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
        terms.append(infos["ownship"]["r_terminal"])
    assert infos["ownship"]["outcome"] == "timeout"
    assert terms[-1] == r_timeout and all(t == 0.0 for t in terms[:-1])
