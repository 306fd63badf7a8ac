"""One core for every consumer: single encounter vs batch, and JIT vs plain Python."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from gymnasium.utils import seeding

import acas_marl
from acas_marl.sim.core import (
    ACTIVE,
    O_COST,
    O_D_CPA,
    O_D_SEP,
    O_REWARD,
    O_V_CLOSING,
    O_X,
    Core,
)
from acas_marl.sim.outcome import outcome_label

#: Deterministic, encounter-dependent manoeuvres (row = seed % 7, column = step), looked up by
#: both paths so that they feed the core bit-identical actions and the test exercises turning.
_ACTIONS = np.sin(0.03 * np.arange(1001)[None, :] * np.arange(1, 8)[:, None]) * (
    np.arange(7)[:, None] % 3 - 1
)


_ENV = acas_marl.parallel_env()


def _single(seed: int) -> dict:
    env = _ENV  # reset(seed=...) reseeds: a used env behaves as a new one
    obs, infos = env.reset(seed=seed)
    zero = np.zeros(1)
    obs_trace = [obs["ownship"].copy()]
    rewards = []
    while env.agents:
        a = _ACTIONS[seed % 7, len(rewards) : len(rewards) + 1]
        obs, rew, _, _, infos = env.step({"ownship": a, "traffic_0": zero})
        obs_trace.append(obs["ownship"].copy())
        rewards.append(rew["ownship"])
    return {
        "outcome": infos["ownship"]["outcome"],
        "steps": len(rewards),
        "obs": np.array(obs_trace),
        "rewards": np.array(rewards),
        "x": infos["ownship"]["x"],
    }


def _batch(seeds: list[int]) -> list[dict]:
    sc = acas_marl.paper()
    core = Core(sc, len(seeds))
    init = np.stack([sc.sample_encounter(seeding.np_random(s)[0]) for s in seeds])
    core.reset(init)
    rows = np.array(seeds) % 7
    obs = [core.obs[:, 0].copy()]
    rewards, live_steps = [], []
    actions = np.zeros((len(seeds), 2))
    while not core.done.all():
        live_steps.append(core.status[:, 0] == ACTIVE)
        actions[:, 0] = _ACTIONS[rows, len(rewards)]
        core.step(actions)
        obs.append(core.obs[:, 0].copy())
        rewards.append(core.O[:, 0, O_REWARD].copy())
    obs_a, rew_a = np.stack(obs), np.stack(rewards)
    steps = np.stack(live_steps).sum(axis=0)  # an aircraft stays finished once it finishes
    return [
        {
            "outcome": outcome_label(core.status[e, 0]),
            "steps": int(steps[e]),
            "obs": obs_a[: steps[e] + 1, e],
            "rewards": rew_a[: steps[e], e],
            "x": float(core.O[e, 0, O_X]),
        }
        for e in range(len(seeds))
    ]


def _assert_single_equals_batch(seeds: list[int]) -> None:
    batch = _batch(seeds)
    outcomes = set()
    for seed, b in zip(seeds, batch, strict=True):
        s = _single(seed)
        assert s["outcome"] == b["outcome"], seed
        assert s["steps"] == b["steps"], seed
        assert np.array_equal(s["obs"], b["obs"]), seed
        assert np.array_equal(s["rewards"], b["rewards"]), seed
        assert s["x"] == b["x"], seed
        outcomes.add(s["outcome"])
    assert outcomes >= {"goal", "collision"}  # both kinds of episode were compared


def test_single_encounter_and_batch_of_100_give_identical_episodes():
    """The cheap version of the identity check, in the default run."""
    _assert_single_equals_batch(list(range(100)))


@pytest.mark.slow
def test_single_encounter_and_batch_of_1000_give_identical_episodes():
    _assert_single_equals_batch(list(range(1000)))


_NO_JIT_SCRIPT = r"""
import json, numpy as np, acas_marl
out = []
for seed in (0, 1, 2):
    env = acas_marl.parallel_env()
    obs, infos = env.reset(seed=seed)
    k = 0
    while env.agents:
        a = np.array([np.sin(0.05 * k)])
        obs, rew, term, trunc, infos = env.step({"ownship": a, "traffic_0": np.zeros(1)})
        k += 1
    out.append([k, infos["ownship"]["outcome"], infos["ownship"]["x"], infos["ownship"]["y"],
                rew["ownship"], float(obs["ownship"].sum())])
print(json.dumps(out))
"""


def _run(no_jit: bool) -> list:
    env = dict(os.environ)
    if no_jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    else:
        env.pop("NUMBA_DISABLE_JIT", None)
    res = subprocess.run(
        [sys.executable, "-c", _NO_JIT_SCRIPT], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_plain_python_core_matches_the_compiled_one():
    """With NUMBA_DISABLE_JIT=1 the same source runs as Python and gives the same episodes."""
    jit, plain = _run(False), _run(True)
    for a, b in zip(jit, plain, strict=True):
        assert a[:2] == b[:2]
        assert a[2:] == pytest.approx(b[2:], rel=1e-9, abs=1e-9)


@pytest.mark.slow  # ~4 s
def test_paper_baseline_statistics():
    """Both aircraft straight on the paper's encounter model: goal episodes about 250 m / 6.3 s,
    collisions about 150 m / 4 s (paper, Fig. 10)."""
    env = acas_marl.parallel_env()
    times: dict[str, list[float]] = {"goal": [], "collision": [], "timeout": []}
    for seed in range(300):
        env.reset(seed=10_000 + seed)
        while env.agents:
            _, _, _, _, infos = env.step({a: np.zeros(1) for a in env.agents})
            if "ownship" in infos:
                last = infos["ownship"]
        times[last["outcome"]].append(last["t"])
    assert not times["timeout"]
    goal_t, col_t = np.array(times["goal"]), np.array(times["collision"])
    assert 0.6 < len(goal_t) / 300 < 0.9 and len(col_t) > 20
    assert goal_t.mean() == pytest.approx(6.3, abs=0.1)
    assert goal_t.mean() * 40.0 == pytest.approx(250.0, abs=6.0)
    assert col_t.mean() == pytest.approx(4.0, abs=0.25)
    assert col_t.mean() * 40.0 == pytest.approx(150.0, abs=10.0)


def test_core_rejects_bad_shapes():
    core = Core(acas_marl.paper(), 2)
    with pytest.raises(ValueError, match="init must have shape"):
        core.reset(np.zeros((1, 2, 3)))
    with pytest.raises(ValueError, match="n_encounters"):
        Core(acas_marl.paper(), 0)


def test_accumulators_path_length_and_min_separation():
    """Each accumulator equals the same quantity summed (or minimised) over the per-step outputs
    while the ownship flies."""
    sc = acas_marl.paper()
    core = Core(sc, 1)
    core.reset(sc.sample_encounter(seeding.np_random(4)[0])[None])
    ret = cost = t_threat = 0.0
    min_cpa = math.inf
    steps = 0
    while not core.done.all():
        active = core.status[0, 0] == ACTIVE
        core.step(np.array([[0.4, 0.0]]))  # turning: the episode is not straight flight
        if active:
            o = core.O[0, 0]
            steps += 1
            ret += o[O_REWARD]
            cost += o[O_COST]
            if o[O_V_CLOSING] <= 0.0:
                min_cpa = min(min_cpa, abs(o[O_D_CPA]))
            if o[O_V_CLOSING] < 0.0:
                t_threat += sc.dt
    acc = dict(
        zip(
            ("path", "min_sep", "min_cpa", "t_threat", "cost", "ret", "t_end"),
            core.accumulators()[0, 0],
            strict=True,
        )
    )
    assert steps > 100
    assert acc["t_end"] == pytest.approx(steps * sc.dt)
    assert acc["path"] == pytest.approx(40.0 * acc["t_end"])
    assert acc["min_sep"] <= core.O[0, 0, O_D_SEP]
    assert 0.0 < acc["t_threat"] <= acc["t_end"]
    assert acc["t_threat"] == t_threat
    assert acc["min_cpa"] == min_cpa < 200.0
    assert acc["cost"] == cost
    assert acc["ret"] == pytest.approx(ret, rel=1e-12)
    assert acc["ret"] != 0.0


def test_raw_sincos_observation_with_padding_and_an_aircraft_without_goal():
    """normalise: false, heading_encoding: sincos, K = 2 with one intruder: the raw values of
    the infos, angles as sin/cos, zeros for the goal features of the goal-less traffic and a
    raw padding triple (far away, wide miss, diverging)."""
    from acas_marl.sim.observation import observation_names
    from acas_marl.sim.scenario import ObservationParams

    sc = acas_marl.paper().with_overrides(
        observation=ObservationParams(normalise=False, heading_encoding="sincos", n_intruders=2)
    )
    names = observation_names(sc)
    assert len(names) == 7 + 6
    env = acas_marl.parallel_env(sc)
    obs, infos = env.reset(seed=3)
    far = sc.airspace.diagonal + 2.0 * 40.0 * sc.t_episode
    for _ in range(30):
        for agent, o in obs.items():
            i = infos[agent]
            got = dict(zip(names, o.tolist(), strict=True))
            rad = math.radians(i["psi"])
            assert (got["t"], got["sin_psi"], got["cos_psi"]) == pytest.approx(
                (i["t"], math.sin(rad), math.cos(rad)), abs=1e-5)
            if agent == "ownship":
                g = math.radians(i["phi_goal"])
                assert (got["d_dev"], got["d_goal"]) == pytest.approx(
                    (i["d_dev"], i["d_goal"]), rel=1e-6)
                assert (got["sin_phi_goal"], got["cos_phi_goal"]) == pytest.approx(
                    (math.sin(g), math.cos(g)), abs=1e-6)
            else:  # no goal: zeros in either encoding
                assert [got[k] for k in ("d_dev", "d_goal", "sin_phi_goal", "cos_phi_goal")] == [
                    0.0, 0.0, 0.0, 0.0]
            assert (got["d_sep_0"], got["d_cpa_0"], got["v_closing_0"]) == pytest.approx(
                (i["d_sep"], i["d_cpa"], i["v_closing"]), rel=1e-5, abs=1e-4)
            assert (got["d_sep_1"], got["d_cpa_1"], got["v_closing_1"]) == pytest.approx(
                (far, far, 80.0), rel=1e-6)
        obs, _, _, _, infos = env.step({a: np.array([0.5]) for a in env.agents})


def test_ego_observation_is_the_goal_bearing_from_the_nose():
    """heading_encoding: ego: no heading; the goal's bearing from the nose (sin, cos,
    counter-clockwise) where sincos has psi and phi_goal; zeros for goal-less traffic; the
    observation stays in its bounds and passes the PettingZoo and Gymnasium checks."""
    from acas_marl.sim.observation import observation_bounds, observation_names
    from acas_marl.sim.scenario import ObservationParams

    sc = acas_marl.paper().with_overrides(observation=ObservationParams(
        heading_encoding="ego", n_intruders=2, intruder_features="relative"))
    names = observation_names(sc)
    assert names[:5] == ("t", "d_dev", "d_goal", "sin_goal_bearing", "cos_goal_bearing")
    assert len(names) == 5 + 2 * 8 and not any("psi" in n or "phi" in n for n in names)
    env = acas_marl.parallel_env(sc)
    low, high = observation_bounds(sc, 0)
    obs, infos = env.reset(seed=4)
    for _ in range(60):
        for agent, o in obs.items():
            got = dict(zip(names, o.tolist(), strict=True))
            i = infos[agent]
            if agent == "ownship":
                b = math.radians(i["phi_goal"] - i["psi"])
                assert (got["sin_goal_bearing"], got["cos_goal_bearing"]) == pytest.approx(
                    (math.sin(b), math.cos(b)), abs=1e-5)
                assert np.all(o >= low) and np.all(o <= high)
            else:
                assert (got["sin_goal_bearing"], got["cos_goal_bearing"]) == (0.0, 0.0)
        obs, _, _, _, infos = env.step({a: np.array([0.4]) for a in env.agents})
    from pettingzoo.test import parallel_api_test

    parallel_api_test(acas_marl.parallel_env(sc), num_cycles=50)


def test_relative_intruder_features_on_a_hand_built_geometry():
    """intruder_features: relative: after each triple, the intruder's bearing from the nose,
    its heading relative to the ownship's (sin, cos, counter-clockwise) and its speed; a
    missing intruder is padded with zeros; the bounds hold."""
    from acas_marl.sim.core import Core
    from acas_marl.sim.observation import ObservationLayout, observation_bounds
    from acas_marl.sim.scenario import ObservationParams

    sc = acas_marl.paper().with_overrides(observation=ObservationParams(
        heading_encoding="sincos", n_intruders=2, intruder_features="relative"))
    layout = ObservationLayout.of(sc)
    assert layout.size == 7 + 2 * 8
    names = layout.names
    assert names[7:15] == ("d_sep_0", "d_cpa_0", "v_closing_0", "sin_bearing_0",
                           "cos_bearing_0", "sin_rel_heading_0", "cos_rel_heading_0", "speed_0")
    core = Core(sc, 2)
    # ownship heading North-East (45 deg) at (100, 100); the intruder 50 m due North of it
    # (45 deg left of the nose), heading West (135 deg left of the ownship's heading); in the
    # second encounter due South-East (90 deg right), heading the same way as the ownship
    init = np.array([  # x, y (m), psi (deg), as Scenario.sample_encounter draws them
        [[100.0, 100.0, 45.0], [100.0, 150.0, 180.0]],
        [[100.0, 100.0, 45.0], [100.0 + 30.0 / math.sqrt(2), 100.0 - 30.0 / math.sqrt(2), 45.0]],
    ])
    core.reset(init)
    got = [dict(zip(names, core.obs[e, 0].tolist(), strict=True)) for e in range(2)]
    s45 = math.sin(math.radians(45.0))
    assert (got[0]["sin_bearing_0"], got[0]["cos_bearing_0"]) == pytest.approx((s45, s45),
                                                                               abs=1e-6)
    assert (got[0]["sin_rel_heading_0"], got[0]["cos_rel_heading_0"]) == pytest.approx(
        (s45, -s45), abs=1e-6)
    assert (got[1]["sin_bearing_0"], got[1]["cos_bearing_0"]) == pytest.approx((-1.0, 0.0),
                                                                               abs=1e-6)
    assert (got[1]["sin_rel_heading_0"], got[1]["cos_rel_heading_0"]) == pytest.approx(
        (0.0, 1.0), abs=1e-6)
    assert got[0]["speed_0"] == pytest.approx(40.0 / sc.speed_scale)
    # the second slot is padding: the paper's triple of a far, diverging intruder, then zeros
    assert [got[0][f"{k}_1"] for k in ("sin_bearing", "cos_bearing", "sin_rel_heading",
                                       "cos_rel_heading", "speed")] == [0.0] * 5
    # the intruder's own view of the ownship (its first slot) and the bounds over a flight
    env = acas_marl.parallel_env(sc)
    low, high = observation_bounds(sc, 0)
    obs, _ = env.reset(seed=1)
    for _ in range(60):
        assert np.all(obs["ownship"] >= low) and np.all(obs["ownship"] <= high)
        obs, *_ = env.step({a: np.array([0.7]) for a in env.agents})
    # the paper's layout is unchanged by the option's existence
    assert ObservationLayout.of(acas_marl.paper()).size == 5 + 3


@pytest.mark.parametrize("name", ["paper", "two_intruders", "cooperative_four", "authors_env"])
def test_skipping_rewards_and_observations_changes_nothing_else(name: str) -> None:
    """``Core(rewards=False, observe=..., read=...)``: every state, accumulator and raw output
    is the full core's to the bit, except the reward fields (NaN), the observations of aircraft
    not observed (zeros) and the goal geometry of aircraft neither observed nor read (NaN);
    the observed aircraft's observations are the full core's."""
    from acas_marl.sim.core import (
        A_RETURN,
        O_D_DEV,
        O_D_GOAL,
        O_PHI_GOAL,
        O_R_CPA,
        O_R_DEV,
        O_R_DGOAL,
        O_R_PHI,
        O_R_STEP,
        O_R_TERM,
    )
    from acas_marl.sim.sampling import sample_encounters
    from acas_marl.sim.scenario_io import load_scenario

    sc = load_scenario(name)
    n, N = 48, len(sc.aircraft)
    init = sample_encounters(sc, np.arange(n) + 11)
    full = Core(sc, n)
    lean = Core(sc, n, rewards=False, observe=[0])
    bare = Core(sc, n, rewards=False, observe=())
    blind = Core(sc, n, rewards=False, observe=(), read=())
    assert (full.observed, lean.observed, bare.observed) == (tuple(range(N)), (0,), ())
    rng = np.random.default_rng(5)
    cores = (full, lean, bare, blind)
    for c in cores:
        c.reset(init)
    has_goal = np.array([ac.goal is not None for ac in sc.aircraft])
    goal_fields = [O_D_GOAL, O_D_DEV, O_PHI_GOAL]
    for k in range(300):
        a = rng.uniform(-1.1, 1.1, (n, N))
        for c in cores:
            c.step(a)
        if k % 9 == 0 and full.done.any():
            idx = np.flatnonzero(full.done)
            for c in cores:
                c.reset(init[idx], idx)
        if k in (0, 77, 299):
            live = full.status == ACTIVE
            for f in goal_fields:  # not computed for aircraft nobody reads
                assert np.isnan(blind.O[:, has_goal, f][live[:, has_goal]]).all()
                assert np.isfinite(bare.O[:, has_goal, f][live[:, has_goal]]).all()
            for c in (lean, bare, blind):
                keep = [f for f in range(full.S.shape[2]) if f != A_RETURN]
                assert np.array_equal(c.S[:, :, keep], full.S[:, :, keep])
                assert np.array_equal(c.status, full.status)
                assert np.array_equal(c.steps, full.steps)
                rew = [O_R_PHI, O_R_CPA, O_R_DEV, O_R_DGOAL, O_R_STEP, O_R_TERM, O_REWARD]
                skip = rew + (goal_fields if c is blind else [])
                same = [f for f in range(full.O.shape[2]) if f not in skip]
                assert np.array_equal(c.O[:, :, same], full.O[:, :, same])
                assert np.isnan(c.O[:, :, O_REWARD][c.status == ACTIVE]).all()
            assert np.array_equal(lean.obs[:, 0], full.obs[:, 0])
            assert not lean.obs[:, 1:].any() and not bare.obs.any() and not blind.obs.any()
    assert np.isfinite(full.S[:, :, A_RETURN]).all()
    assert np.isnan(lean.S[:, 0, A_RETURN]).all()


def test_observe_names_aircraft_that_exist() -> None:
    with pytest.raises(ValueError, match=r"observe: aircraft \[2\] not in 0..1"):
        Core(acas_marl.paper(), 4, observe=[0, 2])
    with pytest.raises(ValueError, match=r"read: aircraft \[-1\] not in 0..1"):
        Core(acas_marl.paper(), 4, read=[-1])
