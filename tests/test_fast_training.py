"""Fast training: the evaluation inside training runs on the batched engine and gives the numbers
the one-episode-at-a-time path gives."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from acas_marl.cli import main
from acas_marl.envs.shared_policy import JointEvalEnv, make_marl_vec_env
from acas_marl.envs.single_agent import AcasGymEnv
from acas_marl.policy_zip import read_data
from acas_marl.run_record import RunDirectory
from acas_marl.seeding import callback_seeds
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import load_scenario
from acas_marl.training.hyperparams import load_hyperparams
from acas_marl.training.monitor import batched_episodes, model_predictor, run_episodes


@pytest.mark.parametrize(("name", "bias"), [("paper", 0.0), ("cooperative_pair", 0.02)])
def test_batched_evaluation_equals_one_episode_at_a_time(name: str, bias: float) -> None:
    torch.manual_seed(0)
    sc = load_scenario(name).with_overrides(dt=0.1)
    env = JointEvalEnv(sc) if len(sc.learning_agents) > 1 else AcasGymEnv(sc)
    model = PPO("MlpPolicy", AcasGymEnv(sc) if len(sc.learning_agents) == 1 else
                _single(sc), seed=0, device="cpu")
    with torch.no_grad():  # steer hard, so that several outcomes happen
        model.policy.action_net.weight.mul_(30.0)
        model.policy.action_net.bias.fill_(bias)
    seeds = callback_seeds(0, 60)
    a = run_episodes(model_predictor(model), env, seeds)
    b = batched_episodes(model, sc, seeds)
    assert (a["goal"], a["collision"], a["timeout"]) == (b["goal"], b["collision"], b["timeout"])
    assert a["goal"] + a["collision"] + a["timeout"] == 60
    assert max(a["goal"], a["collision"], a["timeout"]) < 60  # not one outcome only
    np.testing.assert_array_equal(a["lengths"], b["lengths"])
    # float32 actor on a batch of 60 vs 1 row: returns agree to float32 precision
    np.testing.assert_allclose(a["returns"], b["returns"], rtol=1e-6)


def _single(sc: Scenario) -> Any:
    """The shared-policy VecEnv: the spaces of one learning aircraft of a multi-learner
    scenario."""
    return make_marl_vec_env(sc, n_copies=1)


def test_the_fast_configuration_is_what_runs(tmp_path: Path) -> None:
    """`acas-marl train --hyperparams fast` trains SB3 PPO with the file's settings on the
    batched VecEnv: read back from the run record and from the saved model itself."""
    out = tmp_path / "run"
    assert main(["train", "--hyperparams", "fast", "--steps", "16384", "--eval-freq", "16384",
                 "--eval-episodes", "20", "--no-progress", "--out", str(out)]) == 0
    hp = load_hyperparams("fast")  # type: ignore[arg-type]
    config = json.loads((out / "config.json").read_text())
    assert config["vec"] == "batched" == hp["vec"]
    assert config["n_envs"] == hp["n_envs"] == 512
    assert config["timeout"] == "terminal" and config["normalize_reward"] is True
    data = read_data(out / "final_model.zip")  # what SB3 saved of the model that ran
    for key in ("n_steps", "batch_size", "n_epochs", "n_envs"):
        assert data[key] == hp[key], key
    assert data["learning_rate"] == hp["learning_rate"]
    assert data["num_timesteps"] == 16384
    sc = RunDirectory(out).scenario()
    assert (sc.dt, sc.observation.heading_encoding) == (0.1, "sincos")
    rows = (out / "evaluations.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith("16384,")
