"""experiments/cooperative_table.py: docs/cooperative.md's tables from evaluate outputs."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import load_experiment

from acas_marl.cli import main


def _evaluate(policy: str, out: Path, episodes: int = 20) -> Path:
    assert main(["evaluate", "--policy", policy, "--scenario", "cooperative_pair", "--episodes",
                 str(episodes), "--workers", "1", "--out", str(out), "--no-progress"]) == 0
    return out


def test_rows_spread_and_refusals(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    table = load_experiment("cooperative_table")
    mvp = _evaluate("mvp", tmp_path / "mvp")
    straight = _evaluate("baseline", tmp_path / "straight")
    capsys.readouterr()
    assert table.main([f"MVP:0={mvp}", f"MVP:1={mvp}", f"straight={straight}",
                       "--figure", str(tmp_path / "f.png")]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| MVP") or
            line.startswith("| straight")]
    assert len(rows) == 3
    # both straight: every encounter an NMAC and a loss of separation, nobody home
    assert "| straight | - | 0.0 % [0.0, 16.8] | 100.0 % [83.2, 100.0] | 100.0 % [83.2, 100.0]" \
        in rows[2]
    # MVP on both aircraft brings them home in every encounter (docs/cooperative.md)
    assert "- MVP: 2 of 2 seeds with every aircraft at its goal" in out
    assert (tmp_path / "f.png").stat().st_size > 0
    # other encounters are refused, and so is a directory without an evaluation
    fewer = _evaluate("baseline", tmp_path / "fewer", episodes=10)
    with pytest.raises(SystemExit, match="episodes 10 differs"):
        table.main([f"a={straight}", f"b={fewer}"])
    with pytest.raises(SystemExit, match="not a multi-aircraft evaluation"):
        table.main([f"a={tmp_path}"])
    with pytest.raises(SystemExit, match="METHOD"):
        table.main(["no-equals-sign"])
