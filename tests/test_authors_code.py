"""The authors'-code mode (``authors_code`` in a scenario, the shipped ``authors_env``).

Each switch does what its docstring says (fast checks, no authors' code needed), and
``authors_env`` equals the authors' own environment step by step: same initial states, same
actions, their env (from their repository, tests/authors_env.py) against acas_marl's core.

Tolerances (largest differences measured on its 60 encounters: 2.5e-11 m, 3.2e-13, 4.7e-8):
positions 1e-9 m, rewards 1e-9 absolute, observations 1e-6 absolute (acas_marl's are float32:
a value near 1 rounds by up to 6e-8), outcome and episode length exactly.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from authors_env import BEST_MODEL, PX, authors_modules, locate, start
from gymnasium.utils import seeding

from acas_marl.errors import ScenarioError
from acas_marl.sim.authors_code import SWITCHES, AuthorsCode
from acas_marl.sim.core import (
    ACTIVE,
    COLLISION,
    GOAL,
    O_D_CPA,
    O_REWARD,
    O_V_CLOSING,
    S_PSI,
    S_X,
    S_Y,
    TIMEOUT,
    Core,
)
from acas_marl.sim.scenario_io import dump_scenario, load_scenario, load_scenario_text

TOL_POS = 1e-9  # m
TOL_REWARD = 1e-9
TOL_OBS = 1e-6


def _with(**switches: bool) -> Core:
    sc = load_scenario("paper").with_overrides(authors_code=switches)
    return Core(sc, 1)


def _head_on(core: Core) -> None:
    core.reset(np.array([[[9.6, 100.0, 0.0], [310.4, 100.0, 180.0]]]))


def test_shipped_scenario_sets_every_switch_and_round_trips() -> None:
    sc = load_scenario("authors_env")
    assert sc.authors_code == AuthorsCode.all()
    assert load_scenario_text(dump_scenario(sc)) == sc
    assert "authors_code" not in dump_scenario(load_scenario("paper"))  # unchanged files


def test_bad_switch_is_one_line_error() -> None:
    text = dump_scenario(load_scenario("authors_env")).replace("euler: true", "euler: 1")
    with pytest.raises(ScenarioError, match=r"line \d+: authors_code.euler: expected true"):
        load_scenario_text(text)
    text = dump_scenario(load_scenario("authors_env")).replace("euler: true", "eulr: true")
    with pytest.raises(ScenarioError, match="did you mean 'euler'"):
        load_scenario_text(text)


def test_turn_rate_is_a_lat_over_v_degrees_per_step() -> None:
    paper, authors = _with(), _with(turn_rate=True)
    for core in (paper, authors):
        _head_on(core)
        core.step(np.array([[1.0, 0.0]]))
    per_step = 4.0 * 9.80665 / 40.0  # a_lat / V = 0.98 deg
    assert math.degrees(authors.S[0, 0, S_PSI]) == pytest.approx(per_step, rel=1e-12)
    assert math.degrees(paper.S[0, 0, S_PSI]) == pytest.approx(math.degrees(per_step) * 0.01)


def test_euler_moves_along_the_new_heading() -> None:
    core = _with(euler=True)
    _head_on(core)
    core.step(np.array([[1.0, 0.0]]))
    psi = core.S[0, 0, S_PSI]
    assert core.S[0, 0, S_X] == pytest.approx(9.6 + 0.4 * math.cos(psi), abs=1e-12)
    assert core.S[0, 0, S_Y] == pytest.approx(100.0 + 0.4 * math.sin(psi), abs=1e-12)


def test_step_counter_shifts_the_clock_and_leaves_d_t_unclipped() -> None:
    core = _with(step_counter=True)
    _head_on(core)
    assert core.obs[0, 0, 0] == pytest.approx(0.001)
    core.reset(np.array([[[9.6, 100.0, 90.0], [310.4, 190.4, 270.0]]]))  # no goal, no NMAC
    for _ in range(1000):
        core.step(np.array([[0.0, 0.0]]))
    assert core.status[0, 0] == TIMEOUT
    assert core.O[0, 0, O_REWARD] < 0.0  # d_t = -0.001 on the 1000th step


def test_timeout_first_and_terminal_rewards_apart_from_the_outcome() -> None:
    # ownship flying North, traffic flying South at it: 19.8 m apart after step 999, 19.0 m
    # after step 1000, the last: the paper's order says collision, the authors' timeout
    init = np.array([[[9.6, 100.0, 90.0], [9.6, 919.0, 270.0]]])
    for tfirst, outcome in ((False, COLLISION), (True, TIMEOUT)):
        core = _with(timeout_first=tfirst)
        core.reset(init)
        while core.status[0, 0] == ACTIVE:
            core.step(np.array([[0.0, 0.0]]))
        assert core.steps[0] == 1000
        assert core.status[0, 0] == outcome
        assert -1001.0 < core.O[0, 0, O_REWARD] < -999.0  # -1000 either way


def test_arctan_flips_d_cpa_where_relative_velocity_points_west() -> None:
    for arctan in (False, True):
        core = _with(d_cpa_arctan=arctan)
        # ownship flying West, slower in x than the traffic flying North: v_rel,x < 0
        core.reset(np.array([[[100.0, 100.0, 180.0], [150.0, 50.0, 90.0]]]))
        if not arctan:
            ref = core.O[0, 0, O_D_CPA]
        else:
            assert core.O[0, 0, O_D_CPA] == pytest.approx(-ref)
            assert core.O[0, 1, O_D_CPA] == pytest.approx(ref)  # from the traffic: v_x > 0


def test_lookahead_closing_speed_is_one_step_ahead() -> None:
    core = _with(v_closing_lookahead=True)
    _head_on(core)  # 281.6 m... 300.8 m apart, closing at 80 m/s: unchanged one step ahead
    assert core.O[0, 0, O_V_CLOSING] == pytest.approx(-80.0)
    core.reset(np.array([[[100.0, 100.0, 0.0], [100.0, 120.0, 0.0]]]))  # abreast, parallel
    assert core.O[0, 0, O_V_CLOSING] == pytest.approx(0.0, abs=1e-12)


def test_every_switch_off_is_the_paper() -> None:
    seeds = range(5)
    sc = load_scenario("paper")
    sc_off = sc.with_overrides(authors_code={k: False for k in SWITCHES})
    a, b = Core(sc, 5), Core(sc_off, 5)
    init = np.stack([sc.sample_encounter(seeding.np_random(s)[0]) for s in seeds])
    a.reset(init)
    b.reset(init)
    act = np.zeros((5, 2))
    for k in range(1000):
        act[:, 0] = np.sin(0.05 * k * np.arange(1, 6))
        a.step(act)
        b.step(act)
    assert np.array_equal(a.S, b.S) and np.array_equal(a.O, b.O)


# --- against the authors' own environment -----------------------------------------------------
def _actions(kind: int, rng: np.random.Generator) -> np.ndarray:
    """1000 actions of one of four kinds: straight, piecewise-constant random, bang-bang,
    a steady turn (which circles until the timeout)."""
    if kind == 0:
        return np.zeros(1000)
    if kind == 3:
        return np.full(1000, rng.uniform(0.3, 1.0) * rng.choice([-1.0, 1.0]))
    out = np.empty(1000)
    k = 0
    while k < 1000:
        n = int(rng.integers(5, 120))
        out[k : k + n] = rng.uniform(-1, 1) if kind == 1 else rng.choice([-1.0, 1.0])
        k += n
    return out


def _compare(env: object, core: Core, init: np.ndarray, actions: np.ndarray) -> dict:
    obs_theirs = start(env, init)
    core.reset(init[None])
    err = {"obs": float(np.max(np.abs(obs_theirs - core.obs[0, 0]))), "pos": 0.0,
           "reward": 0.0, "flips": 0}
    outcome = None
    for k, a in enumerate(actions):
        obs, r, done, _ = env.step(np.array([a]))  # type: ignore[attr-defined]
        core.step(np.array([[a, 0.0]]))
        g = env.game  # type: ignore[attr-defined]
        for j, ac in enumerate((g.player, g.traffic[0])):
            err["pos"] = max(err["pos"], abs(ac.x / PX - core.S[0, j, S_X]),
                             abs(ac.y / PX - core.S[0, j, S_Y]))
        err["obs"] = max(err["obs"], float(np.max(np.abs(obs - core.obs[0, 0]))))
        err["reward"] = max(err["reward"], abs(r - core.O[0, 0, O_REWARD]))
        # steps where eq. 13's arctan flips d_cpa's sign: (v_own - v_traffic)_x < 0
        err["flips"] += int(math.cos(core.S[0, 0, S_PSI]) < math.cos(core.S[0, 1, S_PSI]))
        ours_done = core.status[0, 0] != ACTIVE
        assert done == ours_done, f"step {k + 1}: their done {done}, ours {ours_done}"
        if done:
            outcome = {1: GOAL, 2: COLLISION, 3: TIMEOUT}[g.outcome]
            assert core.status[0, 0] == outcome, f"their outcome {g.outcome} at step {k + 1}"
            err["steps"] = k + 1
            break
    err["outcome"] = outcome
    return err


@pytest.mark.slow
def test_authors_env_equals_their_code_step_by_step(tmp_path: Path) -> None:
    root, why = locate(tmp_path)
    if root is None:
        pytest.skip(why)
    sc = load_scenario("authors_env")
    core = Core(sc, 1)
    rng = np.random.default_rng(18)
    outcomes = []
    worst = {"obs": 0.0, "pos": 0.0, "reward": 0.0, "flips": 0}
    with authors_modules(root) as m:
        assert m.settings.FPS == 100 and m.settings.TRAFFIC_INITIAL_HEADING_LIM == 15
        env = m.environment.ACAS2DEnv()
        for n in range(60):
            init = sc.sample_encounter(seeding.np_random(n)[0])
            err = _compare(env, core, init, _actions(n % 4, rng))
            outcomes.append(err["outcome"])
            for key in ("obs", "pos", "reward"):
                worst[key] = max(worst[key], err[key])
            worst["flips"] += err["flips"]
    assert worst["pos"] <= TOL_POS, worst
    assert worst["reward"] <= TOL_REWARD, worst
    assert worst["obs"] <= TOL_OBS, worst
    # not vacuous: every outcome happened
    assert {GOAL, COLLISION, TIMEOUT} <= set(outcomes), outcomes
    assert worst["flips"] > 0
    print("largest differences:", worst, "outcomes:", np.bincount(outcomes))


def _fly(env: object, core: Core, model: object, init: np.ndarray) -> tuple[int, int, float]:
    """Their model in their env and in acas_marl's core from ``init``: (their outcome, ours,
    largest position difference in m)."""
    obs = start(env, init)
    core.reset(init[None])
    ours = core.obs[0, 0].copy()
    diff = 0.0
    done, ours_done = False, False
    theirs_out = ours_out = 0
    while not (done and ours_done):
        if not done:
            a, _ = model.predict(obs, deterministic=True)  # type: ignore[attr-defined]
            obs, _, done, _ = env.step(np.clip(a, -1, 1))  # type: ignore[attr-defined]
            if done:
                theirs_out = {1: GOAL, 2: COLLISION, 3: TIMEOUT}[env.game.outcome]  # type: ignore[attr-defined]
        if not ours_done:
            b, _ = model.predict(ours, deterministic=True)  # type: ignore[attr-defined]
            core.step(np.array([[float(np.clip(b[0], -1, 1)), 0.0]]))
            ours = core.obs[0, 0].copy()
            ours_done = core.status[0, 0] != ACTIVE
            if ours_done:
                ours_out = int(core.status[0, 0])
        if not (done or ours_done):
            g = env.game  # type: ignore[attr-defined]
            diff = max(diff, abs(g.player.x / PX - core.S[0, 0, S_X]),
                       abs(g.player.y / PX - core.S[0, 0, S_Y]))
    return theirs_out, ours_out, diff


@pytest.mark.slow
def test_their_shipped_model_flies_the_same_in_both(tmp_path: Path) -> None:
    """Their best model (SB3 1.1, old gym spaces, read without unpickling) on the same 100
    encounters in their env and in ``authors_env``: the same outcome every time, the tracks
    within 1e-3 m (acas_marl's observations are float32, theirs float64)."""
    from acas_marl.policy_file import load_safe

    root, why = locate(tmp_path)
    if root is None:
        pytest.skip(why)
    model = load_safe(root / BEST_MODEL)
    assert model.sb3_version == "1.1.0"
    sc = load_scenario("authors_env")
    core = Core(sc, 1)
    with authors_modules(root) as m:
        env = m.environment.ACAS2DEnv()
        results = [_fly(env, core, model, sc.sample_encounter(seeding.np_random(n)[0]))
                   for n in range(100)]
    assert all(t == o for t, o, _ in results), results
    assert max(d for _, _, d in results) <= 1e-3
    assert sum(t == GOAL for t, _, _ in results) == 100
