"""Defects found by review: the last rollout of a run is learned from, evaluate's directory swap
never deletes a file that appeared during the run, deeply nested JSON is one error line, and a
crafted network size is refused before anything is built."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest

from acas_marl import pretrained
from acas_marl.cli import main
from acas_marl.errors import UserError
from acas_marl.evaluation.files import ResultDirectory
from acas_marl.policy_zip import read_data

DEEP = "[" * 100_000 + "]" * 100_000


def test_the_last_rollout_is_learned_from(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # 2 rollouts of 256 steps, 2 epochs each: 4 gradient epochs in all
    hp = tmp_path / "hp.yaml"
    hp.write_text("n_steps: 256\nbatch_size: 64\nn_epochs: 2\n")
    assert main(["train", "--steps", "512", "--hyperparams", str(hp), "--eval-freq", "256",
                 "--eval-episodes", "1", "--no-progress", "--out", str(out)]) == 0
    data = read_data(out / "final_model.zip")
    assert data["num_timesteps"] == 512
    assert data["_n_updates"] == 4


def test_swap_keeps_a_file_that_appeared_during_the_run(tmp_path: Path) -> None:
    res = tmp_path / "res"
    res.mkdir()
    (res / "summary.json").write_text("{}")
    with (pytest.raises(UserError, match="appeared in the directory during the run"),
          ResultDirectory(res, overwrite=True) as rd):
        (res / "my_notes.txt").write_text("precious")
        (rd.staging / "summary.json").write_text('{"new": 1}')
        rd.commit()
    assert (res / "my_notes.txt").read_text() == "precious"
    assert (res / "summary.json").read_text() == "{}"


def test_deeply_nested_json_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                        ) -> None:
    evil = tmp_path / "deep.zip"
    with zipfile.ZipFile(pretrained.path()) as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, DEEP if item.filename == "data" else src.read(item))
    assert main(["evaluate", "--policy", str(evil), "--episodes", "5", "--no-progress"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.json").write_text(DEEP)
    (run / "state.json").write_text("{}")
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_a_huge_net_arch_is_refused_before_building(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    crafted = tmp_path / "huge.zip"
    with zipfile.ZipFile(pretrained.path()) as src, zipfile.ZipFile(crafted, "w") as dst:
        for item in src.infolist():
            raw = src.read(item)
            if item.filename == "data":
                data = json.loads(raw)
                data["policy_kwargs"]["net_arch"] = {"pi": [100_000, 100_000], "vf": [64]}
                raw = json.dumps(data).encode()
            dst.writestr(item, raw)
    assert main(["evaluate", "--policy", str(crafted), "--episodes", "5", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "net_arch" in err and len(err.strip().splitlines()) == 1
