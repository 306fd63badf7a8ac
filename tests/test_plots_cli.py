"""The CLI in-process: evaluate -> plot -> render with tiny budgets, plot of a run dir, and the
user errors of plot and render (exit status 2, one line on stderr)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

import acas_marl  # noqa: F401  (registers acas_marl/Acas2D-v0)
from acas_marl.cli import main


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


def _one_line_error(err: str, command: str, text: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"acas-marl {command}: error: ") and text in lines[0], err


@pytest.mark.slow  # evaluate, plot and render end to end: ~4 s (the budget of the default suite)
def test_evaluate_plot_render(
    tmp_path: Path, tiny_policy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval"
    assert main(["evaluate", "--policy", str(tiny_policy), "--episodes", "40", "--seed", "2",
                 "--out", str(out), "--trajectories", "10", "--no-progress"]) == 0
    stdout = capsys.readouterr().out
    assert "P(NMAC)" in stdout and "CRR" in stdout
    for name in ("summary.json", "episodes.csv", "trajectories.npz"):
        assert (out / name).is_file()
    summary = json.loads((out / "summary.json").read_text())
    for run in ("policy", "baseline"):
        assert sum(summary[run]["outcomes"].values()) == 40
        lo, hi = summary[run]["p_nmac_ci95"]
        assert 0.0 <= lo <= summary[run]["p_nmac"] <= hi <= 1.0

    assert main(["plot", str(out)]) == 0
    for name in ("trajectories_policy", "trajectories_baseline", "separation", "threat_time",
                 "mission", "reward_components"):
        png = out / f"{name}.png"
        assert png.is_file() and png.stat().st_size > 5000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    worst_seed = summary["policy"]["worst"][0]["seed"]
    gif = tmp_path / "worst.gif"
    capsys.readouterr()
    assert main(["render", "--policy", str(tiny_policy), "--seed", str(worst_seed),
                 "--frame-every", "25", "--out", str(gif)]) == 0
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames >= 3
    # the replayed encounter ends as the evaluation recorded it
    outcome = summary["policy"]["worst"][0]["outcome"]
    assert f"ownship: {outcome}" in capsys.readouterr().out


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
    assert main(["plot", str(run), "--out", str(tmp_path / "figs")]) == 0
    for name in ("training", "reward_components"):
        png = tmp_path / "figs" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000, name


def test_plot_and_render_user_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(tmp_path)]) == 2
    _one_line_error(capsys.readouterr().err, "plot", "nothing to plot")
    assert main(["render", "--policy", str(tmp_path / "none.zip"),
                 "--out", str(tmp_path / "a.gif")]) == 2
    _one_line_error(capsys.readouterr().err, "render", "does not exist")
    assert main(["render", "--out", str(tmp_path / "a.png")]) == 2
    _one_line_error(capsys.readouterr().err, "render", "must end in .gif")
    assert not list(tmp_path.iterdir())  # nothing written
