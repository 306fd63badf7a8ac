"""Scripted policies against invariants, and the ScriptedAgents wrapper."""

from __future__ import annotations

import numpy as np
import pytest

import acas_marl
from acas_marl.envs.wrappers import ScriptedAgents
from acas_marl.sim.policies import FlyToGoal, Policy, StraightFlight, make_policy, policy_class
from acas_marl.sim.scenario import AircraftSpec, Goal, Scenario, StartState


def _lone(psi: float) -> Scenario:
    ac = AircraftSpec(
        "ownship", "fly_to_goal", StartState(20.0, 100.0, psi), goal=Goal(291.2, 100.0, 28.8)
    )
    return Scenario(name="lone", aircraft=(ac,), t_episode=20.0)


@pytest.mark.parametrize("psi", [0.0, 60.0, -90.0, 179.0])
def test_fly_to_goal_reaches_the_goal_from_any_heading(psi):
    sc = _lone(psi % 360)
    env = acas_marl.parallel_env(sc)
    policy = make_policy("fly_to_goal", sc.aircraft[0], sc)
    env.reset(seed=0)
    max_turn = 0.0
    prev = None
    while env.agents:
        obs, info = env.policy_input("ownship")
        a = policy.act(obs, info)
        assert a.shape == (1,) and -1.0 <= a[0] <= 1.0
        _, _, _, _, infos = env.step({"ownship": a})
        if prev is not None:
            max_turn = max(max_turn, abs((infos["ownship"]["psi"] - prev + 180) % 360 - 180))
        prev = infos["ownship"]["psi"]
    assert infos["ownship"]["outcome"] == "goal"
    assert max_turn <= 56.2 * 0.01 + 1e-6  # within the 4 g limit


def test_fly_to_goal_is_batched_and_signed():
    sc = _lone(0.0)
    policy = make_policy("fly_to_goal", sc.aircraft[0], sc)
    info = {"psi": np.array([0.0, 0.0, 350.0]), "phi_goal": np.array([10.0, 350.0, 10.0])}
    a = policy.act(np.zeros((3, 8), np.float32), info)
    assert a[0] > 0 and a[1] < 0 and a[2] > 0  # turn left, right, and left across 0/360
    assert a[0] == pytest.approx(-a[1])


def test_straight_flight_is_zero():
    a = StraightFlight().act(np.zeros((5, 8), np.float32), {})
    assert a.shape == (5,) and not a.any()


def test_policy_lookup_and_errors():
    assert policy_class("straight") is StraightFlight
    assert policy_class("acas_marl.sim.policies:FlyToGoal") is FlyToGoal
    with pytest.raises(ValueError, match="unknown policy 'zigzag'"):
        policy_class("zigzag")
    with pytest.raises(ValueError, match="cannot import module 'no_such_module'"):
        policy_class("no_such_module:Foo")
    with pytest.raises(ValueError, match="has no 'Nope'"):
        policy_class("acas_marl.sim.policies:Nope")
    with pytest.raises(ValueError, match="not a subclass"):
        policy_class("acas_marl.sim.scenario:Scenario")
    with pytest.raises(ValueError, match="needs a goal"):
        make_policy("fly_to_goal", acas_marl.paper().aircraft[1], acas_marl.paper())


class _Hard(Policy):
    def act(self, obs, info):
        return np.full(obs.shape[0], -1.0)


def test_scripted_wrapper_flies_given_policies():
    base = acas_marl.parallel_env()
    env = ScriptedAgents(base, {"traffic_0": _Hard()})
    obs, infos = env.reset(seed=3)
    assert set(obs) == {"ownship"} and set(infos) == {"ownship"}
    psi0 = env.scripted_infos["traffic_0"]["psi"]
    env.step({"ownship": np.zeros(1)})
    dpsi = (env.scripted_infos["traffic_0"]["psi"] - psi0 + 180) % 360 - 180
    assert dpsi == pytest.approx(-0.5619, abs=1e-3)  # a -4 g turn for one step
    with pytest.raises(ValueError, match="scripted"):
        env.step({"ownship": np.zeros(1), "traffic_0": np.zeros(1)})
    with pytest.raises(KeyError, match="nobody"):
        ScriptedAgents(acas_marl.parallel_env(), {"nobody": _Hard()})
