"""experiments/dagger_mdp.py: the labels the experts give, and the fit (the runs are slow)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from conftest import load_experiment

from acas_marl.sim.avoiders.mdp_table import COC
from acas_marl.sim.core import ACTIVE, GOAL


def _module() -> ModuleType:
    return load_experiment("dagger_mdp")


class _FakeMDP:
    """advise() gives fixed actions and advisories; aircraft 0 flies in the rows ``flying``."""

    index = 0

    def __init__(self, actions: np.ndarray, advisories: np.ndarray, flying: np.ndarray) -> None:
        self.actions, self.advisories, self.flying = actions, advisories, flying

    def advise(self, info: Any) -> tuple[np.ndarray, np.ndarray]:
        return self.actions, self.advisories

    def traffic(self, info: Any) -> tuple[np.ndarray, ...]:
        st = np.where(self.flying, ACTIVE, GOAL)[:, None].repeat(2, axis=1)
        z = np.zeros_like(st, dtype=float)
        return z, z, z, st


class _Const:
    def __init__(self, value: float) -> None:
        self.value = value

    def act(self, obs: np.ndarray, info: Any) -> np.ndarray:
        return np.full(obs.shape[0], self.value)


def test_shield_labels_are_the_policy_unless_the_mdp_alerts_and_only_flying_rows() -> None:
    dm = _module()
    mdp = _FakeMDP(np.array([0.3, -1.0, 0.5, 1.0]), np.array([COC, 4, 1, COC]),
                   np.array([True, True, True, False]))
    obs = np.arange(8, dtype=float).reshape(4, 2)
    shielded = dm.Shadowed(mdp, _Const(0.9), expert_flies=False, shield=_Const(-0.2))
    flown = shielded.act(obs, {})
    np.testing.assert_array_equal(flown, [0.9] * 4)  # the actor flies
    np.testing.assert_array_equal(shielded.labels[0], np.float32([-0.2, -1.0, 0.5]))
    np.testing.assert_array_equal(shielded.obs[0], obs[:3].astype(np.float32))
    plain = dm.Shadowed(mdp, _Const(0.9), expert_flies=True)
    np.testing.assert_array_equal(plain.act(obs, {}), mdp.actions)  # the expert flies
    np.testing.assert_array_equal(plain.labels[0], np.float32([0.3, -1.0, 0.5]))


@pytest.mark.slow  # ~5-15 s of fitting: the default suite is near its 2-minute budget
def test_fit_moves_the_actor_towards_the_labels() -> None:
    from stable_baselines3 import PPO

    from acas_marl.evaluation.controllers import SB3Controller
    from acas_marl.pretrained import path

    dm = _module()
    model = PPO.load(path("general"), device="cpu")
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (1024, model.observation_space.shape[0])).astype(np.float32)
    labels = np.where(obs[:, 0] > 0, 1.0, -1.0).astype(np.float32)  # a rule to learn

    def mse() -> float:
        return float(np.mean((SB3Controller(model).act(obs, {}) - labels) ** 2))

    before = mse()
    dm.fit(model, obs, labels, epochs=200, seed=0)
    assert mse() < 0.5 * before


@pytest.mark.slow
def test_a_small_run_writes_loadable_policies(tmp_path: Path, mdp_table_cache: Path) -> None:
    from acas_marl.evaluation.controllers import load_policy

    dm = _module()
    args = [str(tmp_path), "--iterations", "1", "--encounters", "5", "--expert", "shield"]
    assert dm.main(args) == 0
    ctrl = load_policy(tmp_path / "dagger_1.zip")
    assert ctrl.act(np.zeros((3, ctrl.obs_dim), np.float32), {}).shape == (3,)
    assert (tmp_path / "dagger_1.yaml").is_file()
