"""The limit checks every scenario meets, however it is made (docs/scenarios.md#limits).

:func:`check_limits` checks the type and the limits (:mod:`acas_marl.sim.limits`) of every
field; ``Scenario.with_overrides`` and
:func:`acas_marl.sim.scenario_validate.validate_scenario` run it.
"""

from __future__ import annotations

import math
from typing import Any, get_args

from acas_marl.sim import limits as lim
from acas_marl.sim.limits import Fail, check_flag, check_number, check_type, is_int, show
from acas_marl.sim.scenario_parts import (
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
    StartState,
    TrafficCount,
    Uniform,
)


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


def _traffic_count(fail: Fail, sc: Any) -> None:
    tc = sc.traffic_count
    if tc is None:
        return
    check_type(fail, "traffic_count", tc, TrafficCount, "a traffic count or null")
    n_other = sum(1 for a in sc.aircraft if a.control != "learn")
    c = tc.counts
    if not isinstance(c, tuple) or not 1 <= len(c) <= lim.MAX_CHOICES:
        fail("traffic_count.counts",
             f"expected a list of 1 to {lim.MAX_CHOICES} counts, found {show(c)}")
    for k, n in enumerate(c):
        if not is_int(n) or not 0 <= n <= n_other:
            fail(f"traffic_count.counts[{k}]", f"expected an integer from 0 to {n_other} (the "
                 f"aircraft that are not learning), found {show(n)}")
    if len(set(c)) != len(c):
        fail("traffic_count.counts", f"expected each count once, found {list(c)}")
    w = tc.weights
    if w is not None:
        if not isinstance(w, tuple) or len(w) != len(c):
            n = len(w) if isinstance(w, tuple) else show(w)
            fail("traffic_count.weights", f"expected {len(c)} weights (one per count), found {n}")
        for k, x in enumerate(w):
            check_number(fail, f"traffic_count.weights[{k}]", x, "", 0.0, 1e300,
                         "weights are normalised by their sum, which must stay finite")
        if not math.fsum(w) > 0:
            fail("traffic_count.weights",
                 f"expected weights >= 0 with a positive sum, found {list(w)}")


def check_limits(sc: Any, fail: Fail) -> None:
    """Check the type and the limits (:mod:`acas_marl.sim.limits`) of every field of ``sc``;
    call ``fail(key_path, message)``, which raises, on the first problem. ``sc`` is a
    :class:`acas_marl.sim.scenario.Scenario` (typed ``Any``: that module imports this one).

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
    features = get_args(IntruderFeatures)
    if o.intruder_features not in features:
        fail("observation.intruder_features",
             f"expected one of {', '.join(features)}, found {show(o.intruder_features)}")
    k = o.n_intruders
    if not is_int(k) or k < 1:
        fail("observation.n_intruders",
             f"expected an integer >= 1 (intruders observed), found {show(k)}")
    check_number(fail, "observation.n_intruders", k, high=lim.MAX_INTRUDERS)
    if o.speed_scale is not None:
        check_number(fail, "observation.speed_scale", o.speed_scale, "m/s", lim.SPEED_MIN,
                     lim.SPEED_MAX, "1000 m/s is about Mach 3", positive=True)
    if o.length_scale is not None:
        check_number(fail, "observation.length_scale", o.length_scale, "m", lim.AIRSPACE_MIN,
                     lim.LENGTH_MAX, positive=True)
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
        if isinstance(ac.speed, Uniform):
            for k, v in enumerate((ac.speed.low, ac.speed.high)):
                check_number(fail, f"{p}.speed.uniform[{k}]", v, "m/s", lim.SPEED_MIN,
                             lim.SPEED_MAX, "1000 m/s is about Mach 3", positive=True)
            if ac.speed.low > ac.speed.high:
                fail(f"{p}.speed.uniform", "expected [low, high] with low <= high, found "
                     f"[{ac.speed.low!r}, {ac.speed.high!r}]")
        else:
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
        limit = lim.max_dt(ac.speed_min, ac.a_lat_max, radius)
        if dt > limit:
            fail("dt", f"expected at most {limit:.3g} s for {p} {ac.name!r}, found {dt!r}: a "
                 f"full-rate turn ({ac.a_lat_max:g} m/s^2 at {ac.speed_min:g} m/s) would bend its "
                 f"path more than {lim.SAGITTA_FRACTION:g} of its radius ({radius:g} m) from "
                 "the straight step along which NMAC and goal are tested")
    _traffic_count(fail, sc)
