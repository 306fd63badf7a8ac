"""The whole user path in subprocesses, with tiny budgets: train -> evaluate -> plot -> render.

The one end-to-end test through ``python -m acas_marl.cli``; the other CLI tests call
``acas_marl.cli.main`` in-process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

TINY_HP = Path(__file__).with_name("tiny_ppo.yaml")
ENV = {**os.environ, "MPLBACKEND": "Agg"}


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "acas_marl.cli", *args],
        cwd=cwd,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.slow
def test_train_evaluate_plot_render(tmp_path: Path) -> None:
    run = tmp_path / "run"
    r = _cli(
        "train",
        "--steps",
        "512",
        "--eval-freq",
        "256",
        "--eval-episodes",
        "2",
        "--hyperparams",
        str(TINY_HP),
        "--seed",
        "1",
        "--out",
        str(run),
        "--no-progress",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert (run / "best_model.zip").is_file()
    # python -m acas_marl.cli is recorded as the console script's command
    command = json.loads((run / "config.json").read_text())["command"]
    assert command.startswith("acas-marl train --steps 512 "), command

    ev = tmp_path / "eval"
    r = _cli(
        "evaluate",
        "--policy",
        str(run),
        "--episodes",
        "30",
        "--seed",
        "4",
        "--out",
        str(ev),
        "--trajectories",
        "5",
        "--no-progress",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads((ev / "summary.json").read_text())
    assert summary["episodes"] == 30 and summary["seed"] == 4
    assert sum(summary["policy"]["outcomes"].values()) == 30

    for target in (ev, run):  # evaluation figures, then the training curve (Fig. 6)
        r = _cli("plot", str(target), cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    assert (ev / "trajectories_policy.png").stat().st_size > 5000
    assert (run / "training.png").stat().st_size > 5000

    seed = summary["policy"]["worst"][0]["seed"]
    gif = tmp_path / "worst.gif"
    r = _cli(
        "render",
        "--policy",
        str(run),
        "--seed",
        str(seed),
        "--frame-every",
        "50",
        "--out",
        str(gif),
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert f"ownship: {summary['policy']['worst'][0]['outcome']}" in r.stdout
