"""The benchmark suite runs end to end with tiny budgets (timings are never asserted)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_quick_benchmark_prints_the_table(tmp_path: Path) -> None:
    docs = tmp_path / "performance.md"
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "run.py"),
            "--quick",
            "--repeats",
            "2",
            "--write-docs",
            "--docs-path",
            str(docs),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    out = proc.stdout
    assert "| Section | Measurement | Median |" in out
    for section in ("(a) parallel env", "(b) batched core", "(d) PPO"):
        assert section in out
    assert "acas_marl.parallel_env (paper)" in out and "plain numpy, same dynamics" in out
    assert "BatchedVecEnv x 8: learn() fps" in out
    text = docs.read_text()
    assert text.startswith("# Performance")
    assert "python benchmarks/run.py --quick" in text and "- CPU:" in text
    assert "| Section | Measurement |" in text


def test_bad_flags_are_refused() -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--sections", "xz"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert proc.returncode == 2
    assert "--sections" in proc.stderr
