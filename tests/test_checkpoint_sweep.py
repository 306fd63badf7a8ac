"""experiments/checkpoint_sweep.py: which models it flies, and its table (no training here)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import pytest
from conftest import load_experiment


def _module() -> ModuleType:
    return load_experiment("checkpoint_sweep")


def test_models_are_ordered_filtered_and_end_with_best_and_final(tmp_path: Path) -> None:
    sweep = _module()
    (tmp_path / "checkpoints").mkdir()
    for step in (131072, 262144, 393216, 524288, 655360):
        (tmp_path / "checkpoints" / f"ckpt_{step:09d}.zip").write_bytes(b"")
    (tmp_path / "best_model.zip").write_bytes(b"")
    names = [p.name for p in sweep.models(tmp_path, start=262144, stride=2)]
    assert names == ["ckpt_000262144.zip", "ckpt_000524288.zip", "best_model.zip"]


def test_table_names_the_model_with_the_smallest_worst_family() -> None:
    sweep = _module()
    res = {
        "a.zip": {"f1": {"nmac": 0.01, "goal": 0.99}, "f2": {"nmac": 0.20, "goal": 0.8}},
        "b.zip": {"f1": {"nmac": 0.05, "goal": 0.95}, "f2": {"nmac": 0.06, "goal": 0.9}},
    }
    out = sweep.table(res)
    assert "| a.zip | 1.00 | 20.00 | 20.00 |" in out
    assert out.endswith("smallest worst-family NMAC: b.zip")


def test_missing_checkpoints_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _module().main([str(tmp_path), "--out", str(tmp_path / "x.json")]) == 2
    assert "has no checkpoints/ folder" in capsys.readouterr().err
