"""``--steps`` means environment steps, and a run that evaluates nothing calls nothing best."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from acas_marl.cli import main
from acas_marl.run_record import RunDirectory


@pytest.mark.slow  # ~4 s of training
def test_steps_are_honoured_and_no_evaluation_means_no_best_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    # 2 envs x SB3's n_steps 2048 = rollouts of 4096; 6000 is not a multiple of it
    assert main(["train", "--steps", "6000", "--n-envs", "2", "--eval-freq", "100000",
                 "--no-progress", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "training stops at 6000 environment steps" in err
    assert "the last 1904 steps are collected but not learned from" in err
    assert "no evaluation will run" in err
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["timesteps"] == 6000 and summary["complete"]
    assert not (out / "best_model.zip").exists()
    assert (out / "final_model.zip").is_file()
    assert RunDirectory(out).policy() == out / "final_model.zip"
    assert f"policy: {out / 'final_model.zip'}" in err


def test_a_run_with_evaluations_keeps_its_best_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert main(["train", "--steps", "512", "--eval-freq", "256", "--eval-episodes", "1",
                 "--no-progress", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "no evaluation" not in err
    assert (out / "best_model.zip").is_file()
    assert RunDirectory(out).policy() == out / "best_model.zip"
    assert f"best model: {out / 'best_model.zip'}" in err
