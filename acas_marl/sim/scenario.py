"""Scenarios: the airspace, the aircraft, what each one tries to do, and how encounters are drawn.

A :class:`Scenario` is a frozen, typed description of an experiment. It holds no state and no
random generator: :meth:`Scenario.sample_encounter` draws one encounter from the generator it is
handed, so an encounter is a pure function of (scenario, seed).

Units are SI throughout (metres, seconds, m/s, m/s^2); angles are degrees counter-clockwise from
+x (East), x East and y North (docs/model.md#reading-the-paper). The built-in
:func:`paper` scenario is Table 1 of the paper with the geometry of that section;
``scenarios/paper.yaml`` describes the same scenario as a file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal, NoReturn, get_args

import numpy as np

from acas_marl.errors import ScenarioError
from acas_marl.sim import limits as lim
from acas_marl.sim.authors_code import AuthorsCode
from acas_marl.sim.limits import Fail, check_flag, check_number, check_type, is_int, show
from acas_marl.sim.physics import norm

#: Standard gravity (m/s^2), used to express the paper's 4 g lateral-acceleration limit.
G0 = lim.G0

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
class AircraftSpec:
    """One aircraft.

    Attributes:
        name: agent id in the PettingZoo env (``ownship``, ``traffic_0``, ...).
        control: ``"learn"`` for an aircraft a learner controls, else a scripted policy given
            by short name (``straight``, ``fly_to_goal``) or import path ``module:Class``.
        speed: constant airspeed V (m/s).
        a_lat_max: lateral-acceleration limit (m/s^2); the action in [-1, 1] scales to it.
        r_collision: collision radius (m); two aircraft collide when closer than the sum.
        start: start state, a start relative to an earlier aircraft's track, or a choice
            among them.
        goal: waypoint, or ``None`` for an aircraft that only flies (the paper's traffic).
    """

    name: str
    control: str
    start: StartState | RelativeStart | StartChoice
    speed: float = 40.0
    a_lat_max: float = 4.0 * G0
    r_collision: float = 9.6
    goal: Goal | None = None


@dataclass(frozen=True)
class RewardParams:
    """Eqs. 23-30, as intended (docs/model.md#reading-the-paper). Exponents: eqs. 27-30."""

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
    authors_code: AuthorsCode = field(default_factory=AuthorsCode)  # docs/scenarios.md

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

        ``max_cycles=N`` (PettingZoo's convention) sets ``t_episode = N * dt``. ``observation``,
        ``reward``, ``airspace`` and ``authors_code`` may be mappings of some of their fields
        (``observation={"n_intruders": 2}``). The result is checked against the limits every
        scenario meets (:func:`check_limits`); :func:`~acas_marl.sim.scenario_io.resolve_scenario`
        adds the checks that involve the whole scenario (starts inside the airspace, controls).

        Raises:
            ScenarioError: a bad value (one line naming the field and what is expected).
            UnknownOverrideError: a name that is not a scenario field (also a ``TypeError``).
        """
        overrides = dict(overrides)
        shown = ", ".join(f"{k}={show(v)}" for k, v in overrides.items())
        where = f"scenario {self.name!r} with overrides ({shown})"
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known - {"max_cycles"})
        if unknown:
            raise UnknownOverrideError(
                f"unknown scenario override(s) {unknown}; valid ones are {sorted(known)} "
                "and max_cycles"
            )
        for key in ("dt", "t_episode"):
            if key in overrides:
                v = overrides[key]
                if not (lim.is_number(v) and lim.finite(v) and v > 0):
                    raise ScenarioError(f"{where}: {key} must be a positive number, got {show(v)}")
                overrides[key] = float(v)
        if "max_cycles" in overrides:
            n = overrides.pop("max_cycles")
            if not is_int(n) or n < 1 or n > lim.MAX_STEPS:
                raise ScenarioError(
                    f"{where}: max_cycles must be a positive integer <= {lim.MAX_STEPS}, "
                    f"got {show(n)}"
                )
            overrides["t_episode"] = int(n) * overrides.get("dt", self.dt)
        for key, cls in (("observation", ObservationParams), ("reward", RewardParams),
                         ("airspace", Airspace), ("authors_code", AuthorsCode)):
            value = overrides.get(key)
            if isinstance(value, Mapping):
                names = {f.name for f in fields(cls)}
                bad = sorted(show(k) for k in value if k not in names)
                if bad:
                    raise ScenarioError(
                        f"{where}: {key}: unknown field(s) {bad}; valid: {sorted(names)}"
                    )
                overrides[key] = replace(getattr(self, key), **value)
        if isinstance(overrides.get("aircraft"), list):
            overrides["aircraft"] = tuple(overrides["aircraft"])
        sc = replace(self, **overrides)

        def fail(path: str, message: str) -> NoReturn:
            raise ScenarioError(f"{where}: {path}: {message}")

        check_limits(sc, fail)
        return sc

    def sample_encounter(self, rng: np.random.Generator) -> np.ndarray:
        """Draw initial states, shape ``(n_aircraft, 3)``: x (m), y (m), psi (deg in [0, 360)).

        Draw order is fixed: aircraft in order; for each, the choice index (if a choice), then
        x, y, psi (fixed values draw nothing), or for a :class:`RelativeStart` t_cpa, d_cpa,
        approach_angle (repeated while a draw is rejected). Changing it changes every encounter,
        so it is part of the environment's version.

        Raises:
            ValueError: a :class:`RelativeStart` found no acceptable start in
                ``RelativeStart.MAX_TRIES`` draws, or names an aircraft that is not before it.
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
            if isinstance(start, RelativeStart):
                out[i] = self._relative_start(i, start, out, rng)
                continue
            x = _draw(start.x, rng)
            y = _draw(start.y, rng)
            psi = _draw(start.psi, rng)
            if start.psi_relative_to_goal:
                if ac.goal is None:
                    raise ValueError(f"aircraft {ac.name!r}: psi_relative_to_goal needs a goal")
                psi += math.degrees(math.atan2(ac.goal.y - y, ac.goal.x - x))
            out[i] = (x, y, psi % 360.0)
        return out

    def _relative_start(
        self, i: int, start: RelativeStart, placed: np.ndarray, rng: np.random.Generator
    ) -> tuple[float, float, float]:
        ac = self.aircraft[i]
        j = self.index(start.reference)
        if j >= i:
            raise ValueError(
                f"aircraft {ac.name!r}: relative_to {start.reference!r} must name an aircraft "
                "listed before it"
            )
        xr, yr, psir = (float(v) for v in placed[j])
        vr = self.aircraft[j].speed
        vrx, vry = vr * math.cos(math.radians(psir)), vr * math.sin(math.radians(psir))
        w, h = self.airspace.width, self.airspace.height
        for _ in range(RelativeStart.MAX_TRIES):
            t_cpa = _draw(start.t_cpa, rng)
            d_cpa = _draw(start.d_cpa, rng)
            psi = (psir + _draw(start.approach_angle, rng)) % 360.0
            vx, vy = ac.speed * math.cos(math.radians(psi)), ac.speed * math.sin(math.radians(psi))
            ux, uy = vrx - vx, vry - vy  # reference's velocity relative to this aircraft
            v_rel = norm(ux, uy)
            if v_rel < 1e-9:
                continue
            ux, uy = ux / v_rel, uy / v_rel
            # at the CPA, p - p_ref is d_cpa times the left normal of the relative velocity
            x = xr + d_cpa * -uy + (vrx - vx) * t_cpa
            y = yr + d_cpa * ux + (vry - vy) * t_cpa
            if not (0.0 <= x <= w and 0.0 <= y <= h):
                continue
            if any(
                norm(x - float(placed[k, 0]), y - float(placed[k, 1]))
                < ac.r_collision + self.aircraft[k].r_collision
                for k in range(i)
            ):
                continue
            return x, y, psi
        raise ValueError(
            f"aircraft {ac.name!r}: no start relative to {start.reference!r} inside the airspace "
            f"and clear of the other aircraft in {RelativeStart.MAX_TRIES} draws; widen or move "
            "the t_cpa, d_cpa and approach_angle ranges"
        )


class UnknownOverrideError(ScenarioError, TypeError):
    """An override that names no scenario field (a ``TypeError`` too, like a bad keyword)."""


# --- the limit checks (the limits: acas_marl.sim.limits) -----------------------------------
def _value(
    fail: Fail, path: str, v: Any, unit: str, bound: float, low: float | None = None
) -> None:
    """A number or a :class:`Uniform` within ``[low, bound]`` (``low`` default ``-bound``)."""
    lo = -bound if low is None else low
    if isinstance(v, Uniform):
        check_number(fail, f"{path}.uniform[0]", v.low, unit, lo, bound)
        check_number(fail, f"{path}.uniform[1]", v.high, unit, lo, bound)
        if v.low > v.high:
            fail(f"{path}.uniform",
                 f"expected [low, high] with low <= high, found [{v.low!r}, {v.high!r}]")
    else:
        check_number(fail, path, v, unit, lo, bound)


def _start(fail: Fail, path: str, start: Any, nested: bool = False) -> None:
    if isinstance(start, StartChoice) and not nested:
        opts, w = start.options, start.weights
        if not isinstance(opts, tuple) or not 1 <= len(opts) <= lim.MAX_CHOICES:
            fail(f"{path}.choice", f"expected a tuple of 1 to {lim.MAX_CHOICES} start states, "
                 f"found {show(opts)}")
        for k, o in enumerate(opts):
            _start(fail, f"{path}.choice[{k}]", o, nested=True)
        if w is not None:
            if not isinstance(w, tuple) or len(w) != len(opts):
                n = len(w) if isinstance(w, tuple) else show(w)
                fail(f"{path}.weights", f"expected {len(opts)} weights (one per choice), found {n}")
            for k, x in enumerate(w):
                check_number(fail, f"{path}.weights[{k}]", x, "", 0.0, 1e300,
                             "weights are normalised by their sum, which must stay finite")
            if not math.fsum(w) > 0:
                fail(f"{path}.weights",
                     f"expected weights >= 0 with a positive sum, found {list(w)}")
    elif isinstance(start, StartChoice):
        fail(path, "expected a start state, found a nested choice")
    elif isinstance(start, RelativeStart):
        check_type(fail, f"{path}.relative_to", start.reference, str, "an aircraft name")
        _value(fail, f"{path}.t_cpa", start.t_cpa, "s", lim.T_CPA_MAX, low=0.0)
        _value(fail, f"{path}.d_cpa", start.d_cpa, "m", lim.LENGTH_MAX)
        _value(fail, f"{path}.approach_angle", start.approach_angle, "deg", lim.ANGLE_MAX)
    elif isinstance(start, StartState):
        _value(fail, f"{path}.x", start.x, "m", math.inf)
        _value(fail, f"{path}.y", start.y, "m", math.inf)
        _value(fail, f"{path}.psi", start.psi, "deg", lim.ANGLE_MAX)
        check_flag(fail, f"{path}.psi_relative_to_goal", start.psi_relative_to_goal)
    else:
        fail(path, f"expected a start state, a choice or a relative start, found {show(start)}")


def check_limits(sc: Scenario, fail: Fail) -> None:
    """Check the type and the limits (:mod:`acas_marl.sim.limits`) of every field of ``sc``;
    call ``fail(key_path, message)``, which raises, on the first problem.

    :func:`acas_marl.sim.scenario_validate.validate_scenario` runs these first, then the checks
    across fields (starts and goals inside the airspace, separation, controls).
    """
    check_type(fail, "name", sc.name, str, "a string")
    if not sc.name.strip():
        fail("name", "expected a non-empty string, found ''")
    check_type(fail, "description", sc.description, str, "a string")
    check_type(fail, "airspace", sc.airspace, Airspace, "an airspace")
    for key in ("width", "height"):
        check_number(fail, f"airspace.{key}", getattr(sc.airspace, key), "m", lim.AIRSPACE_MIN,
                     lim.LENGTH_MAX, positive=True)
    dt, t = sc.dt, sc.t_episode
    lim.check_steps(fail, dt, t)
    check_type(fail, "reward", sc.reward, RewardParams, "reward parameters")
    lim.check_reward(fail, sc.reward)
    o = sc.observation
    check_type(fail, "observation", o, ObservationParams, "observation parameters")
    check_flag(fail, "observation.normalise", o.normalise)
    encodings = get_args(HeadingEncoding)
    if o.heading_encoding not in encodings:
        fail("observation.heading_encoding",
             f"expected one of {', '.join(encodings)}, found {show(o.heading_encoding)}")
    k = o.n_intruders
    if not is_int(k) or k < 1:
        fail("observation.n_intruders",
             f"expected an integer >= 1 (intruders observed), found {show(k)}")
    check_number(fail, "observation.n_intruders", k, high=lim.MAX_INTRUDERS)
    if sc.reward_mode not in get_args(RewardMode):
        fail("reward_mode", f"expected one of {', '.join(get_args(RewardMode))}, found "
             f"{show(sc.reward_mode)}")
    if not isinstance(sc.aircraft, tuple) or not 1 <= len(sc.aircraft) <= lim.MAX_AIRCRAFT:
        fail("aircraft", f"expected a tuple of 1 to {lim.MAX_AIRCRAFT} aircraft, found "
             f"{show(sc.aircraft)}")
    for i, ac in enumerate(sc.aircraft):
        p = f"aircraft[{i}]"
        check_type(fail, p, ac, AircraftSpec, "an aircraft")
        check_type(fail, f"{p}.name", ac.name, str, "a string")
        check_type(fail, f"{p}.control", ac.control, str, "a string")
        check_number(fail, f"{p}.speed", ac.speed, "m/s", lim.SPEED_MIN, lim.SPEED_MAX,
                     "1000 m/s is about Mach 3", positive=True)
        check_number(fail, f"{p}.a_lat_max", ac.a_lat_max, "m/s^2", high=lim.A_LAT_MAX,
                     why="100 g", positive=True)
        check_number(fail, f"{p}.r_collision", ac.r_collision, "m", high=lim.LENGTH_MAX,
                     positive=True)
        radius = ac.r_collision
        if ac.goal is not None:
            g = ac.goal
            check_type(fail, f"{p}.goal", g, Goal, "a goal or null")
            check_number(fail, f"{p}.goal.radius", g.radius, "m", high=lim.LENGTH_MAX,
                         positive=True)
            check_number(fail, f"{p}.goal.x", g.x, "m")
            check_number(fail, f"{p}.goal.y", g.y, "m")
            radius = min(radius, g.radius)
        _start(fail, f"{p}.start", ac.start)
        limit = lim.max_dt(ac.speed, ac.a_lat_max, radius)
        if dt > limit:
            fail("dt", f"expected at most {limit:.3g} s for {p} {ac.name!r}, found {dt!r}: a "
                 f"full-rate turn ({ac.a_lat_max:g} m/s^2 at {ac.speed:g} m/s) would bend its "
                 f"path more than {lim.SAGITTA_FRACTION:g} of its radius ({radius:g} m) from "
                 "the straight step along which NMAC and goal are tested")


def paper() -> Scenario:
    """The paper's scenario: Table 1 with the geometry of docs/model.md#reading-the-paper
    (the built-in default)."""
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
        description="Table 1 of the paper with the geometry of docs/model.md#reading-the-paper.",
    )


BUILTIN: dict[str, Any] = {"paper": paper}
