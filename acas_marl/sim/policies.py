"""Scripted policies: small classes from a batch of observations to a batch of actions.

One interface serves the single-encounter env (batch of 1) and the batched engine (batch of
thousands): :meth:`Policy.act` takes the aircraft's observations, shape (B, obs_dim), and its raw
outputs (``acas_marl.sim.core.OUTPUT_FIELDS`` -> arrays of shape (B,), SI units, angles in degrees),
and returns actions of shape (B,) in [-1, 1] (the fraction of the lateral-acceleration limit).

Write a new one by subclassing :class:`Policy`. A scenario's ``control`` names it by:

- a short name of :data:`POLICIES` (acas_marl's own: ``straight``, ``fly_to_goal``,
  ``turns``) or of
  :data:`AVOIDERS` (the scripted avoiders ``mvp``, ``vo``, ``mdp``: docs/baselines.md);
- the name of an entry point in the group ``acas_marl.policies`` of a package you installed
  (``[project.entry-points."acas_marl.policies"] my_avoider = "my_pkg.avoid:MyAvoider"``),
  loaded only when a scenario names it;
- an import path ``module:Class``, which imports ``module`` and so runs its code: only with
  explicit trust (``load_scenario(path, trust=True)``, or ``ACAS_MARL_TRUST_CODE=1`` in the
  environment, which the CLI honours), or when ``module`` is already imported in this process
  (nothing new runs then). Otherwise :func:`policy_class` raises :class:`UntrustedCodeError`.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import os
import sys
from collections.abc import Mapping
from importlib import metadata
from typing import Any

import numpy as np

from acas_marl.errors import ScenarioError, UserError
from acas_marl.sim.scenario import AircraftSpec, Scenario, Uniform

#: Entry-point group of the scripted policies that installed packages provide.
ENTRY_POINT_GROUP = "acas_marl.policies"
#: ``ACAS_MARL_TRUST_CODE=1`` trusts ``module:Class`` controls where no ``trust`` is passed.
TRUST_ENV = "ACAS_MARL_TRUST_CODE"


class UntrustedCodeError(ScenarioError):
    """A ``module:Class`` control would import a module, and code was not trusted."""


class Policy:
    """Base class of scripted policies.

    Subclasses override :meth:`act`; :meth:`bind` receives the aircraft the policy flies (its
    speed and limits) once, before the first episode.
    """

    aircraft: AircraftSpec | None = None
    dt: float = 0.01
    #: Whether :meth:`act` reads its ``info`` argument (False lets the batched engine skip
    #: building it for the last, partly finished batch).
    uses_info: bool = True
    #: Whether :meth:`act` may be given the whole batch in the batched engine's last, partly
    #: finished batch, finished rows included, although it reads its ``info`` (each row's
    #: action depends on that row alone, finished rows are cheap): no subset then.
    whole_batch: bool = False
    #: Whether :meth:`act` reads the values of its ``obs`` argument (False lets the batched
    #: engine's core skip writing this aircraft's observation: ``obs`` keeps its shape and
    #: holds zeros). True unless a subclass says otherwise, so a user's policy is safe.
    uses_obs: bool = True

    def bind(self, aircraft: AircraftSpec, scenario: Scenario) -> None:
        self.aircraft = aircraft
        self.dt = scenario.dt

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        raise NotImplementedError


class StraightFlight(Policy):
    """a_lat = 0: the paper's traffic, and its fly-to-goal baseline (which starts on course)."""

    uses_info = False
    uses_obs = False  # only its batch size

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.zeros(obs.shape[0])


class FlyToGoal(Policy):
    """Turn onto the goal bearing: a_lat = V Δψ / tau, clipped to the aircraft's limit.

    Args:
        tau: time constant (s) of the heading loop; the heading error decays as exp(-t / tau)
            where the limit is not reached.
    """

    uses_obs = False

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
        a_lat = self.aircraft.speed_max * np.radians(err) / max(self.tau, self.dt)
        return np.clip(a_lat / self.aircraft.a_lat_max, -1.0, 1.0)


class Turns(Policy):
    """A bounded manoeuvre (``control: turns``): the aircraft's ``turns`` turn rates, each
    flown for its interval (a_lat = V omega, |omega| <= ``max_rate``, within the aircraft's
    limit). The rates come with the encounter (``info["turn_rates"]``, drawn from the
    encounter's seeded generator or fixed in the file: docs/scenarios.md, "Manoeuvres")."""

    uses_obs = False

    def bind(self, aircraft: AircraftSpec, scenario: Scenario) -> None:
        check_turns(aircraft, scenario)
        assert aircraft.turns is not None
        self.last = aircraft.turns.segments(scenario.t_episode) - 1
        super().bind(aircraft, scenario)

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        ac = self.aircraft
        assert ac is not None and ac.turns is not None, "Turns.act called before bind()"
        rates = np.asarray(info["turn_rates"])
        t = np.asarray(info["t"])
        k = np.clip(np.floor(t / ac.turns.interval + 1e-9).astype(np.int64), 0, self.last)
        omega = np.radians(rates[np.arange(rates.shape[0]), k])
        return np.clip(ac.speed_fixed * omega / ac.a_lat_max, -1.0, 1.0)


#: Most intervals of one manoeuvre (columns of an encounter row).
MAX_TURN_SEGMENTS = 1000


def check_turns(aircraft: AircraftSpec, scenario: Scenario) -> None:
    """Raise ``ValueError`` (one line) unless ``aircraft``'s ``turns`` manoeuvre can be flown:
    a fixed speed, ``0 < max_rate`` within the aircraft's turn limit a_lat_max / V, ``dt <=
    interval``, at most :data:`MAX_TURN_SEGMENTS` intervals, and fixed ``rates`` (if any) one
    per interval with ``|rate| <= max_rate``."""
    tr, name = aircraft.turns, aircraft.name
    if tr is None:
        raise ValueError(f"aircraft {name!r}: control 'turns' needs a turns mapping "
                         "(max_rate, interval)")
    if isinstance(aircraft.speed, Uniform):
        raise ValueError(f"aircraft {name!r}: turns needs a fixed speed, found a speed range")
    limit = math.degrees(aircraft.a_lat_max / float(aircraft.speed))
    if not (math.isfinite(tr.max_rate) and 0 < tr.max_rate <= limit * (1 + 1e-12)):
        raise ValueError(f"aircraft {name!r}: turns.max_rate must lie in (0, {limit:.6g}] deg/s "
                         f"(a_lat_max / speed), found {tr.max_rate!r}")
    if not (math.isfinite(tr.interval) and tr.interval >= scenario.dt):
        raise ValueError(f"aircraft {name!r}: turns.interval must be a number of seconds >= dt "
                         f"({scenario.dt:g} s), found {tr.interval!r}")
    n = tr.segments(scenario.t_episode)
    if n > MAX_TURN_SEGMENTS:
        raise ValueError(f"aircraft {name!r}: turns.interval {tr.interval:g} s gives {n} "
                         f"intervals in {scenario.t_episode:g} s; at most {MAX_TURN_SEGMENTS}")
    if tr.rates is not None:
        if len(tr.rates) != n:
            raise ValueError(f"aircraft {name!r}: turns.rates must hold {n} rates (one per "
                             f"{tr.interval:g} s of the {scenario.t_episode:g} s episode), "
                             f"found {len(tr.rates)}")
        bad = [r for r in tr.rates if not (math.isfinite(r) and abs(r) <= tr.max_rate)]
        if bad:
            raise ValueError(f"aircraft {name!r}: turns.rates must lie in [-max_rate, max_rate] "
                             f"= [{-tr.max_rate:g}, {tr.max_rate:g}] deg/s, found {bad[0]!r}")


#: Short names a scenario may use for ``control``.
POLICIES: dict[str, type[Policy]] = {"straight": StraightFlight, "fly_to_goal": FlyToGoal,
                                     "turns": Turns}
#: acas_marl's scripted avoiders (docs/baselines.md), short name -> ``module:Class``. They
#: subclass :class:`Policy`, so this module cannot import them; :func:`policy_class` imports
#: one (acas_marl's own code, no trust needed) when a scenario names it.
AVOIDERS: dict[str, str] = {
    "mvp": "acas_marl.sim.avoiders.mvp:MVP",
    "vo": "acas_marl.sim.avoiders.vo:VO",
    "mdp": "acas_marl.sim.avoiders.mdp:MDP",
}


def code_trusted(trust: bool | None = None) -> bool:
    """``trust``, or where it is None whether ``ACAS_MARL_TRUST_CODE=1`` is set."""
    return os.environ.get(TRUST_ENV, "") == "1" if trust is None else bool(trust)


def installed_policies() -> dict[str, metadata.EntryPoint]:
    """Entry points of the group ``acas_marl.policies``, by name (none of them loaded)."""
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def _checked(name: str, cls: object) -> type[Policy]:
    if not (isinstance(cls, type) and issubclass(cls, Policy)):
        raise ValueError(f"policy {name!r} is not a subclass of acas_marl.sim.policies.Policy")
    return cls


def _findable(module_name: str) -> bool:
    """Whether ``module_name`` may exist; True where telling would import a parent package."""
    parent = module_name.rpartition(".")[0]
    if parent and parent not in sys.modules:
        return True  # find_spec would import the parent: let trust decide first
    try:
        return importlib.util.find_spec(module_name) is not None
    except (ImportError, ValueError):
        return False


def policy_class(name: str, trust: bool | None = None) -> type[Policy]:
    """The class a ``control`` names: a short name of :data:`POLICIES`, an installed entry
    point of the group ``acas_marl.policies``, or an import path ``module:Class``.

    ``module:Class`` imports ``module`` (running its top-level code) only when code is trusted
    (``trust=True``; with ``trust=None``, ``ACAS_MARL_TRUST_CODE=1``); a module already imported
    in this process is used as it is, which runs nothing.

    Raises:
        UntrustedCodeError: ``module:Class`` of a module not imported yet, without trust.
        ValueError: an unknown name, a missing module or class, or not a :class:`Policy`.
    """
    if name in POLICIES:
        return POLICIES[name]
    if name in AVOIDERS:
        module_name, _, cls_name = AVOIDERS[name].partition(":")
        return _checked(name, getattr(importlib.import_module(module_name), cls_name))
    if ":" in name:
        module_name, _, cls_name = name.partition(":")
        module = sys.modules.get(module_name)
        if module is None:
            if not _findable(module_name):  # finding a module runs none of its code
                raise ValueError(
                    f"policy {name!r}: cannot import module {module_name!r} (No module named "
                    f"{module_name!r})"
                )
            if not code_trusted(trust):
                raise UntrustedCodeError(
                    f"control {name!r} would import the Python module {module_name!r}, which "
                    "runs its code; a scenario may do that only when you trust it: pass "
                    f"trust=True (load_scenario(path, trust=True)) or set {TRUST_ENV}=1, or "
                    f"install the policy as an entry point of the group {ENTRY_POINT_GROUP!r}"
                )
            try:
                module = importlib.import_module(module_name)
            except ImportError as exc:
                raise ValueError(
                    f"policy {name!r}: cannot import module {module_name!r} ({exc})"
                ) from exc
            except Exception as exc:  # a bad name, or the trusted module's own code failed
                raise ValueError(
                    f"policy {name!r}: importing module {module_name!r} failed "
                    f"({type(exc).__name__}: {exc})"
                ) from None
        cls = vars(module).get(cls_name)  # no module __getattr__: nothing runs
        if cls is None:
            raise ValueError(f"policy {name!r}: module {module_name!r} has no {cls_name!r}")
        return _checked(name, cls)
    installed = installed_policies()
    if name in installed:
        try:
            cls = installed[name].load()
        except Exception as exc:  # the installed package's own code failed
            raise ValueError(
                f"policy {name!r}: cannot load entry point {installed[name].value!r} of the "
                f"group {ENTRY_POINT_GROUP!r} ({type(exc).__name__}: {exc})"
            ) from None
        return _checked(name, cls)
    raise ValueError(
        f"unknown policy {name!r}: use one of {sorted([*POLICIES, *AVOIDERS, *installed])} or "
        "an import path 'module:Class'"
    )


def make_policy(name: str, aircraft: AircraftSpec, scenario: Scenario,
                **params: Any) -> Policy:
    """Instantiate the policy ``name`` with the constructor arguments ``params`` (e.g. an
    avoider's ``period``) and bind it for ``aircraft``."""
    policy = policy_class(name)(**params)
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
