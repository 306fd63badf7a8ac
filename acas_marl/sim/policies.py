"""Scripted policies: small classes from a batch of observations to a batch of actions.

One interface serves the single-encounter env (batch of 1) and the batched engine (batch of
thousands): :meth:`Policy.act` takes the aircraft's observations, shape (B, obs_dim), and its raw
outputs (``acas_marl.sim.core.OUTPUT_FIELDS`` -> arrays of shape (B,), SI units, angles in degrees),
and returns actions of shape (B,) in [-1, 1] (the fraction of the lateral-acceleration limit).

Write a new one by subclassing :class:`Policy`; a scenario names it as ``module:Class``.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping

import numpy as np

from acas_marl.errors import UserError
from acas_marl.sim.scenario import AircraftSpec, Scenario


class Policy:
    """Base class of scripted policies.

    Subclasses override :meth:`act`; :meth:`bind` receives the aircraft the policy flies (its
    speed and limits) once, before the first episode.
    """

    aircraft: AircraftSpec | None = None
    dt: float = 0.01

    def bind(self, aircraft: AircraftSpec, scenario: Scenario) -> None:
        self.aircraft = aircraft
        self.dt = scenario.dt

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        raise NotImplementedError


class StraightFlight(Policy):
    """a_lat = 0: the paper's traffic, and its fly-to-goal baseline (which starts on course)."""

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.zeros(obs.shape[0])


class FlyToGoal(Policy):
    """Turn onto the goal bearing: a_lat = V Δψ / tau, clipped to the aircraft's limit.

    Args:
        tau: time constant (s) of the heading loop; the heading error decays as exp(-t / tau)
            where the limit is not reached.
    """

    def __init__(self, tau: float = 0.5) -> None:
        if tau <= 0:
            raise ValueError(f"FlyToGoal: tau must be positive, got {tau}")
        self.tau = tau

    def bind(self, aircraft: AircraftSpec, scenario: Scenario) -> None:
        if aircraft.goal is None:
            raise ValueError(f"FlyToGoal needs a goal; aircraft {aircraft.name!r} has none")
        super().bind(aircraft, scenario)

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        assert self.aircraft is not None, "FlyToGoal.act called before bind()"
        err = (np.asarray(info["phi_goal"]) - np.asarray(info["psi"]) + 180.0) % 360.0 - 180.0
        a_lat = self.aircraft.speed * np.radians(err) / max(self.tau, self.dt)
        return np.clip(a_lat / self.aircraft.a_lat_max, -1.0, 1.0)


#: Short names a scenario may use for ``control``.
POLICIES: dict[str, type[Policy]] = {"straight": StraightFlight, "fly_to_goal": FlyToGoal}


def policy_class(name: str) -> type[Policy]:
    """The class named by a short name or an import path ``module:Class``."""
    if name in POLICIES:
        return POLICIES[name]
    if ":" in name:
        module_name, _, cls_name = name.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ValueError(
                f"policy {name!r}: cannot import module {module_name!r} ({exc})"
            ) from exc
        cls = getattr(module, cls_name, None)
        if cls is None:
            raise ValueError(f"policy {name!r}: module {module_name!r} has no {cls_name!r}")
        if not (isinstance(cls, type) and issubclass(cls, Policy)):
            raise ValueError(f"policy {name!r} is not a subclass of acas_marl.sim.policies.Policy")
        return cls
    raise ValueError(
        f"unknown policy {name!r}: use one of {sorted(POLICIES)} or an import path 'module:Class'"
    )


def make_policy(name: str, aircraft: AircraftSpec, scenario: Scenario) -> Policy:
    """Instantiate and bind the policy ``name`` for ``aircraft``."""
    policy = policy_class(name)()
    policy.bind(aircraft, scenario)
    return policy


def single_learner_policies(
    scenario: Scenario, agent: str | None, what: str
) -> tuple[str, dict[str, Policy]]:
    """Pick the one learning aircraft and the policies that fly every other aircraft.

    ``agent`` defaults to the scenario's only learning aircraft; other learning aircraft fly
    straight (the paper's baseline), scripted ones their scenario policy. ``what`` names the
    caller in the error raised when the choice is ambiguous or unknown.

    Returns:
        (the learning aircraft's name, ``{other aircraft: Policy}``).
    """

    sc = scenario
    learners = sc.learning_agents
    if agent is None:
        if len(learners) != 1:
            raise UserError(
                f"scenario {sc.name!r} has {len(learners)} learning aircraft {learners}; "
                f"{what} needs exactly one, or agent=NAME to pick one"
            )
        agent = learners[0]
    elif agent not in sc.agents:
        raise UserError(
            f"agent {agent!r} is not an aircraft of scenario {sc.name!r}; it has {sc.agents}"
        )
    policies = scenario_policies(sc)
    policies.pop(agent, None)
    for name in learners:
        if name != agent:
            policies[name] = make_policy("straight", sc.aircraft[sc.index(name)], sc)
    return agent, policies


def scenario_policies(scenario: Scenario) -> dict[str, Policy]:
    """The scripted policy of every aircraft whose control is not ``learn``."""
    return {
        ac.name: make_policy(ac.control, ac, scenario)
        for ac in scenario.aircraft
        if ac.control != "learn"
    }
