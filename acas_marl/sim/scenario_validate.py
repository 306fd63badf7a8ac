"""Scenario files, step 2: the checks that the types cannot make.

:func:`validate_scenario` is the one validation every scenario goes through, whether it was
read from a file (with the file and line in each message), built in Python, or changed by
overrides (:func:`acas_marl.sim.scenario_io.resolve_scenario`); it starts with the limits of
:func:`acas_marl.sim.scenario_limits.check_limits`, which ``Scenario.with_overrides`` applies too.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acas_marl.sim.authors_code import check_authors_code
from acas_marl.sim.limits import show
from acas_marl.sim.policies import (
    POLICIES,
    FlyToGoal,
    Turns,
    UntrustedCodeError,
    check_turns,
    policy_class,
)
from acas_marl.sim.scenario import (
    RelativeStart,
    Scenario,
    StartChoice,
    StartState,
    Uniform,
    Value,
)
from acas_marl.sim.scenario_limits import check_limits
from acas_marl.sim.scenario_parse import Context, suggest


# --- validation of a typed scenario -----------------------------------------------------------
def _bounds(v: Value) -> tuple[float, float]:
    return (v.low, v.high) if isinstance(v, Uniform) else (float(v), float(v))


def _value_path(path: str, v: Value) -> str:
    return f"{path}.uniform" if isinstance(v, Uniform) else path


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


def validate_scenario(
    scenario: Scenario, source: str | None = None, trust: bool | None = None
) -> Scenario:
    """Check a scenario's values; return it unchanged, or raise :class:`ScenarioError`.

    First the type and limits of every field (:func:`acas_marl.sim.scenario_limits.check_limits`,
    docs/scenarios.md#limits), then what involves several fields: ranges with low <= high;
    goals and whole start ranges inside the airspace; start regions that cannot put two
    aircraft within the sum of their collision radii; unique names; controls that name
    ``learn``, a registered policy or an installed entry point (a ``module:Class`` only with
    ``trust``, :func:`acas_marl.sim.policies.policy_class`); relative starts that name an
    earlier aircraft and can be drawn. ``source`` names the scenario in messages (default:
    ``scenario 'NAME'``).
    """
    ctx = Context(source or f"scenario {show(scenario.name)}")
    return validate(scenario, ctx, trust)


def validate(sc: Scenario, ctx: Context, trust: bool | None = None) -> Scenario:
    if not isinstance(sc, Scenario):
        ctx.fail("", f"expected a Scenario, found {show(sc)}")
    check_limits(sc, ctx.fail)
    check_authors_code(ctx.fail, sc.authors_code)
    w, h = sc.airspace.width, sc.airspace.height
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
        if ac.goal is not None:
            _check_inside(ctx, f"{p}.goal.x", ac.goal.x, w, "x", "goal")
            _check_inside(ctx, f"{p}.goal.y", ac.goal.y, h, "y", "goal")
        if ac.control == "learn" and ac.turns is not None:
            ctx.fail(f"{p}.turns", "found turns for a learning aircraft; expected control: turns")
        if ac.control != "learn":
            try:
                cls = policy_class(ac.control, trust=trust)
            except UntrustedCodeError as exc:
                ctx.fail(f"{p}.control", str(exc))
            except ValueError as exc:
                hint = "" if ":" in ac.control else suggest(ac.control, ["learn", *POLICIES])
                ctx.fail(
                    f"{p}.control",
                    f"{exc}{hint} (expected 'learn', a scripted policy or an importable "
                    "module:Class)",
                )
            if ac.turns is not None or issubclass(cls, Turns):
                if not issubclass(cls, Turns):
                    ctx.fail(f"{p}.turns", f"found turns for control {ac.control!r}; expected "
                             "control: turns (or no turns)")
                try:
                    check_turns(ac, sc)
                except ValueError as exc:
                    ctx.fail(f"{p}.turns", str(exc).partition(": ")[2])
            if issubclass(cls, FlyToGoal) and ac.goal is None:
                ctx.fail(
                    f"{p}.control",
                    f"{ac.control!r} flies to a goal, found goal: null; expected a goal",
                )
        start = ac.start
        for opt, op in _options(start, f"{p}.start"):
            if isinstance(opt, RelativeStart):
                if opt.reference not in seen or seen[opt.reference] == i:
                    before = [a.name for a in sc.aircraft[:i]]
                    ctx.fail(
                        f"{op}.relative_to",
                        f"expected the name of an aircraft listed before this one "
                        f"({', '.join(before) or 'none'}), found {opt.reference!r}",
                    )
                continue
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

