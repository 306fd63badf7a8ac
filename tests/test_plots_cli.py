"""Subprocess smoke tests: evaluate -> plot -> render with tiny budgets, and plot of a run dir."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import acas_marl  # noqa: F401  (registers acas_marl/Acas2D-v0)

ENV = {**os.environ, "MPLBACKEND": "Agg"}


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "acas_marl.cli", *args], cwd=cwd, env=ENV, capture_output=True,
        text=True, timeout=300,
    )


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import gymnasium
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = gymnasium.make("acas_marl/Acas2D-v0", scenario="paper")
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    path = tmp_path_factory.mktemp("pol") / "tiny.zip"
    model.save(path)
    return path


def test_evaluate_plot_render(tmp_path: Path, tiny_policy: Path) -> None:
    out = tmp_path / "eval"
    r = _cli("evaluate", "--policy", str(tiny_policy), "--episodes", "40", "--seed", "2",
             "--out", str(out), "--trajectories", "10", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "P(NMAC)" in r.stdout and "CRR" in r.stdout
    for name in ("summary.json", "episodes.csv", "trajectories.npz"):
        assert (out / name).is_file()
    summary = json.loads((out / "summary.json").read_text())
    for run in ("policy", "baseline"):
        assert sum(summary[run]["outcomes"].values()) == 40
        lo, hi = summary[run]["p_nmac_ci95"]
        assert 0.0 <= lo <= summary[run]["p_nmac"] <= hi <= 1.0

    r = _cli("plot", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("trajectories_policy", "trajectories_baseline", "separation", "threat_time",
                 "mission", "reward_components"):
        png = out / f"{name}.png"
        assert png.is_file() and png.stat().st_size > 5000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    worst_seed = summary["policy"]["worst"][0]["seed"]
    gif = tmp_path / "worst.gif"
    r = _cli("render", "--policy", str(tiny_policy), "--seed", str(worst_seed),
             "--frame-every", "25", "--out", str(gif), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames >= 3
    # the replayed encounter ends as the evaluation recorded it
    outcome = summary["policy"]["worst"][0]["outcome"]
    assert f"ownship: {outcome}" in r.stdout


def test_plot_training_run_dir(tmp_path: Path) -> None:
    from acas_marl.training.monitor import EVAL_FIELDS

    run = tmp_path / "run"
    run.mkdir()
    with open(run / "evaluations.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=EVAL_FIELDS)
        w.writeheader()
        for j in range(1, 6):
            w.writerow({"timesteps": 2**15 * j, "mean_reward": 100.0 * j, "std_reward": 10.0,
                        "mean_length": 600 + j, "goal": j + 4, "collision": 6 - j, "timeout": 0,
                        "best": 1})
    r = _cli("plot", str(run), "--out", str(tmp_path / "figs"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "figs" / "training.png").is_file()
    assert (tmp_path / "figs" / "reward_components.png").is_file()


def test_plot_and_render_user_errors(tmp_path: Path) -> None:
    r = _cli("plot", str(tmp_path), cwd=tmp_path)
    assert r.returncode == 2
    assert "nothing to plot" in r.stderr
    r = _cli("render", "--policy", str(tmp_path / "none.zip"), "--out", str(tmp_path / "a.gif"),
             cwd=tmp_path)
    assert r.returncode == 2
    assert "does not exist" in r.stderr
    r = _cli("render", "--out", str(tmp_path / "a.png"), cwd=tmp_path)
    assert r.returncode == 2
