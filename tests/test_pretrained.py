"""The shipped policy: present, documented, loadable, and flying its scenario."""

from __future__ import annotations

import pytest

from acas_marl import pretrained
from acas_marl.envs.single_agent import AcasGymEnv
from acas_marl.errors import UserError
from acas_marl.seeding import eval_seeds
from acas_marl.sim.scenario_io import load_scenario
from acas_marl.training.monitor import model_predictor, run_episodes


def test_path_and_record() -> None:
    p = pretrained.path()
    assert p.name == "paper.zip" and p.is_file()
    assert "paper" in pretrained.available()
    meta = pretrained.metadata()
    assert meta["command"].startswith("acas-marl train")
    assert isinstance(meta["seed"], int)
    for key in ("stable-baselines3", "torch", "gymnasium", "numpy", "python"):
        assert meta["versions"][key]
    assert meta["wall_time_s"] > 0
    with pytest.raises(UserError, match="no pretrained policy"):
        pretrained.path("no_such_policy")


def test_flies_its_scenario() -> None:
    from stable_baselines3 import PPO

    sc = load_scenario(pretrained.path().with_suffix(".yaml"))
    model = PPO.load(pretrained.path(), device="cpu")
    env = AcasGymEnv(sc)
    assert model.observation_space.shape == env.observation_space.shape
    res = run_episodes(model_predictor(model), env, eval_seeds(7, 20))
    assert res["goal"] == 20, res
