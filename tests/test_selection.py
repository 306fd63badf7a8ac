"""Model selection by the worst encounter family (acas_marl.training.selection): the ``select``
setting's checks, the score, and a tiny run whose best model is the selection's choice."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from acas_marl.cli import train as train_cli
from acas_marl.errors import UserError
from acas_marl.seeding import callback_seeds, eval_seeds
from acas_marl.sim.scenario_io import resolve_scenario
from acas_marl.training import trainer
from acas_marl.training.selection import (
    Selection,
    family_scenarios,
    is_better,
    parse_selection,
    score,
    validation_seeds,
)

TINY_HP = """\
n_steps: 128
batch_size: 64
n_epochs: 2
select:
  scenarios: [head_on, crossing]
  episodes: 3
  every: 256
"""


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    return parser.parse_args(argv)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ([1], "select must be a mapping"),
        ({"scenario": ["paper"]}, r"unknown key\(s\) \['scenario'\]"),
        ({"scenarios": []}, "non-empty list"),
        ({"scenarios": ["paper", "paper"]}, "names a scenario twice"),
        ({"scenarios": ["paper"], "episodes": 0}, "select.episodes must be a positive integer"),
        ({"scenarios": ["paper"], "every": 2.5}, "select.every must be a positive integer"),
        ({"scenarios": ["no_such_scenario"]}, "select.scenarios: .*no_such_scenario"),
    ],
)
def test_bad_select_settings(value: object, message: str) -> None:
    with pytest.raises(UserError, match=message):
        parse_selection(value, "hp.yaml")


def test_defaults_and_the_scenarios_as_trained() -> None:
    sel = parse_selection({"scenarios": ["crossing", "two_intruders"]}, "hp.yaml")
    assert sel == Selection(("crossing", "two_intruders"), 2000, 131072)
    general = resolve_scenario("general_train")
    flown = family_scenarios(sel, general)
    for sc in flown.values():
        assert sc.dt == general.dt and sc.observation == general.observation
    # a policy observing one intruder cannot be selected on two
    with pytest.raises(UserError, match="observes 1 intruder"):
        family_scenarios(sel, resolve_scenario("paper"))


def test_a_policy_trained_among_more_aircraft_than_it_observes_flies_any_number() -> None:
    """flown_as refuses a policy that saw every other aircraft it trained with on a scenario
    with more, but not one trained observing the K most threatening of more aircraft."""
    from acas_marl.run_record import flown_as

    eight = resolve_scenario("cooperative_eight")
    four = resolve_scenario("cooperative_four")  # K = 3, three others: saw them all
    with pytest.raises(UserError, match=r"observes 3 intruder.*has 7 other aircraft"):
        flown_as(eight, four, "policy 'four'", "four.yaml")
    k3 = eight.with_overrides(observation=four.observation)  # K = 3 among seven others
    sc, applied = flown_as(eight, k3, "policy 'eight-k3'", "eight-k3.yaml")
    assert sc.observation.n_intruders == 3 and len(sc.aircraft) == 8
    assert applied is not None and "n_intruders 7 -> 3" in applied


def test_validation_seeds_are_nobody_elses() -> None:
    v = validation_seeds(3, 2000)
    assert v.size == 2000 and np.unique(v).size == 2000
    assert not np.intersect1d(v, callback_seeds(3, 100_000)).size  # the periodic evaluation
    assert not np.intersect1d(v, eval_seeds(3, 100_000)).size  # acas-marl evaluate --seed 3
    assert v.min() > callback_seeds(2, 1, 10**9 - 1)[0]  # another run's range


def test_score_and_order() -> None:
    rates = {"a": {"nmac": 0.01, "goal": 0.9}, "b": {"nmac": 0.03, "goal": 0.95}}
    assert score(rates) == (0.03, pytest.approx(0.925))
    assert is_better((0.03, 0.9), None)
    assert is_better((0.02, 0.1), [0.03, 0.99])  # the worst family first
    assert not is_better((0.04, 1.0), [0.03, 0.5])
    assert is_better((0.03, 0.95), [0.03, 0.9])  # a tie: more GOAL
    assert not is_better((0.03, 0.9), [0.03, 0.9])  # a full tie keeps the earlier model


def _tiny_run(tmp_path: Path, steps: int) -> Path:
    """A run of ``steps`` steps with :data:`TINY_HP` (a selection every 256 steps); its dir."""
    hp = tmp_path / "hp.yaml"
    hp.write_text(TINY_HP)
    out = tmp_path / "run"
    argv = ["--steps", str(steps), "--eval-freq", "256", "--eval-episodes", "2",
            "--checkpoint-freq", "256", "--no-progress", "--hyperparams", str(hp),
            "--out", str(out)]
    assert trainer.run(_parse(argv)) == 0
    return out


def test_a_run_keeps_the_selections_best(tmp_path: Path) -> None:
    out = _tiny_run(tmp_path, 768)
    rows = list(csv.DictReader((out / "selection.csv").open()))
    assert [int(r["timesteps"]) for r in rows] == [256, 512, 768]
    assert set(rows[0]) == {"timesteps", "worst_nmac", "mean_goal", "best", "head_on:nmac",
                            "head_on:goal", "crossing:nmac", "crossing:goal"}
    for r in rows:  # the score is the worst of the scenarios' rates, in steps of 1/3
        worst = max(float(r["head_on:nmac"]), float(r["crossing:nmac"]))
        assert float(r["worst_nmac"]) == worst
        assert round(3 * worst, 9) == round(3 * worst)
    # the best model is the first row with the best score (worst NMAC, then mean GOAL)
    keys = [(float(r["worst_nmac"]), -float(r["mean_goal"])) for r in rows]
    first_best = keys.index(min(keys))
    assert [int(r["best"]) for r in rows][first_best] == 1
    state = json.loads((out / "state.json").read_text())
    assert state["best_timesteps"] == int(rows[first_best]["timesteps"])
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["best_selection"]["worst_nmac"] == float(rows[first_best]["worst_nmac"])
    config = json.loads((out / "config.json").read_text())
    assert "validation_seeds" in config["select_seeds"]
    # the mixture's evaluation no longer marks a best model
    assert all(r["best"] == "0" for r in csv.DictReader((out / "evaluations.csv").open()))
    # resuming continues the selection from the run's recorded settings
    assert trainer.run(_parse(["--resume", str(out), "--steps", "1024", "--no-progress"])) == 0
    rows = list(csv.DictReader((out / "selection.csv").open()))
    assert [int(r["timesteps"]) for r in rows] == [256, 512, 768, 1024]


def test_a_corrupt_selection_state_is_refused_on_resume(tmp_path: Path) -> None:
    out = _tiny_run(tmp_path, 256)
    state = json.loads((out / "state.json").read_text())
    state["best_selection"] = "good"
    (out / "state.json").write_text(json.dumps(state))
    with pytest.raises(UserError, match="best_selection must be null"):
        trainer.run(_parse(["--resume", str(out), "--steps", "512", "--no-progress"]))


def test_a_bad_select_stops_before_training(tmp_path: Path) -> None:
    hp = tmp_path / "hp.yaml"
    hp.write_text("select: {scenarios: [two_intruders]}\n")
    with pytest.raises(UserError, match="observes 1 intruder"):
        trainer._resolve_settings(_parse(["--hyperparams", str(hp)]))
