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


def test_general_is_shipped_and_flies_any_scenario() -> None:
    """The general policy: registered by name, its record beside it, and it flies a scenario
    it was not trained on (crossing, one intruder observed through K = 3 padded slots)."""
    from acas_marl.evaluation.controllers import load_policy
    from acas_marl.evaluation.engine import run_batched
    from acas_marl.run_record import apply_policy_settings, resolve_policy

    assert "general" in pretrained.available()
    meta = pretrained.metadata("general")
    assert meta["command"].startswith("acas-marl train --hyperparams general")
    assert meta["seed"] == 0 and meta["wall_time_s"] > 0
    rec = resolve_policy("general")
    assert rec.scenario is not None and rec.scenario.observation.n_intruders == 3
    sc, applied = apply_policy_settings(load_scenario("crossing"), rec)
    assert applied is not None and sc.dt == 0.1
    ctrl = load_policy(rec.path, sc)
    res = run_batched(sc, eval_seeds(0, 200), {0: ctrl})
    # measured on 10^4 encounters: 100 % GOAL, 0 NMAC (docs/generalisation.md)
    assert (res.outcome[:, 0] == 1).all()
