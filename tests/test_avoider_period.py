"""The avoiders' decision period (acas_marl.sim.avoiders.common): when they decide, what they
hold in between, and that a period flies the same episodes in a batch as one at a time."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hand_encounters import ENCOUNTERS
from hand_encounters import encounter as _encounter

from acas_marl.cli import main as cli_main
from acas_marl.evaluation import run_batched, run_reference
from acas_marl.evaluation.controllers import Controller
from acas_marl.evaluation.engine import encounters, scripted_controllers
from acas_marl.seeding import eval_seeds
from acas_marl.sim.avoiders.common import GONE, decisions, period_steps
from acas_marl.sim.avoiders.mdp import MDP
from acas_marl.sim.avoiders.mvp import MVP
from acas_marl.sim.avoiders.vo import VO
from acas_marl.sim.core import ACTIVE, GOAL, Core
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import resolve_scenario

CLASSES: dict[str, type[MVP] | type[VO] | type[MDP]] = {"mvp": MVP, "vo": VO, "mdp": MDP}
NAMES = [pytest.param(n, marks=pytest.mark.slow) if n == "mdp" else n for n in CLASSES]


#: MDP tables go to a temporary cache, not the user's (conftest.py).
pytestmark = pytest.mark.usefixtures("mdp_table_cache")


def _avoiders(sc: Scenario, name: str, period: float | None) -> dict[int, Controller]:
    return scripted_controllers(sc, name, period=period)


def test_negative_slots_are_refused() -> None:
    sc = _encounter("head_on", ENCOUNTERS["head_on"])
    pol = MVP(period=0.5)
    pol.bind(sc.aircraft[0], sc)
    core = Core(sc, 2)
    core.reset(encounters(sc, [0, 1]))
    info = dict(core.policy_input(0))
    info["slot"] = np.array([0, -1])
    with pytest.raises(ValueError, match=r"MVP: info\['slot'\] must hold encounter slots >= 0"):
        pol.act(core.obs[:, 0], info)


def test_period_steps() -> None:
    assert period_steps(None, 0.01, "MVP") == 1
    assert period_steps(0.1, 0.01, "MVP") == 10
    assert period_steps(0.3, 0.1, "MVP") == 3  # 0.3 / 0.1 = 2.9999999999999996
    for bad in (0.005, 0.015):
        with pytest.raises(ValueError, match=r"MVP: period .* whole number .* dt = 0.01 s"):
            period_steps(bad, 0.01, "MVP")
    with pytest.raises(ValueError, match="VO: period must be positive"):
        VO(period=0.0)
    with pytest.raises(ValueError, match="MVP: period must be positive"):
        MVP(period=float("nan"))


def test_decisions_every_k_steps_and_when_an_intruder_changes() -> None:
    """Two slots, own aircraft 0, intruder 1: decisions at steps 0, 3, 6 against a straight
    intruder; at once where the intruder's heading or status changes; never for a finished
    aircraft."""
    k, dt = 3, 0.01
    nxt = np.zeros(2, dtype=np.int64)
    seen = np.full((2, 2), GONE)
    due = np.empty(2, dtype=np.bool_)
    slot = np.array([0, 1])
    status = np.full((2, 2), ACTIVE, dtype=np.int8)
    log = []
    for step in range(8):
        psi = np.array([[0.0, 180.0], [0.0, 180.0]])
        if step >= 4:
            psi[1, 1] = 180.0 + (step - 3)  # slot 1's intruder turns from step 4
        t = np.full(2, step * dt)
        decisions(t, 1.0 / dt, k, slot, 0, psi, status, nxt, seen, due)
        log.append(due.copy())
    log_a = np.array(log)
    np.testing.assert_array_equal(np.flatnonzero(log_a[:, 0]), [0, 3, 6])
    np.testing.assert_array_equal(np.flatnonzero(log_a[:, 1]), [0, 3, 4, 5, 6, 7])
    # the intruder leaves (its status changes): decide at once; the own aircraft finished: never
    t = np.full(2, 8 * dt)
    status[0, 1] = GOAL
    status[1, 0] = GOAL
    decisions(
        t, 1.0 / dt, k, slot, 0, np.array([[0.0, 180.0], [0.0, 180.0]]), status, nxt, seen, due
    )
    np.testing.assert_array_equal(due, [True, False])
    # a new episode in a slot (step 0) decides whatever the slot remembers
    status[:] = ACTIVE
    decisions(
        np.zeros(2),
        1.0 / dt,
        k,
        slot,
        0,
        np.array([[0.0, 180.0], [0.0, 180.0]]),
        status,
        nxt,
        seen,
        due,
    )
    assert due.all()


@pytest.mark.parametrize("name", NAMES)
def test_period_of_one_step_is_the_default(name: str) -> None:
    sc = resolve_scenario("random_encounters")
    seeds = eval_seeds(5, 200)
    init = encounters(sc, seeds)
    a = run_batched(sc, seeds, _avoiders(sc, name, None), initial_states=init, batch=64)
    b = run_batched(sc, seeds, _avoiders(sc, name, sc.dt), initial_states=init, batch=64)
    c = run_batched(sc, seeds, _avoiders(sc, name, 0.1), initial_states=init, batch=64)
    np.testing.assert_array_equal(a.acc, b.acc)
    np.testing.assert_array_equal(a.outcome, b.outcome)
    assert not np.array_equal(a.acc, c.acc)  # a period changes the flights


@pytest.mark.parametrize("name", NAMES)
def test_a_period_holds_the_decision(name: str) -> None:
    """A 0.5-s period against a straight head-on intruder: the held decision (MVP, VO: the
    target heading; MDP: the advisory) changes only at steps 0, 50, 100, ..., it changes at
    some of them (the logic does decide), and the encounter is resolved."""
    sc = _encounter("head_on", ENCOUNTERS["head_on"])
    pol = _avoiders(sc, name, 0.5)[0]
    core = Core(sc, 1)
    core.reset(encounters(sc, [0]))
    info = core.policy_input(0)
    actions = np.zeros((1, 2))
    memory = []
    while core.status[0, 0] == ACTIVE:
        actions[:, 0] = pol.act(core.obs[:, 0], info)
        memory.append((pol._prev if name == "mdp" else pol._held)[0])
        core.step(actions)
    assert core.status[0, 0] == GOAL
    m = np.array(memory, dtype=np.float64)
    changed = np.flatnonzero(~((m[1:] == m[:-1]) | (np.isnan(m[1:]) & np.isnan(m[:-1])))) + 1
    assert changed.size > 0
    # (the intruder flies on past the ownship's goal time: no status change of it forces a
    # decision off the grid)
    assert (changed % 50 == 0).all(), changed


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("geometry", ["head_on", "crossing", "overtaking"])
def test_a_period_still_resolves_hand_built_encounters(name: str, geometry: str) -> None:
    sc = _encounter(geometry, ENCOUNTERS[geometry])
    r = run_batched(sc, [0], _avoiders(sc, name, 0.1))
    assert not r.nmac.any()
    assert (r.outcome[:, 0] == GOAL).all()


@pytest.mark.parametrize("name", ["mvp", "vo"])
def test_a_cooperative_pair_with_a_period_decides_while_the_other_turns(name: str) -> None:
    """Both aircraft avoid with a 0.1-s period: each re-decides whenever the other's heading
    changed, so the pair resolves the exact crossing (no NMAC, both at their goals), and on
    300 encounters of cooperative_pair it has at most one NMAC more than deciding every step
    (measured: MVP 0 and 0, VO 1 and 1; held for 0.1 s without re-deciding on the other's
    turns, VO collided in 28 % of cooperative_pair)."""
    sc = _encounter("crossing", ENCOUNTERS["crossing"], cooperative=True)
    r = run_batched(sc, [0], _avoiders(sc, name, 0.1))
    assert not r.nmac.any() and (r.outcome[0] == GOAL).all()
    sc = resolve_scenario("cooperative_pair")
    seeds = eval_seeds(0, 300)
    init = encounters(sc, seeds)
    every = run_batched(sc, seeds, _avoiders(sc, name, None), initial_states=init)
    held = run_batched(sc, seeds, _avoiders(sc, name, 0.1), initial_states=init)
    assert held.nmac.sum() <= every.nmac.sum() + 1


@pytest.mark.slow  # the env one encounter at a time: ~1.5 s per avoider, 20 s for the MDP
@pytest.mark.parametrize("name", list(CLASSES))
def test_a_period_gives_the_same_episodes_batched_and_one_at_a_time(name: str) -> None:
    """50 random encounters with a 0.2-s period: the engine (batches of 16, slots reused, the
    tail passed whole) and the env with ScriptedAgents, bit for bit."""
    sc = resolve_scenario("random_encounters")
    seeds = eval_seeds(3, 50)
    batched = run_batched(sc, seeds, _avoiders(sc, name, 0.2), batch=16, rewards=True)
    reference = run_reference(sc, seeds, _avoiders(sc, name, 0.2))
    np.testing.assert_array_equal(batched.outcome, reference.outcome)
    np.testing.assert_array_equal(batched.steps, reference.steps)
    np.testing.assert_array_equal(batched.acc, reference.acc)
    # the CLI's instances keep the default: every step
    assert all(getattr(c, "period", 0) is None for c in scripted_controllers(sc, name).values())


def test_a_ray_recipe_carries_the_period() -> None:
    """What a Ray worker builds for ``evaluate --ray --avoider-period 0.1``."""
    from acas_marl.evaluation.distributed import ControllerRecipe

    sc = resolve_scenario("crossing")
    built = ControllerRecipe("scripted", name="mvp", params={"period": 0.1}).build(sc)
    assert [getattr(c, "period_steps", None) for c in built.values()] == [10]
    plain = ControllerRecipe("scripted", name="mvp").build(sc)
    assert [getattr(c, "period_steps", None) for c in plain.values()] == [1]


@pytest.mark.slow  # two evaluations and a render through the CLI: ~14 s on a clean clone
def test_cli_avoider_period(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                            monkeypatch: pytest.MonkeyPatch) -> None:
    """``--avoider-period`` flies the avoider of ``evaluate`` and ``render`` with that period
    (recorded in summary.json; other episodes than deciding every step) and is refused, in one
    line, for a policy that is not a scripted avoider and for a period that is not a multiple
    of the scenario's dt."""
    monkeypatch.chdir(tmp_path)
    common = ["evaluate", "--policy", "vo", "--scenario", "random_encounters", "--episodes",
              "60", "--no-progress", "--trajectories", "0"]
    assert cli_main([*common, "--out", "every"]) == 0
    assert cli_main([*common, "--avoider-period", "0.5", "--out", "held"]) == 0
    every = json.loads((tmp_path / "every" / "summary.json").read_text())
    held = json.loads((tmp_path / "held" / "summary.json").read_text())
    assert every["avoider_period"] is None and held["avoider_period"] == 0.5
    a = (tmp_path / "every" / "episodes.csv").read_text()
    b = (tmp_path / "held" / "episodes.csv").read_text()
    assert a != b  # the policy's episodes differ (the baseline's are the same)
    assert cli_main(["render", "--policy", "mvp", "--scenario", "crossing", "--seed", "2",
                     "--avoider-period", "0.1", "--out", "mvp.gif", "--no-progress",
                     "--width", "64"]) == 0
    assert (tmp_path / "mvp.gif").is_file()
    capsys.readouterr()
    assert cli_main(["evaluate", "--policy", "pretrained", "--avoider-period", "0.1",
                     "--episodes", "5", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--avoider-period applies to --policy mvp|vo|mdp" in err[0]
    assert cli_main([*common, "--avoider-period", "0.015"]) == 2
    assert "whole number (>= 1) of the scenario's time step" in capsys.readouterr().err
