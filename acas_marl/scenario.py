"""Scenarios: the airspace, the aircraft, what each one tries to do, and how encounters are drawn.

A :class:`Scenario` is a frozen, typed description of an experiment. It holds no state and no
random generator: :meth:`Scenario.sample_encounter` draws one encounter from the generator it is
handed, so an encounter is a pure function of (scenario, seed).

Units are SI throughout (metres, seconds, m/s, m/s^2); angles are degrees counter-clockwise from
+x (East), as in NOTES.md. The built-in :func:`paper` scenario is Table 1 of the paper with the
geometry of NOTES.md; ``scenarios/paper.yaml`` describes the same scenario as a file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

#: Standard gravity (m/s^2), used to express the paper's 4 g lateral-acceleration limit.
G0 = 9.80665

HeadingEncoding = Literal["paper", "sincos"]
RewardMode = Literal["independent", "shared"]


@dataclass(frozen=True)
class Uniform:
    """A value drawn uniformly from ``[low, high]``."""

    low: float
    high: float

    def sample(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))


Value = float | Uniform


def _draw(value: Value, rng: np.random.Generator) -> float:
    return value.sample(rng) if isinstance(value, Uniform) else float(value)


@dataclass(frozen=True)
class StartState:
    """An aircraft's initial position (m) and heading (deg), each fixed or a distribution.

    With ``psi_relative_to_goal`` the heading is an offset from the bearing of the aircraft's
    goal seen from its start position (the paper's ownship: ``psi = phi_goal + U(-3, 3)``).
    """

    x: Value
    y: Value
    psi: Value
    psi_relative_to_goal: bool = False


@dataclass(frozen=True)
class StartChoice:
    """One of several start states, chosen with ``weights`` (equal when omitted)."""

    options: tuple[StartState, ...]
    weights: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Goal:
    """A waypoint: reached when the aircraft is closer than ``radius`` (m) to ``(x, y)``."""

    x: float
    y: float
    radius: float = 28.8


@dataclass(frozen=True)
class AircraftSpec:
    """One aircraft.

    Attributes:
        name: agent id in the PettingZoo env (``ownship``, ``traffic_0``, ...).
        control: ``"learn"`` for an aircraft a learner controls, else a scripted policy given
            by short name (``straight``, ``fly_to_goal``) or import path ``module:Class``.
        speed: constant airspeed V (m/s).
        a_lat_max: lateral-acceleration limit (m/s^2); the action in [-1, 1] scales to it.
        r_collision: collision radius (m); two aircraft collide when closer than the sum.
        start: start state, or a choice among start states.
        goal: waypoint, or ``None`` for an aircraft that only flies (the paper's traffic).
    """

    name: str
    control: str
    start: StartState | StartChoice
    speed: float = 40.0
    a_lat_max: float = 4.0 * G0
    r_collision: float = 9.6
    goal: Goal | None = None


@dataclass(frozen=True)
class RewardParams:
    """Eqs. 23-30, as intended (NOTES.md). Exponents are those of eqs. 27-30."""

    r_goal: float = 1000.0
    r_collision: float = -1000.0
    d_safe_factor: float = 4.0
    k_phi_goal: float = 4.0
    k_d_cpa: float = 4.0
    k_d_dev: float = 0.5
    k_d_goal: float = 4.0
    #: D_devmax in metres; ``None`` means d_goal(0) / 2 of each episode (the paper).
    d_devmax: float | None = None
    time_discount: bool = True


@dataclass(frozen=True)
class ObservationParams:
    """What an aircraft observes (eq. 21 and its extensions).

    Attributes:
        normalise: scale features as the authors did (see the env docstring); raw SI otherwise.
        heading_encoding: ``"paper"`` (psi/360 and phi_goal/360, which jump at 0/360 deg) or
            ``"sincos"`` (sin and cos of both angles: continuous).
        n_intruders: K, the number of intruder triples (d_sep, d_cpa, v_closing) observed,
            ordered by threat and padded.
    """

    normalise: bool = True
    heading_encoding: HeadingEncoding = "paper"
    n_intruders: int = 1


@dataclass(frozen=True)
class Airspace:
    """The rectangle ``[0, width] x [0, height]`` (m). Aircraft may leave it; starts and goals
    must lie inside it."""

    width: float = 320.0
    height: float = 200.0

    @property
    def diagonal(self) -> float:
        return math.hypot(self.width, self.height)


@dataclass(frozen=True)
class Scenario:
    """A complete experiment: airspace, time, aircraft, reward and observation settings."""

    name: str
    aircraft: tuple[AircraftSpec, ...]
    airspace: Airspace = field(default_factory=Airspace)
    dt: float = 0.01
    t_episode: float = 10.0
    reward: RewardParams = field(default_factory=RewardParams)
    observation: ObservationParams = field(default_factory=ObservationParams)
    reward_mode: RewardMode = "independent"
    description: str = ""

    @property
    def agents(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.aircraft)

    @property
    def max_steps(self) -> int:
        """Steps in an episode: T_episode / dt, rounded to the nearest integer."""
        return max(1, round(self.t_episode / self.dt))

    @property
    def learning_agents(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.aircraft if a.control == "learn")

    def index(self, name: str) -> int:
        for i, a in enumerate(self.aircraft):
            if a.name == name:
                return i
        raise KeyError(f"scenario {self.name!r} has no aircraft {name!r}; it has {self.agents}")

    def with_overrides(self, **overrides: Any) -> Scenario:
        """Return a copy with top-level fields replaced (``dt``, ``t_episode``, ...).

        ``max_cycles=N`` (PettingZoo's convention) sets ``t_episode = N * dt``.
        """
        overrides = dict(overrides)
        if "max_cycles" in overrides:
            n = overrides.pop("max_cycles")
            if not isinstance(n, int) or isinstance(n, bool) or n < 1:
                raise ValueError(f"max_cycles must be a positive integer, got {n!r}")
            dt = float(overrides.get("dt", self.dt))
            overrides["t_episode"] = n * dt
        known = {f for f in self.__dataclass_fields__}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise TypeError(
                f"unknown scenario override(s) {unknown}; valid ones are {sorted(known)}"
            )
        for key in ("dt", "t_episode"):
            if key in overrides:
                v = overrides[key]
                if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                    raise ValueError(f"{key} must be a positive number, got {v!r}")
                overrides[key] = float(v)
        return replace(self, **overrides)

    def sample_encounter(self, rng: np.random.Generator) -> np.ndarray:
        """Draw initial states, shape ``(n_aircraft, 3)``: x (m), y (m), psi (deg in [0, 360)).

        Draw order is fixed: aircraft in order; for each, the choice index (if a choice), then
        x, y, psi (fixed values draw nothing). Changing it changes every encounter, so it is part
        of the environment's version.
        """
        out = np.empty((len(self.aircraft), 3))
        for i, ac in enumerate(self.aircraft):
            start = ac.start
            if isinstance(start, StartChoice):
                n = len(start.options)
                if start.weights is None:
                    k = int(rng.integers(n))
                else:
                    w = np.asarray(start.weights, dtype=float)
                    k = int(rng.choice(n, p=w / w.sum()))
                start = start.options[k]
            x = _draw(start.x, rng)
            y = _draw(start.y, rng)
            psi = _draw(start.psi, rng)
            if start.psi_relative_to_goal:
                if ac.goal is None:
                    raise ValueError(
                        f"aircraft {ac.name!r}: psi_relative_to_goal needs a goal"
                    )
                psi += math.degrees(math.atan2(ac.goal.y - y, ac.goal.x - x))
            out[i] = (x, y, psi % 360.0)
        return out


def paper() -> Scenario:
    """The paper's scenario: Table 1 with the geometry of NOTES.md (the built-in default)."""
    ownship = AircraftSpec(
        name="ownship",
        control="learn",
        start=StartState(x=9.6, y=100.0, psi=Uniform(-3.0, 3.0), psi_relative_to_goal=True),
        goal=Goal(x=291.2, y=100.0, radius=28.8),
    )
    traffic = AircraftSpec(
        name="traffic_0",
        control="straight",
        start=StartChoice(
            options=(
                StartState(x=310.4, y=190.4, psi=Uniform(185.0, 245.0)),  # North-East corner
                StartState(x=310.4, y=9.6, psi=Uniform(115.0, 175.0)),  # South-East corner
            )
        ),
    )
    return Scenario(
        name="paper",
        aircraft=(ownship, traffic),
        description="Table 1 of the paper with the geometry of NOTES.md.",
    )


BUILTIN: dict[str, Any] = {"paper": paper}


def resolve_scenario(scenario: Scenario | str | None) -> Scenario:
    """A :class:`Scenario` from an object, a built-in or shipped name, or a YAML path."""
    if scenario is None:
        return paper()
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str):
        from acas_marl.scenario_io import load_scenario

        return load_scenario(scenario)
    raise TypeError(f"scenario must be a Scenario, a name or a path, got {type(scenario).__name__}")
