"""``acas-marl train`` with tiny budgets: run directory, hyperparameter files, errors, resume and
interruption (the best model must stay loadable)."""

from __future__ import annotations

import argparse
import csv
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from acas_marl.cli import main
from acas_marl.cli import train as train_cli
from acas_marl.envs.single_agent import ENV_ID
from acas_marl.errors import UserError
from acas_marl.training import envs, hyperparams, trainer

#: PPO collects n_steps per env before it checks the budget: small rollouts for tiny runs.
TINY_HP = Path(__file__).with_name("tiny_ppo.yaml")
TINY = ["--steps", "512", "--eval-freq", "256", "--eval-episodes", "2", "--checkpoint-freq",
        "256", "--no-progress", "--hyperparams", str(TINY_HP)]


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    return parser.parse_args(argv)


def _train(argv: list[str]) -> int:
    return trainer.run(_parse(argv))


def test_cli_smoke_run_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "run"
    argv = ["train", *TINY, "--seed", "3", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", ["acas-marl", *argv])  # as the console script sets it
    assert main(argv) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["seed"] == 3 and config["steps"] == 512 and config["n_envs"] == 1
    assert config["scenario"] == "paper" and config["env_id"] == ENV_ID
    assert config["command"] == shlex.join(["acas-marl", *argv])
    for pkg in ("python", "acas_marl", "stable-baselines3", "torch", "gymnasium", "pettingzoo",
                "numpy"):
        assert config["versions"][pkg]
    assert (out / config["scenario_file"]).exists()
    rows = list(csv.DictReader((out / "evaluations.csv").open()))
    assert [int(r["timesteps"]) for r in rows] == [256, 512]
    for r in rows:
        assert int(r["goal"]) + int(r["collision"]) + int(r["timeout"]) == 2
    assert list(out.glob("tb/*/events.out.tfevents.*"))
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [
        "ckpt_000000256.zip", "ckpt_000000512.zip"]
    from stable_baselines3 import PPO

    for name in ("best_model.zip", "final_model.zip"):
        model = PPO.load(out / name, device="cpu")
        assert model.observation_space.shape == (8,)
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["timesteps"] == 512 and summary["complete"]


def test_same_seed_same_evaluations(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    assert _train([*TINY, "--steps", "256", "--seed", "5", "--out", str(a)]) == 0
    assert _train([*TINY, "--steps", "256", "--seed", "5", "--out", str(b)]) == 0
    rows_a = (a / "evaluations.csv").read_text()
    assert rows_a == (b / "evaluations.csv").read_text()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--steps", "0"], "--steps"),
        (["--n-envs", "0"], "--n-envs"),
        (["--seed", "-1"], "--seed"),
        (["--seed", str(10**9)], "--seed"),
        (["--threads", "0"], "--threads"),
        (["--hyperparams", "/nonexistent/hp.yaml"], "cannot read"),
        (["--scenario", "no_such_scenario"], "no_such_scenario"),
    ],
)
def test_bad_options_are_user_errors(tmp_path: Path, argv: list[str], message: str) -> None:
    with pytest.raises(UserError, match=message):
        _train([*TINY, *argv, "--out", str(tmp_path / "r")])


def test_bad_option_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--steps", "-5", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("acas-marl train: error: ") and "--steps" in err[0]
    assert not (tmp_path / "r").exists()


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "hp.yaml"
    path.write_text(text)
    return path


def test_hyperparams_zoo_style_and_flat(tmp_path: Path) -> None:
    zoo = _write(tmp_path, f"""
{ENV_ID}:
  n_timesteps: !!float 2e5
  n_envs: 4
  policy: MlpPolicy
  learning_rate: lin_3e-4
  n_steps: 512
  gamma: 0.995
  policy_kwargs:
    net_arch: {{pi: [32, 32], vf: [64, 64]}}
    activation_fn: relu
  env_kwargs:
    observation: {{heading_encoding: sincos}}
other/Env-v0:
  n_steps: 7
""")
    hp = hyperparams.load_hyperparams(zoo)
    assert hp["n_envs"] == 4 and hp["n_steps"] == 512
    kw = hyperparams.ppo_kwargs(hp)
    assert kw["learning_rate"](1.0) == pytest.approx(3e-4)
    assert kw["learning_rate"](0.5) == pytest.approx(1.5e-4)
    import torch.nn as nn

    assert kw["policy_kwargs"]["activation_fn"] is nn.ReLU
    assert kw["policy_kwargs"]["net_arch"] == {"pi": [32, 32], "vf": [64, 64]}
    settings = trainer._resolve_settings(_parse(["--hyperparams", str(zoo)]))
    assert settings["steps"] == 200_000 and settings["n_envs"] == 4
    assert settings["scenario"].observation.heading_encoding == "sincos"
    # options win over the file
    settings = trainer._resolve_settings(_parse(["--hyperparams", str(zoo), "--n-envs", "2"]))
    assert settings["n_envs"] == 2
    flat = _write(tmp_path, "n_steps: 256\nbatch_size: 32\nent_coef: 0.01\n")
    assert hyperparams.ppo_kwargs(hyperparams.load_hyperparams(flat)) == {
        "n_steps": 256, "batch_size": 32, "ent_coef": 0.01}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("n_stepz: 5\n", "unknown key"),
        ("policy_kwargs: 'dict(net_arch=[64])'\n", "mapping"),
        ("policy_kwargs: {activation_fn: 'nn.Tanh'}\n", "activation_fn"),
        ("policy_kwargs: {activation_fn: __import__}\n", "activation_fn"),
        ("policy_kwargs: {net_arch: [64, -1]}\n", "net_arch"),
        ("learning_rate: 'lambda p: p'\n", "learning_rate"),
        ("n_steps: 1.5\n", "n_steps"),
        ("policy: CnnPolicy\n", "MlpPolicy"),
        ("env_kwargs: {observation: {heading: sincos}}\n", "heading"),
        ("- 1\n- 2\n", "mapping"),
        ("a: [1\n", "YAML"),
    ],
)
def test_bad_hyperparams(tmp_path: Path, text: str, message: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(UserError, match=message):
        trainer._resolve_settings(_parse(["--hyperparams", str(path)]))


def test_resume_keeps_timestep_count(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _train([*TINY, "--steps", "256", "--out", str(out)]) == 0
    with pytest.raises(UserError, match="already holds a run"):
        _train([*TINY, "--out", str(out)])
    with pytest.raises(UserError, match="drop --seed"):
        _train(["--resume", str(out), "--seed", "1"])
    assert _train(["--resume", str(out), "--steps", "512", "--no-progress"]) == 0
    from stable_baselines3 import PPO

    assert PPO.load(out / "final_model.zip", device="cpu").num_timesteps == 512
    rows = list(csv.DictReader((out / "evaluations.csv").open()))
    assert [int(r["timesteps"]) for r in rows] == [256, 512]
    summary = json.loads((out / "train_summary.json").read_text())
    assert [s["end_timesteps"] for s in summary["segments"]] == [256, 512]
    with pytest.raises(UserError, match="not a training run"):
        _train(["--resume", str(tmp_path)])


def test_batched_vec_env(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _train([*TINY, "--n-envs", "4", "--vec", "batched", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "evaluations.csv").open()))
    assert int(rows[-1]["timesteps"]) >= 512


@pytest.mark.parametrize(
    "sig", [pytest.param(signal.SIGINT, marks=pytest.mark.slow),  # 6-16 s each (a subprocess
            pytest.param(signal.SIGTERM, marks=pytest.mark.slow)]  # training from cold caches)
)
def test_interrupt_leaves_loadable_best_model(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "acas_marl.cli", "train", "--steps", "1000000", "--eval-freq",
         "256", "--eval-episodes", "1", "--checkpoint-freq", "100000", "--no-progress",
         "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / "evaluations.csv").exists() or len(
            (out / "evaluations.csv").read_text().splitlines()) < 3:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no evaluation within 120 s"
            time.sleep(0.2)
        os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert signal.Signals(sig).name in err
    from stable_baselines3 import PPO

    model = PPO.load(out / "best_model.zip", device="cpu")
    assert model.observation_space.shape == (8,)
    state = json.loads((out / "state.json").read_text())
    assert state["segments"][-1]["interrupted"]
    ckpt = out / state["last_checkpoint"]
    assert PPO.load(ckpt, device="cpu").num_timesteps == state["timesteps"]
    assert not list(out.glob(".*.tmp*"))  # no temporary files left behind
    assert not (out / "final_model.zip").exists()


@pytest.mark.parametrize("mode", ["bootstrap", "terminal"])
def test_timeout_mode(mode: str) -> None:
    import numpy as np

    from acas_marl.sim.scenario import paper

    sc = paper().with_overrides(max_cycles=3)
    venv = envs.make_train_env(sc, 2, "dummy", mode)
    venv.reset()
    for _ in range(3):
        _, _, dones, infos = venv.step(np.zeros((2, 1), np.float32))
    assert dones.all()
    assert [i["TimeLimit.truncated"] for i in infos] == [mode == "bootstrap"] * 2
    assert all("terminal_observation" in i for i in infos)


def test_shipped_hyperparams_by_name(tmp_path: Path) -> None:
    assert "replication" in hyperparams.shipped_hyperparams()
    settings = trainer._resolve_settings(_parse(["--hyperparams", "replication"]))
    assert settings["timeout"] == "terminal" and settings["eval_episodes"] == 100
    assert settings["ppo_kwargs"] == {"batch_size": 256}
    assert settings["steps"] == 2**21 and settings["n_envs"] == 8
    assert settings["normalize_reward"] is True
    assert settings["scenario"].dt == pytest.approx(0.1)
    assert settings["scenario"].observation.heading_encoding == "sincos"
    settings = trainer._resolve_settings(_parse(["--hyperparams", "replication", "--timeout",
                                                  "bootstrap", "--heading-encoding", "paper"]))
    assert settings["timeout"] == "bootstrap"
    assert settings["scenario"].observation.heading_encoding == "paper"
    # the paper's protocol is the default
    settings = trainer._resolve_settings(_parse([]))
    assert settings["ppo_kwargs"] == {} and settings["timeout"] == "bootstrap"
    assert settings["steps"] == 2**20 and settings["n_envs"] == 1
    assert settings["eval_freq"] == 2**15 and settings["eval_episodes"] == 10
    assert settings["scenario"].observation.heading_encoding == "paper"
    bad = tmp_path / "bad.yaml"
    bad.write_text("timeout: never\n")
    with pytest.raises(UserError, match="timeout"):
        trainer._resolve_settings(_parse(["--hyperparams", str(bad)]))


def test_normalize_reward_option(tmp_path: Path) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    from acas_marl.sim.scenario import paper

    ok = _write(tmp_path, "normalize: {norm_reward: true}\n")
    settings = trainer._resolve_settings(_parse(["--hyperparams", str(ok)]))
    assert settings["normalize_reward"] is True
    venv = envs.make_train_env(paper(), 1, "dummy", "terminal", True, 0.999)
    assert isinstance(venv, VecNormalize) and not venv.norm_obs and venv.gamma == 0.999
    for text in ("normalize: {norm_obs: true}\n", "normalize: 1\n", "normalize: {scale: 2}\n"):
        bad = _write(tmp_path, text)
        with pytest.raises(UserError, match="normalize"):
            trainer._resolve_settings(_parse(["--hyperparams", str(bad)]))
