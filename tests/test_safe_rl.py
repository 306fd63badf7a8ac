"""Constrained PPO (acas_marl.training.lagrangian, docs/safe_rl.md): cost GAE on hand-made
trajectories, both multiplier updates, the rollout's costs, and tiny end-to-end runs that
``acas-marl evaluate`` loads and ``--resume`` continues."""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from acas_marl.cli import evaluate as evaluate_cli
from acas_marl.cli import train as train_cli
from acas_marl.envs.vec_env import BatchedVecEnv
from acas_marl.errors import UserError
from acas_marl.training import trainer
from acas_marl.training.lagrangian import (
    LagrangeMultiplier,
    PIDLagrangian,
    gae,
    lagrangian_settings,
    make_lagrangian_ppo,
)


# -- cost GAE -------------------------------------------------------------------------------
def test_gae_hand_made_trajectory() -> None:
    # one env, costs 0, 1, 1, values 0, episode ends after the third step: with lambda = 1
    # the advantage is the discounted cost-to-go, 0.75, 1.5, 1 for gamma = 0.5
    c = np.array([[0.0], [1.0], [1.0]])
    z = np.zeros_like(c)
    adv, ret = gae(c, z, z, np.array([5.0]), np.array([1.0]), 0.5, 1.0)
    np.testing.assert_allclose(adv[:, 0], [0.75, 1.5, 1.0])
    np.testing.assert_allclose(ret, adv)
    # an episode boundary at step 2 and a bootstrap from the last value (episode not done)
    v = np.array([[1.0], [2.0], [0.5]])
    starts = np.array([[1.0], [0.0], [1.0]])
    adv, ret = gae(c, v, starts, np.array([4.0]), np.array([0.0]), 0.5, 0.5)
    d2 = 1.0 + 0.5 * 4.0 - 0.5          # 2.5, bootstrapped with last_values
    d1 = 1.0 + 0.0 - 2.0                # -1, next step starts a new episode
    d0 = 0.0 + 0.5 * 2.0 - 1.0          # 0
    np.testing.assert_allclose(adv[:, 0], [d0 + 0.25 * d1, d1, d2])
    np.testing.assert_allclose(ret[:, 0], adv[:, 0] + v[:, 0])


def test_gae_matches_sb3_rollout_buffer() -> None:
    from gymnasium import spaces
    from stable_baselines3.common.buffers import RolloutBuffer

    rng = np.random.default_rng(0)
    n, e = 7, 3
    buf = RolloutBuffer(n, spaces.Box(-1, 1, (2,)), spaces.Box(-1, 1, (1,)), "cpu",
                        gamma=0.9, gae_lambda=0.8, n_envs=e)
    import torch as th

    r, v = rng.random((n, e)), rng.random((n, e))
    starts = (rng.random((n, e)) < 0.3).astype(np.float64)
    for t in range(n):
        buf.add(np.zeros((e, 2)), np.zeros((e, 1)), r[t], starts[t], th.as_tensor(v[t]),
                th.zeros(e))
    last, dones = rng.random(e), np.array([1.0, 0.0, 1.0])
    buf.compute_returns_and_advantage(th.as_tensor(last), dones)
    adv, ret = gae(r, v, starts, last, dones, 0.9, 0.8)
    np.testing.assert_allclose(adv, buf.advantages, rtol=1e-5)
    np.testing.assert_allclose(ret, buf.returns, rtol=1e-5)


# -- the multipliers ------------------------------------------------------------------------
@pytest.mark.parametrize("make", [lambda: LagrangeMultiplier(1.0, lambda_lr=0.1),
                                  lambda: PIDLagrangian(1.0, kp=0.1, ki=0.05, kd=0.1)],
                         ids=["ppo-lag", "pid-lag"])
def test_multiplier_rises_above_limit_and_falls_to_zero_below(make) -> None:  # type: ignore[no-untyped-def]
    m = make()
    values = [m.update(3.0) for _ in range(20)]
    assert values[0] > 0 and values[-1] > values[0]
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(values))  # constant excess: rising
    down = [m.update(0.2) for _ in range(200)]
    assert down[-1] == 0.0 and min(down) == 0.0
    assert all(x >= 0 for x in values + down)
    # the state restores the multiplier exactly
    twin = make()
    twin.load_state(m.state())
    assert twin.update(2.0) == m.update(2.0)


def test_pid_derivative_answers_a_rising_cost() -> None:
    pid = PIDLagrangian(1.0, kp=0.0, ki=0.0, kd=1.0)
    pid.update(1.0)
    assert pid.update(3.0) == pytest.approx(2.0)   # kd * (3 - 1)
    assert pid.update(2.0) == 0.0                  # falling cost: no derivative term


def test_lagrangian_settings_are_checked() -> None:
    got = lagrangian_settings({"cost_limit": 2, "lagrangian": {"kp": 1}}, "f")
    assert got == (2.0, {"kp": 1.0})
    for hp, message in [({}, "needs cost_limit"), ({"cost_limit": -1}, "needs cost_limit"),
                        ({"cost_limit": 1, "lagrangian": {"kq": 1}}, "unknown key 'kq'"),
                        ({"cost_limit": 1, "lagrangian": {"cost_gamma": 2}}, "in \\[0, 1\\]")]:
        with pytest.raises(UserError, match=message):
            lagrangian_settings(hp, "f")


# -- the rollout's costs --------------------------------------------------------------------
def test_rollout_costs_read_from_the_core_equal_the_infos() -> None:
    """The batched env gives infos without ``cost`` (except at episode ends); the costs read
    from its core equal those of the full infos, reset rows included."""
    got = []
    for full in (False, True):
        env = BatchedVecEnv("paper", n_envs=8, seed=3, full_info=full, dt=0.5)
        model = make_lagrangian_ppo("ppo-lag", env, 0.0, {}, n_steps=64, batch_size=64,
                                    n_epochs=1, seed=0, device="cpu")
        model.learn(64 * 8)
        got.append((model._costs.copy(), list(model.ep_cost_buffer)))
    np.testing.assert_array_equal(got[0][0], got[1][0])
    assert got[0][1] == got[1][1] and len(got[0][1]) > 0
    assert got[0][0].sum() > 0


# -- end to end -----------------------------------------------------------------------------
SAFE_HP = """acas_marl/Acas2D-v0:
  cost_limit: 0.5
  lagrangian: {{lambda_lr: 0.5, kp: 0.5, ki: 0.5}}
  n_steps: 64
  batch_size: 128
  n_epochs: 2
  vec: batched
  n_envs: 8
  timeout: terminal
  env_kwargs: {{dt: 0.5}}
{extra}"""


def _parse(module, argv: list[str]) -> argparse.Namespace:  # type: ignore[no-untyped-def]
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return parser.parse_args(argv)


@pytest.mark.parametrize("algo", ["ppo-lag", "pid-lag"])
def test_tiny_constrained_run_evaluates_and_resumes(tmp_path: Path, algo: str) -> None:
    hp = tmp_path / "safe.yaml"
    hp.write_text(SAFE_HP.format(extra=""))
    out = tmp_path / "run"
    argv = ["--hyperparams", str(hp), "--algo", algo, "--steps", "1536", "--eval-freq", "512",
            "--eval-episodes", "4", "--checkpoint-freq", "1024", "--no-progress", "--out",
            str(out)]
    assert trainer.run(_parse(train_cli, argv)) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == algo
    rows = list(csv.DictReader((out / "safety.csv").open()))
    # one row per update (whether the rollout that reaches the budget is learned from is the
    # trainer's business)
    assert [int(r["timesteps"]) for r in rows][:2] == [512, 1024]
    assert int(rows[-1]["timesteps"]) <= 1536
    lam = [float(r["lambda"]) for r in rows]
    assert all(x >= 0 for x in lam) and float(rows[-1]["cost_limit"]) == 0.5
    assert any(np.isfinite(float(r["ep_cost"])) for r in rows)
    # the policy is a plain ActorCriticPolicy zip; the cost critic lies beside it
    names = zipfile.ZipFile(out / "final_model.zip").namelist()
    assert "policy.pth" in names and "cost_critic.pth" in names
    from acas_marl.policy_file import load_safe

    load_safe(out / "final_model.zip")
    ev = tmp_path / "eval"
    assert evaluate_cli.run(_parse(evaluate_cli, ["--policy", str(out), "--episodes", "20",
                                                  "--out", str(ev), "--no-progress"])) == 0
    assert json.loads((ev / "summary.json").read_text())
    # --resume rebuilds the constrained PPO with its critic and multiplier
    with pytest.raises(UserError, match="drop --algo"):
        trainer.run(_parse(train_cli, ["--resume", str(out), "--algo", "ppo"]))
    assert trainer.run(_parse(train_cli, ["--resume", str(out), "--steps", "2560",
                                          "--no-progress"])) == 0
    rows = list(csv.DictReader((out / "safety.csv").open()))
    assert 2048 <= int(rows[-1]["timesteps"]) <= 2560


def test_constrained_algo_needs_a_cost_limit(tmp_path: Path) -> None:
    hp = tmp_path / "plain.yaml"
    hp.write_text("n_steps: 64\nbatch_size: 64\n")
    with pytest.raises(UserError, match="needs cost_limit"):
        trainer.run(_parse(train_cli, ["--hyperparams", str(hp), "--algo", "ppo-lag",
                                       "--out", str(tmp_path / "r"), "--no-progress"]))
    assert not (tmp_path / "r").exists()


def test_shipped_paper_safe_loads_safely() -> None:
    from acas_marl import pretrained
    from acas_marl.policy_file import load_safe
    from acas_marl.run_record import resolve_policy

    assert "paper-safe" in pretrained.available()
    for arg in ("pretrained:paper-safe", "paper-safe"):
        rec = resolve_policy(arg)
        assert rec.path == pretrained.path("paper-safe") and rec.scenario is not None
        assert rec.scenario.observation.heading_encoding == "sincos"
    load_safe(pretrained.path("paper-safe"))
    meta = pretrained.metadata("paper-safe")
    assert meta["algo"] == "pid-lag" and meta["hyperparams"]["cost_limit"] == 0.1
    ev = meta["evaluation_1e5"]["policy"]
    assert ev["outcomes"]["collision"] == 0 and ev["los_rate"] <= 0.02
