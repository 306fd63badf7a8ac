"""Scenario files, step 2: the checks that the types cannot make.

:func:`validate_scenario` is the one validation every scenario goes through, whether it was
read from a file (with the file and line in each message) or built in Python.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acas_marl.sim.policies import POLICIES, FlyToGoal, policy_class
from acas_marl.sim.scenario import (
    RelativeStart,
    Scenario,
    StartChoice,
    StartState,
    Uniform,
    Value,
)
from acas_marl.sim.scenario_parse import HEADING_ENCODINGS, REWARD_MODES, Context, suggest


# --- validation of a typed scenario -----------------------------------------------------------
def _bounds(v: Value) -> tuple[float, float]:
    return (v.low, v.high) if isinstance(v, Uniform) else (float(v), float(v))


def _value_path(path: str, v: Value) -> str:
    return f"{path}.uniform" if isinstance(v, Uniform) else path


def _check_value(ctx: Context, path: str, v: Value, unit: str, low: float | None = None) -> None:
    if isinstance(v, Uniform):
        for x in (v.low, v.high):
            if not math.isfinite(x):
                ctx.fail(f"{path}.uniform", f"expected finite numbers, found {x!r}")
        if v.low > v.high:
            ctx.fail(
                f"{path}.uniform",
                f"expected [low, high] with low <= high, found [{v.low!r}, {v.high!r}]",
            )
    elif not math.isfinite(v):
        ctx.fail(path, f"expected a finite number ({unit}), found {v!r}")
    lo = _bounds(v)[0]
    if low is not None and lo < low:
        ctx.fail(_value_path(path, v), f"expected values >= {low!r} ({unit}), found {lo!r}")


def _check_positive(ctx: Context, path: str, v: float, unit: str) -> None:
    if not (math.isfinite(v) and v > 0):
        ctx.fail(path, f"expected a positive number ({unit}), found {v!r}")


def _check_inside(ctx: Context, path: str, v: Value, size: float, axis: str, what: str) -> None:
    lo, hi = _bounds(v)
    if lo < 0.0 or hi > size:
        found = f"[{lo!r}, {hi!r}]" if isinstance(v, Uniform) else repr(lo)
        ctx.fail(
            _value_path(path, v),
            f"{what} outside the airspace: found {axis} = {found}, expected "
            f"{'the whole range ' if isinstance(v, Uniform) else ''}within [0, {size!r}] m",
        )


def _box_distance(a: StartState, b: StartState) -> float:
    """Smallest distance between the position ranges of two start states."""
    (ax0, ax1), (ay0, ay1) = _bounds(a.x), _bounds(a.y)
    (bx0, bx1), (by0, by1) = _bounds(b.x), _bounds(b.y)
    dx = max(0.0, bx0 - ax1, ax0 - bx1)
    dy = max(0.0, by0 - ay1, ay0 - by1)
    return math.hypot(dx, dy)


def _options(start: StartState | RelativeStart | StartChoice, path: str) -> list[tuple[Any, str]]:
    if isinstance(start, StartChoice):
        return [(o, f"{path}.choice[{k}]") for k, o in enumerate(start.options)]
    return [(start, path)]


def validate_scenario(scenario: Scenario, source: str | None = None) -> Scenario:
    """Check a scenario's values; return it unchanged, or raise :class:`ScenarioError`.

    Checks what the types cannot: positive speeds, radii, dt and sizes; ranges with
    low <= high; goals and whole start ranges inside the airspace; start regions that cannot
    put two aircraft within the sum of their collision radii; unique names; controls that name
    ``learn`` or an importable policy; relative starts that name an earlier aircraft and can be
    drawn. ``source`` names the scenario in messages (default: ``scenario 'NAME'``).
    """
    ctx = Context(source or f"scenario {scenario.name!r}")
    return validate(scenario, ctx)


def validate(sc: Scenario, ctx: Context) -> Scenario:
    w, h = sc.airspace.width, sc.airspace.height
    _check_positive(ctx, "airspace.width", w, "m")
    _check_positive(ctx, "airspace.height", h, "m")
    _check_positive(ctx, "dt", sc.dt, "s")
    _check_positive(ctx, "t_episode", sc.t_episode, "s")
    if sc.dt > sc.t_episode:
        ctx.fail("dt", f"expected dt <= t_episode = {sc.t_episode!r} s, found {sc.dt!r}")
    r = sc.reward
    for key in ("r_goal", "r_collision"):
        if not math.isfinite(getattr(r, key)):
            ctx.fail(f"reward.{key}", f"expected a finite number, found {getattr(r, key)!r}")
    _check_positive(ctx, "reward.d_safe_factor", r.d_safe_factor, "times r_collision")
    for key in ("k_phi_goal", "k_d_cpa", "k_d_dev", "k_d_goal"):
        k = getattr(r, key)
        if not (math.isfinite(k) and k >= 0):
            ctx.fail(f"reward.{key}", f"expected an exponent >= 0, found {k!r}")
    if r.d_devmax is not None:
        _check_positive(ctx, "reward.d_devmax", r.d_devmax, "m, or null for d_goal(0) / 2")
    o = sc.observation
    if o.heading_encoding not in HEADING_ENCODINGS:
        ctx.fail(
            "observation.heading_encoding",
            f"expected one of {', '.join(HEADING_ENCODINGS)}, found {o.heading_encoding!r}",
        )
    if isinstance(o.n_intruders, bool) or not isinstance(o.n_intruders, int) or o.n_intruders < 1:
        ctx.fail(
            "observation.n_intruders",
            f"expected an integer >= 1 (intruders observed), found {o.n_intruders!r}",
        )
    if sc.reward_mode not in REWARD_MODES:
        ctx.fail(
            "reward_mode", f"expected one of {', '.join(REWARD_MODES)}, found {sc.reward_mode!r}"
        )
    if not sc.aircraft:
        ctx.fail("aircraft", "expected at least one aircraft, found none")

    seen: dict[str, int] = {}
    for i, ac in enumerate(sc.aircraft):
        p = f"aircraft[{i}]"
        if not ac.name:
            ctx.fail(f"{p}.name", "expected a non-empty name, found ''")
        if ac.name in seen:
            ctx.fail(
                f"{p}.name",
                f"duplicate aircraft name {ac.name!r} (also aircraft[{seen[ac.name]}]); "
                "expected unique names",
            )
        seen[ac.name] = i
        _check_positive(ctx, f"{p}.speed", ac.speed, "m/s")
        _check_positive(ctx, f"{p}.a_lat_max", ac.a_lat_max, "m/s^2")
        _check_positive(ctx, f"{p}.r_collision", ac.r_collision, "m")
        if ac.goal is not None:
            _check_positive(ctx, f"{p}.goal.radius", ac.goal.radius, "m")
            _check_inside(ctx, f"{p}.goal.x", ac.goal.x, w, "x", "goal")
            _check_inside(ctx, f"{p}.goal.y", ac.goal.y, h, "y", "goal")
        if ac.control != "learn":
            try:
                cls = policy_class(ac.control)
            except ValueError as exc:
                hint = "" if ":" in ac.control else suggest(ac.control, ["learn", *POLICIES])
                ctx.fail(
                    f"{p}.control",
                    f"{exc}{hint} (expected 'learn', a scripted policy or an importable "
                    "module:Class)",
                )
            if issubclass(cls, FlyToGoal) and ac.goal is None:
                ctx.fail(
                    f"{p}.control",
                    f"{ac.control!r} flies to a goal, found goal: null; expected a goal",
                )
        start = ac.start
        if isinstance(start, StartChoice):
            if not start.options:
                ctx.fail(f"{p}.start.choice", "expected at least one start state, found none")
            if start.weights is not None:
                wp = f"{p}.start.weights"
                if len(start.weights) != len(start.options):
                    ctx.fail(
                        wp,
                        f"expected {len(start.options)} weights (one per choice), found "
                        f"{len(start.weights)}",
                    )
                if any(not (math.isfinite(x) and x >= 0) for x in start.weights) or not (
                    sum(start.weights) > 0
                ):
                    ctx.fail(
                        wp,
                        f"expected weights >= 0 with a positive sum, found {list(start.weights)}",
                    )
        for opt, op in _options(start, f"{p}.start"):
            if isinstance(opt, StartChoice):
                ctx.fail(op, "expected a start state, found a nested choice")
            if isinstance(opt, RelativeStart):
                if opt.reference not in seen or seen[opt.reference] == i:
                    before = [a.name for a in sc.aircraft[:i]]
                    ctx.fail(
                        f"{op}.relative_to",
                        f"expected the name of an aircraft listed before this one "
                        f"({', '.join(before) or 'none'}), found {opt.reference!r}",
                    )
                _check_value(ctx, f"{op}.t_cpa", opt.t_cpa, "s", low=0.0)
                _check_value(ctx, f"{op}.d_cpa", opt.d_cpa, "m")
                _check_value(ctx, f"{op}.approach_angle", opt.approach_angle, "deg")
                continue
            for key, unit in (("x", "m"), ("y", "m"), ("psi", "deg")):
                _check_value(ctx, f"{op}.{key}", getattr(opt, key), unit)
            _check_inside(ctx, f"{op}.x", opt.x, w, "x", "start")
            _check_inside(ctx, f"{op}.y", opt.y, h, "y", "start")
            if opt.psi_relative_to_goal and ac.goal is None:
                ctx.fail(
                    f"{op}.psi_relative_to_goal",
                    "found true for an aircraft with goal: null; expected a goal to aim at",
                )
            for j in range(i):
                other = sc.aircraft[j]
                for oo, oop in _options(other.start, f"aircraft[{j}].start"):
                    if not isinstance(oo, StartState):
                        continue
                    gap = _box_distance(opt, oo)
                    need = ac.r_collision + other.r_collision
                    if gap < need:
                        ctx.fail(
                            op,
                            f"start region can put {ac.name!r} within {gap:g} m of "
                            f"{other.name!r} ({oop}); expected every start at least the sum "
                            f"of their collision radii, {need:g} m, apart",
                        )
    if any(isinstance(o, RelativeStart) for ac in sc.aircraft for o, _ in _options(ac.start, "")):
        rng = np.random.default_rng(0)
        try:
            for _ in range(20):
                sc.sample_encounter(rng)
        except ValueError as exc:
            bad = next(
                (
                    i
                    for i, ac in enumerate(sc.aircraft)
                    if str(exc).startswith(f"aircraft {ac.name!r}")
                ),
                0,
            )
            ctx.fail(f"aircraft[{bad}].start", f"cannot draw a start: {exc}")
    return sc

