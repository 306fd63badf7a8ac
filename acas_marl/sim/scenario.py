"""Scenarios: the airspace, the aircraft, what each one tries to do, and how encounters are drawn.

A :class:`Scenario` is a frozen, typed description of an experiment. It holds no state and no
random generator: :meth:`Scenario.sample_encounter` draws one encounter from the generator it is
handed, so an encounter is a pure function of (scenario, seed). Its parts (values, starts,
aircraft, ...) are defined in :mod:`acas_marl.sim.scenario_parts` and exported from here.

Units are SI throughout (metres, seconds, m/s, m/s^2); angles are degrees counter-clockwise from
+x (East), x East and y North (docs/model.md#reading-the-paper). The built-in
:func:`paper` scenario is Table 1 of the paper with the geometry of that section;
``scenarios/paper.yaml`` describes the same scenario as a file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, NoReturn

import numpy as np

from acas_marl.errors import ScenarioError
from acas_marl.sim import limits as lim
from acas_marl.sim.authors_code import AuthorsCode
from acas_marl.sim.limits import is_int, show
from acas_marl.sim.physics import norm
from acas_marl.sim.scenario_limits import check_limits
from acas_marl.sim.scenario_parts import (
    G0,
    AircraftSpec,
    Airspace,
    Goal,
    HeadingEncoding,
    IntruderFeatures,
    ObservationParams,
    RelativeStart,
    RewardMode,
    RewardParams,
    StartChoice,
    StartOption,
    StartState,
    TrafficCount,
    Turns,
    Uniform,
    Value,
    _draw,
    value_range,
)

__all__ = [
    "BUILTIN", "G0", "AircraftSpec", "Airspace", "Goal", "HeadingEncoding", "IntruderFeatures",
    "ObservationParams",
    "RelativeStart", "RewardMode", "RewardParams", "Scenario", "StartChoice", "StartOption",
    "StartState", "TrafficCount", "Turns", "Uniform", "UnknownOverrideError", "Value",
    "check_limits", "paper", "value_range",
]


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
    traffic_count: TrafficCount | None = None

    @property
    def speed_scale(self) -> float:
        """V_max of the observation normalisers (``observation.speed_scale`` or the fastest)."""
        v = self.observation.speed_scale
        return float(v) if v is not None else max(a.speed_max for a in self.aircraft)

    @property
    def length_scale(self) -> float:
        """D of the observation normalisers (``observation.length_scale`` or the diagonal)."""
        d = self.observation.length_scale
        return float(d) if d is not None else self.airspace.diagonal

    @property
    def turn_columns(self) -> int:
        """Turn-rate columns of an encounter row: the most intervals of any aircraft's
        :class:`Turns` manoeuvre (0 without one)."""
        return max((a.turns.segments(self.t_episode) for a in self.aircraft
                    if a.turns is not None), default=0)

    @property
    def encounter_columns(self) -> int:
        """Columns of :meth:`sample_encounter`'s rows: 3 (x, y, psi) when every speed is fixed,
        every aircraft flies and none manoeuvres, else 5 (x, y, psi, speed, flies), followed
        where an aircraft manoeuvres by its :attr:`turn_columns` turn rates (deg/s, 0 for the
        aircraft that do not)."""
        if self.turn_columns:
            return 5 + self.turn_columns
        drawn = any(isinstance(a.speed, Uniform) for a in self.aircraft)
        return 5 if drawn or self.traffic_count is not None else 3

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
        """Draw initial states, shape ``(n_aircraft, encounter_columns)``: x (m), y (m), psi
        (deg in [0, 360)), and where speeds are drawn or the traffic count varies
        (:attr:`encounter_columns` 5) the speed (m/s) and 1.0 for an aircraft that flies, 0.0
        for one that sits the encounter out.

        Draw order is fixed: the traffic count (if ``traffic_count``); then aircraft in order;
        for each, the choice index (if a choice), then its speed (if drawn), x, y, psi (fixed
        values draw nothing), or for a :class:`RelativeStart` its speed (if drawn), t_cpa,
        d_cpa, approach_angle (repeated while a draw is rejected, so a drawn speed is part of
        the geometry that must fit). Changing it changes every encounter, so it is part
        of the environment's version. Aircraft that sit out are drawn too, so the others'
        draws do not depend on which fly.

        Raises:
            ValueError: a :class:`RelativeStart` found no acceptable start in
                ``RelativeStart.MAX_TRIES`` draws, or names an aircraft that is not before it.
        """
        n_cols = self.encounter_columns
        out = np.empty((len(self.aircraft), n_cols))
        flies = np.ones(len(self.aircraft))
        tc = self.traffic_count
        if tc is not None:
            if tc.weights is None:
                n_fly = tc.counts[int(rng.integers(len(tc.counts)))]
            else:
                w = np.asarray(tc.weights, dtype=float)
                n_fly = tc.counts[int(rng.choice(len(tc.counts), p=w / w.sum()))]
            others = [i for i, a in enumerate(self.aircraft) if a.control != "learn"]
            flies[others[n_fly:]] = 0.0
        speeds = np.empty(len(self.aircraft))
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
                x, y, psi, speeds[i] = self._relative_start(i, start, out, speeds, rng)
            else:
                speeds[i] = _draw(ac.speed, rng)
                x, y, psi = self._start_state(ac, start, rng)
            out[i, :3] = (x, y, psi)
            if n_cols >= 5:
                out[i, 3] = speeds[i]
                out[i, 4] = flies[i]
        if n_cols > 5:
            out[:, 5:] = 0.0
            for i, ac in enumerate(self.aircraft):
                if ac.turns is not None:
                    rates = ac.turns.draw(self.t_episode, rng)
                    out[i, 5 : 5 + rates.shape[0]] = rates
        return out

    @staticmethod
    def _start_state(
        ac: AircraftSpec, start: StartState, rng: np.random.Generator
    ) -> tuple[float, float, float]:
        x = _draw(start.x, rng)
        y = _draw(start.y, rng)
        psi = _draw(start.psi, rng)
        if start.psi_relative_to_goal:
            if ac.goal is None:
                raise ValueError(f"aircraft {ac.name!r}: psi_relative_to_goal needs a goal")
            psi += math.degrees(math.atan2(ac.goal.y - y, ac.goal.x - x))
        return x, y, psi % 360.0

    def _relative_start(
        self, i: int, start: RelativeStart, placed: np.ndarray, speeds: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[float, float, float, float]:
        ac = self.aircraft[i]
        j = self.index(start.reference)
        if j >= i:
            raise ValueError(
                f"aircraft {ac.name!r}: relative_to {start.reference!r} must name an aircraft "
                "listed before it"
            )
        xr, yr, psir = (float(v) for v in placed[j, :3])
        vr = float(speeds[j])
        vrx, vry = vr * math.cos(math.radians(psir)), vr * math.sin(math.radians(psir))
        w, h = self.airspace.width, self.airspace.height
        for _ in range(RelativeStart.MAX_TRIES):
            v = _draw(ac.speed, rng)
            t_cpa = _draw(start.t_cpa, rng)
            d_cpa = _draw(start.d_cpa, rng)
            psi = (psir + _draw(start.approach_angle, rng)) % 360.0
            vx, vy = v * math.cos(math.radians(psi)), v * math.sin(math.radians(psi))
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
            return x, y, psi, v
        raise ValueError(
            f"aircraft {ac.name!r}: no start relative to {start.reference!r} inside the airspace "
            f"and clear of the other aircraft in {RelativeStart.MAX_TRIES} draws; widen or move "
            "the t_cpa, d_cpa and approach_angle ranges"
        )


class UnknownOverrideError(ScenarioError, TypeError):
    """An override that names no scenario field (a ``TypeError`` too, like a bad keyword)."""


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
