"""Bounded intruder manoeuvres (``control: turns``, issue 15): seeded, within their bounds,
validated, flown alike by the env and the batched engine, and searched by ``acas-marl stress``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import acas_marl
from acas_marl.cli import main
from acas_marl.errors import ScenarioError
from acas_marl.evaluation.engine import (
    baseline_controllers,
    encounters,
    run_batched,
)
from acas_marl.evaluation.rare_events import EncounterSpace, r_nmac, simulator
from acas_marl.evaluation.reference import run_reference
from acas_marl.evaluation.stress import find_failures, replay_scenario
from acas_marl.sim.core import COLLISION
from acas_marl.sim.scenario_io import load_scenario, load_scenario_text, save_scenario

ROOT = Path(__file__).resolve().parent.parent
TURNS = ROOT / "docs" / "figures" / "rare_events" / "paper_turns.yaml"

HEAD = """version: 1
name: t
aircraft:
  - name: ownship
    control: learn
    start: {x: 9.6, y: 100.0, psi: 0.0}
    goal: {x: 291.2, y: 100.0}
  - name: traffic_0
    control: CONTROL
    start: {x: 310.4, y: 190.4, psi: 215.0}
"""


def _traffic_track(sc, seed: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The intruder's (t, x, y, psi) at every step of the env's episode ``seed``, ownship
    flying straight."""
    env = acas_marl.parallel_env(scenario=sc)
    from acas_marl.envs.wrappers import ScriptedAgents
    from acas_marl.sim.policies import scenario_policies

    e = ScriptedAgents(env, policies=scenario_policies(sc))
    e.reset(seed=seed)
    rows = [env.core.O[0, 1, [0, 1, 2, 3]].copy()]
    while env.agents:
        e.step({"ownship": np.zeros(1)})
        rows.append(env.core.O[0, 1, [0, 1, 2, 3]].copy())
    return np.array(rows)


def test_same_seed_same_manoeuvre_and_the_starts_are_the_scenarios() -> None:
    sc = load_scenario(TURNS)
    a, b, c = (_traffic_track(sc, s) for s in (7, 7, 8))
    assert np.array_equal(a, b)
    assert not np.array_equal(a[:50], c[:50])
    # the manoeuvre is drawn after the starts: the starts are those of the straight scenario
    straight = load_scenario_text(TURNS.read_text().replace("control: turns", "control: straight")
                                  .replace("    turns: {max_rate: 10.0, interval: 2.0}\n", ""))
    assert np.array_equal(encounters(sc, np.arange(50))[:, :, :3],
                          encounters(straight, np.arange(50)))
    assert encounters(sc, [3]).shape == (1, 2, 5 + 5)


def test_turn_rates_stay_within_bounds_and_change_only_at_intervals() -> None:
    sc = load_scenario(TURNS)
    for seed in range(5):
        tr = _traffic_track(sc, seed)
        t, psi = tr[:, 0], tr[:, 3]
        rate = ((np.diff(psi) + 180.0) % 360.0 - 180.0) / np.diff(t)  # deg/s over each step
        assert np.all(np.abs(rate) <= 10.0 + 1e-6)
        seg = np.floor(t[:-1] / 2.0 + 1e-9)
        for k in np.unique(seg):
            r = rate[seg == k]
            assert np.ptp(r) < 1e-6  # constant within an interval
        assert np.ptp(rate) > 0.1  # and it does change
    rates = encounters(sc, np.arange(2000))[:, 1, 5:]
    assert np.abs(rates).max() <= 10.0 and np.abs(rates).max() > 9.9
    assert abs(rates.mean()) < 0.3  # U(-10, 10): mean 0, sd 5.77 (se of this mean 0.06)


def test_engine_and_env_fly_the_same_manoeuvring_episodes() -> None:
    sc = load_scenario(TURNS)
    ctrl = baseline_controllers(sc)
    a = run_batched(sc, np.arange(40), ctrl, batch=16, rewards=True)
    b = run_reference(sc, np.arange(40), ctrl)
    assert np.array_equal(a.outcome, b.outcome)
    assert np.array_equal(a.steps, b.steps)
    assert np.allclose(a.acc, b.acc)


@pytest.mark.parametrize(
    ("turns", "control", "message"),
    [
        ("    turns: {max_rate: 300.0, interval: 2.0}\n", "turns",
         r"aircraft\[1\]\.turns: turns\.max_rate must lie in \(0, 56\.18.*found 300\.0"),
        ("    turns: {max_rate: 0.0, interval: 2.0}\n", "turns", r"turns\.max_rate must lie"),
        ("    turns: {max_rate: 10.0, interval: 0.001}\n", "turns",
         r"turns\.interval must be a number of seconds >= dt"),
        ("    turns: {max_rate: 10.0, interval: 2.0, rates: [1.0, 2.0]}\n", "turns",
         r"turns\.rates must hold 5 rates"),
        ("    turns: {max_rate: 10.0, interval: 5.0, rates: [1.0, 20.0]}\n", "turns",
         r"turns\.rates must lie in \[-max_rate, max_rate\] = \[-10, 10\] deg/s, found 20\.0"),
        ("    turns: {max_rate: 10.0, interval: 2.0}\n", "straight",
         r"aircraft\[1\]\.turns: found turns for control 'straight'"),
        ("", "turns", r"control 'turns' needs a turns mapping"),
        ("    turns: {max_rate: 10.0}\n", "turns", r"missing key 'interval'"),
        ("    turns: {max_rate: 10.0, interval: 2.0, period: 1}\n", "turns",
         r"unknown key 'period'"),
    ],
)
def test_bad_manoeuvres_give_one_line(turns: str, control: str, message: str) -> None:
    text = HEAD.replace("CONTROL", control) + turns
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario_text(text)
    assert "\n" not in str(info.value)


def test_fixed_rates_round_trip_and_replay(tmp_path: Path) -> None:
    text = HEAD.replace("CONTROL", "turns") + (
        "    turns: {max_rate: 10.0, interval: 2.0, rates: [1.0, -2.5, 10.0, -10.0, 0.25]}\n")
    sc = load_scenario_text(text)
    save_scenario(sc, tmp_path / "f.yaml")
    again = load_scenario(tmp_path / "f.yaml")
    assert again == sc
    assert encounters(again, [0, 1])[:, 1, 5:].tolist() == [[1.0, -2.5, 10.0, -10.0, 0.25]] * 2


def test_stress_finds_and_replays_an_nmac_of_a_manoeuvring_intruder(tmp_path: Path) -> None:
    sc = load_scenario(TURNS)
    space = EncounterSpace(sc)
    assert space.labels()[-6:-1] == [f"a1.turn[{m}]" for m in range(5)]
    ctrl = baseline_controllers(sc)
    res = find_failures(space, simulator(sc, ctrl, workers=1), r_nmac(sc), 600,
                        np.random.default_rng(0), top=2)
    assert res.failures
    f = res.failures[0]
    rates = f.to_dict(space)["initial_states"]["traffic_0"]["turn_rates"]
    assert len(rates) == 5 and max(abs(r) for r in rates) <= 10.0
    assert np.ptp(rates) > 0  # a manoeuvre, not a constant turn
    path = tmp_path / "failure.yaml"
    save_scenario(replay_scenario(sc, f.init, "f"), path)
    loaded = load_scenario(path)
    ref = run_reference(loaded, [0, 9], ctrl)
    assert (ref.outcome[:, 0] == COLLISION).all()
    assert ref.metric("min_d_sep", 0) == pytest.approx([f.min_d_sep] * 2, abs=1e-9)


def test_stress_cli_turns_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s"
    assert main(["stress", "--policy", "baseline", "--budget", "500", "--top", "1",
                 "--turns", "10", "2", "--out", str(out)]) == 0
    report = json.loads((out / "stress.json").read_text())
    assert report["turns"] == [10.0, 2.0]
    assert report["failures"][0]["replayed_nmac"]
    assert "turns:" in (out / "failure_0.yaml").read_text()
    assert main(["stress", "--policy", "baseline", "--budget", "500", "--turns", "100", "2",
                 "--out", str(out)]) == 2
    assert "--turns 100 2: aircraft 'traffic_0': turns.max_rate must lie" in (
        capsys.readouterr().err)
