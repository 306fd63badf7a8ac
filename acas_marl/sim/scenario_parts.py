"""The parts of a scenario: values and their draws, start states, goals, aircraft, the traffic
count, reward and observation settings, the airspace.

:mod:`acas_marl.sim.scenario` puts them together in a :class:`~acas_marl.sim.scenario.Scenario`
and exports every one of them (import them from there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from acas_marl.sim import limits as lim

#: Standard gravity (m/s^2), used to express the paper's 4 g lateral-acceleration limit.
G0 = lim.G0

HeadingEncoding = Literal["paper", "sincos", "ego"]
IntruderFeatures = Literal["paper", "relative"]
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


def value_range(value: Value) -> tuple[float, float]:
    """``(low, high)`` of a value: its two ends, or the fixed value twice."""
    return (value.low, value.high) if isinstance(value, Uniform) else (float(value), float(value))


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
class RelativeStart:
    """A start placed by the encounter it makes with an earlier aircraft, ``reference``.

    The reference aircraft's nominal track is the straight line from its drawn start along its
    drawn heading. This aircraft flies heading ``psi_ref + approach_angle`` (180 deg: head-on,
    90 deg: crossing from the reference's right to its left, 0 deg: same heading) and starts where
    the straight-line motion of both brings it to its closest point of approach with the
    reference after ``t_cpa`` seconds, at the signed miss distance ``d_cpa`` (m; the sign of
    eq. 14 as computed by :func:`acas_marl.sim.physics.relative_geometry` from the reference's side:
    positive when this aircraft passes on the left of the reference's relative track).

    A draw that puts the aircraft outside the airspace, or within the sum of the collision
    radii of an aircraft placed before it, is redrawn (``t_cpa``, ``d_cpa``, ``approach_angle``
    again, up to ``MAX_TRIES`` times), so the encounters are those of the ranges that fit.
    """

    reference: str
    t_cpa: Value
    d_cpa: Value
    approach_angle: Value

    #: Draws of one relative start before :meth:`Scenario.sample_encounter` gives up.
    MAX_TRIES = 1000


StartOption = StartState | RelativeStart


@dataclass(frozen=True)
class StartChoice:
    """One of several start states, chosen with ``weights`` (equal when omitted)."""

    options: tuple[StartOption, ...]
    weights: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Goal:
    """A waypoint: reached when the aircraft is closer than ``radius`` (m) to ``(x, y)``."""

    x: float
    y: float
    radius: float = 28.8


@dataclass(frozen=True)
class Turns:
    """A bounded manoeuvre for a scripted aircraft (``control: turns``): piecewise-constant turn
    rates (deg/s, positive counter-clockwise), one per ``interval`` seconds from the start.

    Without ``rates`` each encounter draws its own, ``U(-max_rate, max_rate)`` per interval, from
    the encounter's generator (after every start, so the starts are those of the same scenario
    without the manoeuvre); with ``rates`` (one per interval, each ``|rate| <= max_rate``)
    every encounter flies those, which is how a found manoeuvre is written to replay.
    """

    max_rate: float
    interval: float
    rates: tuple[float, ...] | None = None

    def segments(self, t_episode: float) -> int:
        """Intervals an episode of ``t_episode`` seconds starts: ceil(t_episode / interval)."""
        return max(1, math.ceil(t_episode / self.interval - 1e-9))

    def draw(self, t_episode: float, rng: np.random.Generator) -> np.ndarray:
        """The turn rates of one encounter (deg/s), shape (segments,)."""
        if self.rates is not None:
            return np.asarray(self.rates, dtype=float)
        return rng.uniform(-self.max_rate, self.max_rate, self.segments(t_episode))


@dataclass(frozen=True)
class AircraftSpec:
    """One aircraft.

    Attributes:
        name: agent id in the PettingZoo env (``ownship``, ``traffic_0``, ...).
        control: ``"learn"`` for an aircraft a learner controls, else a scripted policy given
            by short name (``straight``, ``fly_to_goal``) or import path ``module:Class``.
        speed: constant airspeed V (m/s), or a range it is drawn from once per encounter.
        a_lat_max: lateral-acceleration limit (m/s^2); the action in [-1, 1] scales to it.
        r_collision: collision radius (m); two aircraft collide when closer than the sum.
        start: start state, a start relative to an earlier aircraft's track, or a choice
            among them.
        goal: waypoint, or ``None`` for an aircraft that only flies (the paper's traffic).
        turns: the manoeuvre of an aircraft with ``control: turns`` (:class:`Turns`), else
            ``None``.
    """

    name: str
    control: str
    start: StartState | RelativeStart | StartChoice
    speed: Value = 40.0
    a_lat_max: float = 4.0 * G0
    r_collision: float = 9.6
    goal: Goal | None = None
    turns: Turns | None = None

    @property
    def speed_max(self) -> float:
        """The highest speed this aircraft can fly (its speed, or the top of its range)."""
        return value_range(self.speed)[1]

    @property
    def speed_min(self) -> float:
        """The lowest speed this aircraft can fly."""
        return value_range(self.speed)[0]

    @property
    def speed_fixed(self) -> float:
        """The speed of an aircraft whose speed is not drawn.

        Raises:
            ValueError: the speed is drawn per encounter (read the core's state instead).
        """
        if isinstance(self.speed, Uniform):
            raise ValueError(
                f"aircraft {self.name!r}: speed is drawn per encounter "
                f"(uniform [{self.speed.low:g}, {self.speed.high:g}] m/s); this needs a fixed speed"
            )
        return float(self.speed)


@dataclass(frozen=True)
class TrafficCount:
    """How many of the scenario's other aircraft fly in an encounter.

    ``counts[k]`` is drawn with probability ``weights[k]`` (equal when omitted); with count n the
    first n aircraft that are not learning (in the order of the file) fly and the others sit the
    encounter out: they never move, are never observed and never collide.
    """

    counts: tuple[int, ...]
    weights: tuple[float, ...] | None = None


@dataclass(frozen=True)
class RewardParams:
    """Eqs. 23-30, as intended (docs/model.md#reading-the-paper). Exponents: eqs. 27-30."""

    r_goal: float = 1000.0
    r_collision: float = -1000.0
    #: Terminal reward when an aircraft with a goal runs out of time (not in the paper: 0).
    r_timeout: float = 0.0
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
            ``"sincos"`` (sin and cos of both angles: continuous) or ``"ego"`` (no heading,
            and the goal's bearing from the aircraft's nose as its sin and cos: the same
            features for every direction of flight, for one policy shared by aircraft that
            fly in different directions).
        n_intruders: K, the number of intruder triples (d_sep, d_cpa, v_closing) observed,
            ordered by threat and padded.
        intruder_features: ``"paper"`` (each intruder's d_sep, d_cpa and v_closing: how
            close it passes and on which side, not where it is) or ``"relative"`` (those, then
            where it is and where it goes: sin and cos of its bearing from the aircraft's nose
            and of its heading relative to the aircraft's, and its speed).
        speed_scale: V_max of the normalisers (m/s); ``None``: the scenario's fastest
            aircraft. Fixing it lets one policy see the same features in scenarios with other
            speeds.
        length_scale: D of the normalisers (m); ``None``: the airspace diagonal. Fixing it
            lets one policy see the same features in another airspace.
    """

    normalise: bool = True
    heading_encoding: HeadingEncoding = "paper"
    n_intruders: int = 1
    speed_scale: float | None = None
    length_scale: float | None = None
    intruder_features: IntruderFeatures = "paper"


@dataclass(frozen=True)
class Airspace:
    """The rectangle ``[0, width] x [0, height]`` (m). Aircraft may leave it; starts and goals
    must lie inside it."""

    width: float = 320.0
    height: float = 200.0

    @property
    def diagonal(self) -> float:
        return math.hypot(self.width, self.height)
