"""The scripted avoiders (acas_marl.sim.avoiders): encounters they resolve, their geometry,
the MDP's value iteration, the batch against one encounter at a time, scenarios and the CLI."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hand_encounters import ENCOUNTERS, HEAD_ON
from hand_encounters import encounter as _encounter

from acas_marl.cli import main as cli_main
from acas_marl.errors import ScenarioError
from acas_marl.evaluation import run_batched, run_reference
from acas_marl.evaluation.engine import encounters, scripted_controllers
from acas_marl.seeding import eval_seeds
from acas_marl.sim.avoiders.mdp import MDP
from acas_marl.sim.avoiders.mdp_table import (
    MDPParams,
    get_table,
    load_table,
    solve,
    table_path,
)
from acas_marl.sim.avoiders.mvp import MVP, detect, resolution
from acas_marl.sim.avoiders.vo import VO, miss, vo_target
from acas_marl.sim.core import ACTIVE, GOAL, TIMEOUT, Core
from acas_marl.sim.policies import policy_class
from acas_marl.sim.scenario_io import load_scenario_text, resolve_scenario

AVOIDERS = ("mvp", "vo", "mdp")


#: MDP tables go to a temporary cache, not the user's (conftest.py).
pytestmark = pytest.mark.usefixtures("mdp_table_cache")


@pytest.mark.parametrize(
    ("name", "geometry"),
    [
        # the MDP cases build their tables when none is cached (7-10 s each): -m slow
        pytest.param(n, g, marks=pytest.mark.slow) if n == "mdp" else (n, g)
        for n in AVOIDERS
        for g in ENCOUNTERS
    ],
)
def test_resolves_hand_built_encounters(name: str, geometry: str) -> None:
    sc = _encounter(geometry, ENCOUNTERS[geometry])
    straight = run_batched(sc, [0], {0: policy_class("straight")()})
    assert straight.nmac.all(), "the hand-built encounter is a collision course"
    r = run_batched(sc, [0], scripted_controllers(sc, name))
    assert not r.nmac.any(), f"{name} collides in the {geometry} encounter"
    assert r.outcome[0, 0] == GOAL


@pytest.mark.parametrize("geometry", ["head_on", "crossing"])
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "mdp" else n
                                  for n in AVOIDERS])  # the MDP builds a table for the pair
def test_a_cooperative_pair_both_avoiding(name: str, geometry: str) -> None:
    sc = _encounter(geometry, ENCOUNTERS[geometry], cooperative=True)
    r = run_batched(sc, [0], scripted_controllers(sc, name))
    assert set(scripted_controllers(sc, name)) == {0, 1}
    assert not r.nmac.any()
    if name == "mdp" and geometry == "crossing":
        # the MDP logic models the other aircraft as flying on, not as avoiding too: in this
        # exactly symmetric crossing both turn away onto the same heading and fly side by side
        # until the time limit (docs/baselines.md#limitations)
        assert (r.outcome[0] == TIMEOUT).all()
    else:
        assert (r.outcome[0] == GOAL).all()


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "mdp" else n
                                  for n in AVOIDERS])  # mdp: ~20 s on a clean clone (its table)
def test_batched_equals_one_encounter_at_a_time(name: str) -> None:
    """50 random encounters: the engine (batches of 16, slots reused, the tail passed whole:
    ``whole_batch``) and the env with ScriptedAgents give the same episodes bit for bit."""
    sc = resolve_scenario("random_encounters")
    seeds = eval_seeds(3, 50)
    ctrls = scripted_controllers(sc, name)
    assert all(getattr(c, "whole_batch", False) for c in ctrls.values())
    batched = run_batched(sc, seeds, ctrls, batch=16, rewards=True)
    reference = run_reference(sc, seeds, scripted_controllers(sc, name))
    np.testing.assert_array_equal(batched.outcome, reference.outcome)
    np.testing.assert_array_equal(batched.steps, reference.steps)
    np.testing.assert_array_equal(batched.acc, reference.acc)


# --- MVP -------------------------------------------------------------------------------------
def test_mvp_resolution_matches_a_hand_computation() -> None:
    # ownship at the origin flying East at 40 m/s; intruder 100 m ahead, 10 m to the left,
    # flying West at 40 m/s: relative velocity v_r = (-80, 0)
    rx, ry, vrx, vry = 100.0, 10.0, -80.0, 0.0
    r_pz = 40.0
    tcpa = -(rx * vrx + ry * vry) / (vrx**2 + vry**2)  # 1.25 s
    assert tcpa == pytest.approx(1.25)
    d = (rx + vrx * tcpa, ry + vry * tcpa)  # the miss vector (0, 10): passes 10 m left
    assert d == pytest.approx((0.0, 10.0))
    dist = math.hypot(rx, ry)
    erratum = math.cos(math.asin(r_pz / dist) - math.asin(10.0 / dist))
    dv_y = (r_pz / erratum - 10.0) * 10.0 / (tcpa * 10.0)  # 25.598... m/s
    assert dv_y == pytest.approx(25.5985, abs=1e-3)
    assert detect(rx, ry, vrx, vry, r_pz, 5.0)
    assert not detect(rx, ry, vrx, vry, r_pz, 0.5)  # enters the zone after 0.5 s
    got = resolution(rx, ry, vrx, vry, r_pz, 1.0, 1e-3)
    assert got == pytest.approx((0.0, dv_y), abs=1e-9)
    # with resofach the zone grows; head-on (no miss) the miss vector is r turned right
    got = resolution(100.0, 0.0, -80.0, 0.0, r_pz, 1.05, 1e-3)
    assert got[0] == pytest.approx(0.0) and got[1] < 0.0  # dv down: the ownship goes left
    # the aircraft's target: v - dv = (40, -25.6), a right turn of atan(25.6 / 40)
    sc = _encounter("hand", HEAD_ON)
    pol = MVP(r_pz=r_pz, resofach=1.0, tau=100.0)
    pol.bind(sc.aircraft[0], sc)
    core = Core(sc, 1)
    core.reset(np.array([[[0.0 + 9.6, 100.0, 0.0], [109.6, 110.0, 180.0]]]))
    a = pol.act(core.obs[:, 0], core.policy_input(0))
    target = math.atan2(-dv_y, 40.0)
    # the heading loop: a_lat = V (target - psi) / tau, as a fraction of a_lat_max
    assert a[0] == pytest.approx(40.0 * target / 100.0 / sc.aircraft[0].a_lat_max)
    assert a[0] < 0.0  # a right turn: the intruder passes on the left


# --- VO --------------------------------------------------------------------------------------
def _free_on_grid(v: float, rx: np.ndarray, ry: np.ndarray, vjx: np.ndarray, vjy: np.ndarray,
                  rad: np.ndarray, t_la: float, n: int = 3600) -> np.ndarray:
    """Which of ``n`` headings are free: the truncated-cone test written again in numpy."""
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    free = np.ones(n, dtype=bool)
    for k in range(rx.size):
        wx = v * np.cos(th) - vjx[k]
        wy = v * np.sin(th) - vjy[k]
        t = np.clip((rx[k] * wx + ry[k] * wy) / (wx * wx + wy * wy), 0.0, t_la)
        free &= np.hypot(rx[k] - wx * t, ry[k] - wy * t) >= rad[k]
    return free


def test_vo_never_picks_a_blocked_heading_when_a_free_one_exists() -> None:
    rng = np.random.default_rng(0)
    checked = blocked_goal = 0
    for case in range(300):
        n = 1 + case % 3
        d = rng.uniform(40.0, 200.0, n)
        b = rng.uniform(-np.pi, np.pi, n)
        h = rng.uniform(-np.pi, np.pi, n)
        rx, ry = d * np.cos(b), d * np.sin(b)
        vj = rng.choice([20.0, 40.0], n)
        vjx, vjy = vj * np.cos(h), vj * np.sin(h)
        rad = np.full(n, 38.4)
        psi, phi = rng.uniform(-0.3, 0.3), 0.0
        target, ok = vo_target(psi, phi, 40.0, rx, ry, vjx, vjy, rad, n, 3.0)
        free = _free_on_grid(40.0, rx, ry, vjx, vjy, rad, 3.0)
        worst = min(miss(rx[k], ry[k], 40 * math.cos(target) - vjx[k],
                         40 * math.sin(target) - vjy[k], 3.0) - rad[k] for k in range(n))
        if free.any():
            checked += 1
            assert ok and worst >= -1e-9, f"case {case}: a free heading exists, VO chose a " \
                                          f"blocked one"
            # nearest the goal: no free grid heading is nearer the goal by more than the grid
            th = np.linspace(0.0, 2 * np.pi, free.size, endpoint=False)
            nearest = np.min(np.abs((th[free] - phi + np.pi) % (2 * np.pi) - np.pi))
            got = abs((target - phi + np.pi) % (2 * np.pi) - np.pi)
            assert got <= nearest + 1e-4
            blocked_goal += int(got > 1e-9)
        else:
            assert not ok
    assert checked > 200 and blocked_goal > 50  # the cases exercise the boundary search


# --- MDP -------------------------------------------------------------------------------------
SMALL = {"n_theta": 24, "n_psi": 24}


@pytest.mark.slow  # ~3.5 s; the default suite solves the same coarse table elsewhere
def test_value_iteration_converges(tmp_path: Path) -> None:
    params = MDPParams(**SMALL)
    table = solve(params)
    assert table.residual < params.tol and table.sweeps < params.max_sweeps
    res = table.residuals
    assert res[-1] == table.residual and res[0] > 0.5 and np.all(res[5:] < res[0])
    C = table.C
    assert C.shape == (42, 24, 24, 5) and np.isfinite(C).all()
    assert C.min() >= 0.0 and C.max() <= params.c_nmac + 1e-6
    assert (C[0] == params.c_nmac).all()  # inside the NMAC radius
    # far away and diverging: every advisory costs (almost) nothing more
    assert C[-2, 0, 0].max() < 1e-3
    # head-on at 100 m (1.25 s to go): flying on costs 0.58 (mostly NMAC), a strong turn
    # either way 0.11, symmetric; at 60 m nothing helps much any more
    head_on = C[np.searchsorted(params.r_grid, 100.0), 0, 12]
    assert head_on[0] > head_on[1] > head_on[3] + 0.2
    assert head_on[3] == pytest.approx(head_on[4], abs=1e-4)
    assert C[np.searchsorted(params.r_grid, 60.0), 0, 12].min() > 0.9
    # the cache round trip; a table of other parameters is not taken for this one
    get_table(params, tmp_path)
    again = load_table(table_path(params, tmp_path), params)
    assert again is not None
    np.testing.assert_array_equal(again.C, table.C)
    other = dataclasses.replace(params, c_reversal=0.5)
    assert load_table(table_path(params, tmp_path), other) is None


def test_mdp_logic_is_deterministic_given_the_table() -> None:
    sc = resolve_scenario("random_encounters")
    seeds = eval_seeds(5, 64)
    # the coarse grid of the value-iteration test: solved in ~2 s (the default's ~10 s)
    a, b = MDP(params=SMALL), MDP(params=SMALL)
    a.bind(sc.aircraft[0], sc)
    b.bind(sc.aircraft[0], sc)
    np.testing.assert_array_equal(a._C, b._C)
    ra = run_batched(sc, seeds, {0: a}, batch=64)
    rb = run_batched(sc, seeds, {0: b}, batch=7)
    np.testing.assert_array_equal(ra.acc, rb.acc)
    # the advisory is a function of the state and the previous advisory only
    core = Core(sc, 64)
    core.reset(encounters(sc, seeds))
    info = core.policy_input(0)
    acts = np.zeros((64, 2))
    for _ in range(80):
        act, adv = a.advise(info)
        prev = a._prev.copy()
        act2, adv2 = b.advise(info)
        np.testing.assert_array_equal(adv, adv2)
        np.testing.assert_array_equal(act, act2)
        np.testing.assert_array_equal(prev, b._prev)
        acts[:, 0] = act
        core.step(acts)
    assert len(set(adv.tolist())) > 1


def test_mdp_params_are_checked() -> None:
    with pytest.raises(ValueError, match="gamma"):
        MDPParams(gamma=1.0)
    with pytest.raises(ValueError, match="come from the scenario"):
        MDP(params={"v_own": 30.0})
    MDP(params={"c_reversal": 0.02})


# --- scenarios and the CLI -------------------------------------------------------------------
YAML = """
version: 1
name: mvp_traffic
aircraft:
  - name: ownship
    control: learn
    start: {x: 9.6, y: 100.0, psi: 0.0}
    goal: {x: 291.2, y: 100.0}
  - name: traffic_0
    control: CONTROL
    start: {x: 310.4, y: 100.0, psi: 180.0}
    GOAL
"""


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "mdp" else n
                                  for n in AVOIDERS])  # mdp: solves its own table (~5 s)
def test_control_names_an_avoider(name: str) -> None:
    sc = load_scenario_text(YAML.replace("CONTROL", name).replace("GOAL", "goal: {x: 9.6, "
                                                                          "y: 100.0}"))
    r = run_batched(sc, [0, 1], {0: policy_class("straight")()})
    assert not r.nmac.any()  # the traffic avoids the straight-flying ownship
    assert (r.outcome[:, 1] == GOAL).all()
    with pytest.raises(ScenarioError, match="flies to a goal"):
        load_scenario_text(YAML.replace("CONTROL", name).replace("GOAL", "goal: null"))


def test_avoider_needs_the_traffic_fields() -> None:
    sc = _encounter("hand", HEAD_ON)
    pol = VO()
    pol.bind(sc.aircraft[0], sc)
    core = Core(sc, 2)
    core.reset(np.tile([[9.6, 100.0, 0.0], [300.0, 100.0, 180.0]], (2, 1, 1)))
    info = {k: v for k, v in core.policy_input(0).items() if not k.startswith("traffic")}
    with pytest.raises(ValueError, match="needs every aircraft's state"):
        pol.act(core.obs[:, 0], info)
    assert (core.status == ACTIVE).all()


@pytest.mark.slow  # evaluate, render and the table command in-process (~9 s)
def test_cli_evaluate_render_and_table(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    rc = cli_main(["evaluate", "--policy", "mvp", "--scenario", "head_on", "--episodes", "40",
                   "--oracle", "--no-progress", "--trajectories", "0", "--out", "ev"])
    out = capsys.readouterr().out
    assert rc == 0 and "policy mvp" in out and "P(NMAC | avoidable)" in out
    summary = json.loads((tmp_path / "ev" / "summary.json").read_text())
    assert summary["policy_name"] == "mvp"
    assert summary["oracle"]["policy"]["avoidable"] + summary["oracle"]["policy"][
        "unavoidable"] == 40
    assert summary["policy"]["outcomes"]["collision"] == 0
    assert cli_main(["render", "--policy", "vo", "--scenario", "crossing", "--seed", "2",
                     "--out", "vo.gif", "--no-progress", "--width", "64"]) == 0
    assert (tmp_path / "vo.gif").is_file()
    capsys.readouterr()
    assert cli_main(["avoiders", "table", "--scenario", "paper", "--no-progress"]) == 0
    assert "sweeps, residual" in capsys.readouterr().out
    assert cli_main(["avoiders", "list"]) == 0
    assert "mdp" in capsys.readouterr().out
    # the oracle needs every other aircraft scripted
    assert cli_main(["evaluate", "--policy", "mvp", "--scenario", "cooperative_pair",
                     "--episodes", "5", "--oracle", "--no-progress"]) == 2


def test_benchmark_runs(capsys: pytest.CaptureFixture[str],
                        monkeypatch: pytest.MonkeyPatch) -> None:
    """benchmarks/bench_avoiders.py --quick runs (timing never decides a test)."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_avoiders.py"
    spec = importlib.util.spec_from_file_location("bench_avoiders", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "bench_avoiders", module)  # for its dataclass
    spec.loader.exec_module(module)
    assert module.main(["--quick", "--scenarios", "head_on"]) == 0
    out = capsys.readouterr().out
    assert "| head_on | mdp |" in out and "| head_on | fly_to_goal |" in out
    assert "ratio to fly_to_goal" in out and "ratio to straight flight" in out
    assert module.main(["--quick", "--scenarios", "head_on", "--clock", "cpu",
                        "--breakdown"]) == 0
    out = capsys.readouterr().out
    assert "cpu clock" in out and "| | vo |" in out and "Core.step" in out
