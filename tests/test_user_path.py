"""The first thing a user does after the README: fly the shipped policy on another scenario.

Evaluate and render take the chosen scenario's encounters and apply the policy's own decision
interval and observation settings (from its run record), say so, and refuse only what cannot
work: more other aircraft than the policy observes.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from acas_marl import pretrained
from acas_marl.cli import main
from acas_marl.sim.scenario_io import list_scenarios, load_scenario, save_scenario

SINGLE_INTRUDER = [n for n in list_scenarios() if len(load_scenario(n).aircraft) == 2]


def test_the_single_intruder_scenarios_are_the_expected_ones() -> None:
    assert {"paper", "paper_authors_code", "head_on", "crossing", "overtaking",
            "random_encounters"} <= set(SINGLE_INTRUDER)


@pytest.mark.parametrize(
    "name",
    # one scenario in the default run, every one in the slow run
    [n if n == "crossing" else pytest.param(n, marks=pytest.mark.slow) for n in SINGLE_INTRUDER],
)
def test_pretrained_evaluates_and_renders_on_every_single_intruder_scenario(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ev"
    rc = main(["evaluate", "--policy", "pretrained", "--scenario", name, "--episodes", "40",
               "--no-progress", "--trajectories", "0", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    own = load_scenario(pretrained.path().with_suffix(".yaml"))
    assert summary["applied_settings"] is not None  # the shipped scenarios decide every 0.01 s
    assert f"dt 0.01 -> {own.dt:g} s" in summary["applied_settings"]
    assert f"policy settings applied to the scenario: {summary['applied_settings']}" in text
    assert summary["heading_encoding"] == own.observation.heading_encoding
    gif = tmp_path / "e.gif"
    rc = main(["render", "--policy", "pretrained", "--scenario", name, "--seed", "3", "--out",
               str(gif), "--frame-every", "40", "--width", "160", "--no-progress"])
    captured = capsys.readouterr()
    assert rc == 0 and gif.stat().st_size > 0
    assert "policy settings applied to the scenario: dt 0.01" in captured.err


@pytest.mark.parametrize("command", ["evaluate", "render"])
def test_too_many_intruders_is_refused_in_one_line(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    extra = ["--out", str(tmp_path / "e.gif")] if command == "render" else ["--episodes", "5"]
    rc = main([command, "--policy", "pretrained", "--scenario", "two_intruders", *extra])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1
    assert "observation.n_intruders = 1" in err and "2 other aircraft" in err
    assert not (tmp_path / "e.gif").exists()


def test_a_checkpoint_flies_its_runs_scenario(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A checkpoint inside a run directory finds the run's scenario.yaml one folder up."""
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    sc = load_scenario(pretrained.path().with_suffix(".yaml"))
    save_scenario(sc.with_overrides(name="my_run"), run / "scenario.yaml")
    ckpt = run / "checkpoints" / "ckpt_000016384.zip"
    shutil.copy(pretrained.path(), ckpt)
    out = tmp_path / "ev"
    assert main(["evaluate", "--policy", str(ckpt), "--episodes", "20", "--no-progress",
                 "--trajectories", "0", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "my_run"
    assert summary["scenario_arg"] == str(run / "scenario.yaml")
    assert summary["applied_settings"] is None
    assert summary["policy"]["outcomes"]["goal"] == 20
