"""Scenario files: load, validate and save scenarios as YAML (the format: ``docs/scenarios.md``).

    >>> from acas_marl.scenario_io import load_scenario, dump_scenario
    >>> sc = load_scenario("head_on")              # a shipped name: scenarios/head_on.yaml
    >>> sc == load_scenario_text(dump_scenario(sc))  # a scenario saves back unchanged
    True

A shipped name is the stem of a ``*.yaml`` file in the package folder ``acas_marl/scenarios``
(the top-level ``scenarios/`` folder of the source tree). Anything that looks like a path (it
has a directory separator or ends in ``.yaml``/``.yml``) is read as a file. Files are read with
a safe YAML loader only; nothing in a file is ever evaluated.

Every problem is a :class:`acas_marl.errors.ScenarioError` whose message names the file (and
line where known), the key path (``aircraft[1].start.psi.uniform``), what was found and what
was expected. :func:`validate_scenario` applies the same checks to a scenario built in Python.
"""

from __future__ import annotations

import difflib
import functools
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import fields
from importlib import resources
from pathlib import Path
from typing import Any, NoReturn, cast, get_args

import numpy as np
import yaml

from acas_marl.errors import ScenarioError
from acas_marl.scenario import (
    BUILTIN,
    G0,
    AircraftSpec,
    Airspace,
    Goal,
    HeadingEncoding,
    ObservationParams,
    RelativeStart,
    RewardMode,
    RewardParams,
    Scenario,
    StartChoice,
    StartState,
    Uniform,
    Value,
)

#: The only format version this library reads and writes.
FORMAT_VERSION = 1

#: Package holding the shipped scenario files.
SHIPPED_PACKAGE = "acas_marl.scenarios"

_HEADING_ENCODINGS: tuple[str, ...] = get_args(HeadingEncoding)
_REWARD_MODES: tuple[str, ...] = get_args(RewardMode)

_TOP_KEYS = (
    "version",
    "name",
    "description",
    "airspace",
    "dt",
    "t_episode",
    "aircraft",
    "reward",
    "observation",
    "reward_mode",
)
_AIRCRAFT_KEYS = (
    "name",
    "control",
    "speed",
    "a_lat_max",
    "a_lat_max_g",
    "r_collision",
    "start",
    "goal",
)
_STATE_KEYS = ("x", "y", "psi", "psi_relative_to_goal")
_CHOICE_KEYS = ("choice", "weights")
_RELATIVE_KEYS = ("relative_to", "t_cpa", "d_cpa", "approach_angle")
_GOAL_KEYS = ("x", "y", "radius")
_AIRSPACE_KEYS = tuple(f.name for f in fields(Airspace))
_REWARD_KEYS = tuple(f.name for f in fields(RewardParams))
_OBSERVATION_KEYS = tuple(f.name for f in fields(ObservationParams))


# --- the safe loader, with line numbers -------------------------------------------------------
class _Map(dict):
    """A YAML mapping that remembers the line of each key."""

    line: int = 0
    key_lines: dict[Any, int]


class _Seq(list):
    """A YAML sequence that remembers the line of each item."""

    line: int = 0
    item_lines: list[int]


class _DuplicateKeyError(Exception):
    def __init__(self, key: Any, line: int, first: int) -> None:
        super().__init__(key, line, first)
        self.key, self.line, self.first = key, line, first


class _LineLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` whose mappings and sequences carry line numbers (1-based) and
    which rejects duplicate keys (``safe_load`` silently keeps the last one)."""


def _construct_map(loader: _LineLoader, node: yaml.MappingNode) -> _Map:
    loader.flatten_mapping(node)
    m = _Map()
    m.line = node.start_mark.line + 1
    m.key_lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "found an unhashable key", key_node.start_mark
            ) from None
        if key in m:
            raise _DuplicateKeyError(key, line, m.key_lines[key])
        m[key] = loader.construct_object(value_node, deep=True)
        m.key_lines[key] = line
    return m


def _construct_seq(loader: _LineLoader, node: yaml.SequenceNode) -> _Seq:
    s = _Seq(loader.construct_object(child, deep=True) for child in node.value)
    s.line = node.start_mark.line + 1
    s.item_lines = [child.start_mark.line + 1 for child in node.value]
    return s


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_map)
_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_seq)


# --- errors -----------------------------------------------------------------------------------
def _parent(path: str) -> str:
    cut = max(path.rfind("."), path.rfind("["))
    return path[:cut] if cut > 0 else ""


class _Context:
    """Where a scenario came from, for error messages: the file and the line of each key path."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.lines: dict[str, int] = {}

    def line_of(self, path: str) -> int | None:
        while path:
            if path in self.lines:
                return self.lines[path]
            path = _parent(path)
        return self.lines.get("")

    def fail(self, path: str, message: str) -> NoReturn:
        line = self.line_of(path)
        where = self.source if line is None else f"{self.source}, line {line}"
        raise ScenarioError(f"{where}: {path or '(top level)'}: {message}")


def _found(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _suggest(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


# --- parsing: YAML data -> typed scenario -----------------------------------------------------
class _Parser:
    def __init__(self, ctx: _Context) -> None:
        self.ctx = ctx

    def fail(self, path: str, message: str) -> NoReturn:
        self.ctx.fail(path, message)

    @staticmethod
    def _join(path: str, key: str) -> str:
        return f"{path}.{key}" if path else key

    def mapping(
        self,
        data: Any,
        path: str,
        allowed: tuple[str, ...],
        required: tuple[str, ...] = (),
        what: str = "a mapping",
    ) -> dict[str, Any]:
        if not isinstance(data, Mapping):
            self.fail(path, f"expected {what}, found {_found(data)}")
        if isinstance(data, _Map):
            for key, line in data.key_lines.items():
                self.ctx.lines[self._join(path, str(key))] = line
        for key in data:
            if not isinstance(key, str):
                self.fail(path, f"keys must be strings, found the key {_found(key)}")
            if key not in allowed:
                self.fail(
                    self._join(path, key),
                    f"unknown key {key!r}{_suggest(key, allowed)} "
                    f"(expected one of: {', '.join(allowed)})",
                )
        for key in required:
            if key not in data:
                self.fail(path, f"missing key {key!r} (required: {', '.join(required)})")
        return dict(data)

    def sequence(self, data: Any, path: str, what: str) -> list[Any]:
        if not isinstance(data, list):
            self.fail(path, f"expected {what}, found {_found(data)}")
        if isinstance(data, _Seq):
            for i, line in enumerate(data.item_lines):
                self.ctx.lines[f"{path}[{i}]"] = line
        return list(data)

    def number(self, data: Any, path: str, unit: str = "") -> float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            self.fail(path, f"expected a number{unit and f' ({unit})'}, found {_found(data)}")
        if not math.isfinite(data):
            self.fail(path, f"expected a finite number, found {_found(data)}")
        return float(data)

    def integer(self, data: Any, path: str) -> int:
        if isinstance(data, bool) or not isinstance(data, int):
            self.fail(path, f"expected an integer, found {_found(data)}")
        return int(data)

    def boolean(self, data: Any, path: str) -> bool:
        if not isinstance(data, bool):
            self.fail(path, f"expected true or false, found {_found(data)}")
        return data

    def string(self, data: Any, path: str) -> str:
        if not isinstance(data, str):
            self.fail(path, f"expected a string, found {_found(data)}")
        return data

    def choice(self, data: Any, path: str, options: tuple[str, ...]) -> str:
        if not isinstance(data, str) or data not in options:
            hint = _suggest(data, options) if isinstance(data, str) else ""
            self.fail(path, f"expected one of {', '.join(options)}, found {_found(data)}{hint}")
        return data

    def value(self, data: Any, path: str, unit: str) -> Value:
        if isinstance(data, Mapping):
            m = self.mapping(data, path, ("uniform",), ("uniform",))
            upath = f"{path}.uniform"
            pair = self.sequence(m["uniform"], upath, "a list [low, high]")
            if len(pair) != 2:
                self.fail(upath, f"expected a list [low, high] of 2 numbers, found {len(pair)}")
            low = self.number(pair[0], f"{upath}[0]", unit)
            high = self.number(pair[1], f"{upath}[1]", unit)
            return Uniform(low, high)
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            self.fail(
                path,
                f"expected a number ({unit}) or {{uniform: [low, high]}}, found {_found(data)}",
            )
        return self.number(data, path, unit)

    # -- sections ----------------------------------------------------------------------------
    def scenario(self, data: Any, default_name: str) -> Scenario:
        m = self.mapping(data, "", _TOP_KEYS, ("version", "aircraft"), "a mapping of keys")
        version = m["version"]
        if isinstance(version, bool) or version != FORMAT_VERSION:
            self.fail(
                "version",
                f"unsupported version {_found(version)}; expected {FORMAT_VERSION} (this "
                f"library reads version {FORMAT_VERSION} only)",
            )
        name = self.string(m.get("name", default_name), "name")
        if not name.strip():
            self.fail("name", "expected a non-empty string, found ''")
        kwargs: dict[str, Any] = {"name": name}
        if "description" in m:
            kwargs["description"] = self.string(m["description"], "description")
        if "airspace" in m:
            a = self.mapping(m["airspace"], "airspace", _AIRSPACE_KEYS)
            kwargs["airspace"] = Airspace(
                **{k: self.number(v, f"airspace.{k}", "m") for k, v in a.items()}
            )
        if "dt" in m:
            kwargs["dt"] = self.number(m["dt"], "dt", "s")
        if "t_episode" in m:
            kwargs["t_episode"] = self.number(m["t_episode"], "t_episode", "s")
        if "reward" in m:
            kwargs["reward"] = self.reward(m["reward"])
        if "observation" in m:
            kwargs["observation"] = self.observation(m["observation"])
        if "reward_mode" in m:
            kwargs["reward_mode"] = self.choice(m["reward_mode"], "reward_mode", _REWARD_MODES)
        items = self.sequence(m["aircraft"], "aircraft", "a list of aircraft")
        if not items:
            self.fail("aircraft", "expected a list of at least one aircraft, found an empty list")
        kwargs["aircraft"] = tuple(self.aircraft(a, f"aircraft[{i}]") for i, a in enumerate(items))
        return Scenario(**kwargs)

    def reward(self, data: Any) -> RewardParams:
        m = self.mapping(data, "reward", _REWARD_KEYS)
        kwargs: dict[str, Any] = {}
        for key, v in m.items():
            path = f"reward.{key}"
            if key == "time_discount":
                kwargs[key] = self.boolean(v, path)
            elif key == "d_devmax":
                kwargs[key] = None if v is None else self.number(v, path, "m, or null")
            else:
                kwargs[key] = self.number(v, path)
        return RewardParams(**kwargs)

    def observation(self, data: Any) -> ObservationParams:
        m = self.mapping(data, "observation", _OBSERVATION_KEYS)
        kwargs: dict[str, Any] = {}
        if "normalise" in m:
            kwargs["normalise"] = self.boolean(m["normalise"], "observation.normalise")
        if "heading_encoding" in m:
            kwargs["heading_encoding"] = self.choice(
                m["heading_encoding"], "observation.heading_encoding", _HEADING_ENCODINGS
            )
        if "n_intruders" in m:
            kwargs["n_intruders"] = self.integer(m["n_intruders"], "observation.n_intruders")
        return ObservationParams(**kwargs)

    def aircraft(self, data: Any, path: str) -> AircraftSpec:
        m = self.mapping(data, path, _AIRCRAFT_KEYS, ("name", "control", "start"))
        kwargs: dict[str, Any] = {
            "name": self.string(m["name"], f"{path}.name"),
            "control": self.string(m["control"], f"{path}.control"),
            "start": self.start(m["start"], f"{path}.start"),
        }
        if "speed" in m:
            kwargs["speed"] = self.number(m["speed"], f"{path}.speed", "m/s")
        if "a_lat_max" in m and "a_lat_max_g" in m:
            self.fail(
                f"{path}.a_lat_max_g",
                "found both a_lat_max (m/s^2) and a_lat_max_g (g); expected only one of them",
            )
        if "a_lat_max" in m:
            kwargs["a_lat_max"] = self.number(m["a_lat_max"], f"{path}.a_lat_max", "m/s^2")
        if "a_lat_max_g" in m:
            kwargs["a_lat_max"] = self.number(m["a_lat_max_g"], f"{path}.a_lat_max_g", "g") * G0
        if "r_collision" in m:
            kwargs["r_collision"] = self.number(m["r_collision"], f"{path}.r_collision", "m")
        if m.get("goal") is not None:
            g = self.mapping(m["goal"], f"{path}.goal", _GOAL_KEYS, ("x", "y"), "a mapping or null")
            kwargs["goal"] = Goal(
                **{k: self.number(v, f"{path}.goal.{k}", "m") for k, v in g.items()}
            )
        return AircraftSpec(**kwargs)

    def start(self, data: Any, path: str, nested: bool = False) -> Any:
        if isinstance(data, Mapping) and "choice" in data and not nested:
            m = self.mapping(data, path, _CHOICE_KEYS, ("choice",))
            opts = self.sequence(m["choice"], f"{path}.choice", "a list of start states")
            if not opts:
                self.fail(f"{path}.choice", "expected at least one start state, found none")
            options = tuple(
                self.start(o, f"{path}.choice[{i}]", nested=True) for i, o in enumerate(opts)
            )
            weights = None
            if m.get("weights") is not None:
                w = self.sequence(m["weights"], f"{path}.weights", "a list of numbers")
                weights = tuple(self.number(v, f"{path}.weights[{i}]") for i, v in enumerate(w))
            return StartChoice(options=options, weights=weights)
        if isinstance(data, Mapping) and "relative_to" in data:
            m = self.mapping(data, path, _RELATIVE_KEYS, _RELATIVE_KEYS)
            return RelativeStart(
                reference=self.string(m["relative_to"], f"{path}.relative_to"),
                t_cpa=self.value(m["t_cpa"], f"{path}.t_cpa", "s"),
                d_cpa=self.value(m["d_cpa"], f"{path}.d_cpa", "m"),
                approach_angle=self.value(m["approach_angle"], f"{path}.approach_angle", "deg"),
            )
        if isinstance(data, Mapping):
            if nested and "choice" in data:
                self.fail(path, "found a choice inside a choice; expected a start state")
            if "weights" in data:
                self.fail(f"{path}.weights", "found weights without choice; expected both")
        m = self.mapping(data, path, _STATE_KEYS, ("x", "y", "psi"))
        return StartState(
            x=self.value(m["x"], f"{path}.x", "m"),
            y=self.value(m["y"], f"{path}.y", "m"),
            psi=self.value(m["psi"], f"{path}.psi", "deg"),
            psi_relative_to_goal=self.boolean(
                m.get("psi_relative_to_goal", False), f"{path}.psi_relative_to_goal"
            ),
        )


# --- validation of a typed scenario -----------------------------------------------------------
def _bounds(v: Value) -> tuple[float, float]:
    return (v.low, v.high) if isinstance(v, Uniform) else (float(v), float(v))


def _value_path(path: str, v: Value) -> str:
    return f"{path}.uniform" if isinstance(v, Uniform) else path


def _check_value(ctx: _Context, path: str, v: Value, unit: str, low: float | None = None) -> None:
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


def _check_positive(ctx: _Context, path: str, v: float, unit: str) -> None:
    if not (math.isfinite(v) and v > 0):
        ctx.fail(path, f"expected a positive number ({unit}), found {v!r}")


def _check_inside(ctx: _Context, path: str, v: Value, size: float, axis: str, what: str) -> None:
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
    ctx = _Context(source or f"scenario {scenario.name!r}")
    return _validate(scenario, ctx)


def _validate(sc: Scenario, ctx: _Context) -> Scenario:
    from acas_marl.policies import POLICIES, FlyToGoal, policy_class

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
    if o.heading_encoding not in _HEADING_ENCODINGS:
        ctx.fail(
            "observation.heading_encoding",
            f"expected one of {', '.join(_HEADING_ENCODINGS)}, found {o.heading_encoding!r}",
        )
    if isinstance(o.n_intruders, bool) or not isinstance(o.n_intruders, int) or o.n_intruders < 1:
        ctx.fail(
            "observation.n_intruders",
            f"expected an integer >= 1 (intruders observed), found {o.n_intruders!r}",
        )
    if sc.reward_mode not in _REWARD_MODES:
        ctx.fail(
            "reward_mode", f"expected one of {', '.join(_REWARD_MODES)}, found {sc.reward_mode!r}"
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
                hint = "" if ":" in ac.control else _suggest(ac.control, ["learn", *POLICIES])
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


# --- public API -------------------------------------------------------------------------------
def _shipped_dir() -> Any:
    return resources.files(SHIPPED_PACKAGE)


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios (file stems in ``acas_marl/scenarios``), sorted."""
    return sorted(
        p.name[: -len(".yaml")] for p in _shipped_dir().iterdir() if p.name.endswith(".yaml")
    )


def shipped_path(name: str) -> Path | None:
    """The file of shipped scenario ``name``, or ``None`` if there is none."""
    p = _shipped_dir() / f"{name}.yaml"
    return Path(str(p)) if p.is_file() else None


def _looks_like_path(s: str) -> bool:
    return os.sep in s or "/" in s or s.endswith((".yaml", ".yml"))


def load_scenario_text(
    text: str, source: str = "<string>", default_name: str = "scenario"
) -> Scenario:
    """Parse and validate a scenario from YAML text; ``source`` names it in messages."""
    ctx = _Context(source)
    try:
        data = yaml.load(text, Loader=_LineLoader)  # a SafeLoader subclass: safe
    except _DuplicateKeyError as exc:
        raise ScenarioError(
            f"{source}, line {exc.line}: duplicate key {exc.key!r} (first on line {exc.first}); "
            "expected each key once"
        ) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{source}, line {mark.line + 1}, column {mark.column + 1}" if mark else source
        problem = getattr(exc, "problem", None) or str(exc)
        context = getattr(exc, "context", None)
        cmark = getattr(exc, "context_mark", None)
        if context and cmark is not None and (mark is None or cmark.line != mark.line):
            context = f"{context} (from line {cmark.line + 1})"
        detail = f"{context}, {problem}" if context else problem
        raise ScenarioError(f"{where}: invalid YAML: {detail}") from None
    if data is None:
        raise ScenarioError(f"{source}: the file is empty; expected a scenario mapping")
    sc = _Parser(ctx).scenario(data, default_name)
    return _validate(sc, ctx)


def load_scenario(name_or_path: str | os.PathLike[str]) -> Scenario:
    """A validated scenario by shipped name (``"paper"``, ``"head_on"``, ...) or YAML path.

    Raises:
        ScenarioError: unknown name, missing or unreadable file, or an invalid scenario.
    """
    if isinstance(name_or_path, os.PathLike) or _looks_like_path(str(name_or_path)):
        path = Path(name_or_path)
    else:
        name = str(name_or_path)
        shipped = shipped_path(name)
        if shipped is not None:
            path = shipped
        elif name in BUILTIN:
            return cast(Scenario, BUILTIN[name]())
        elif Path(name).is_file():
            path = Path(name)
        else:
            known = list_scenarios()
            raise ScenarioError(
                f"unknown scenario {name!r}{_suggest(name, known)} (shipped: "
                f"{', '.join(known)}; or give a path to a .yaml file)"
            )
    if not path.is_file():
        what = "is a directory" if path.is_dir() else "not found"
        raise ScenarioError(f"{path}: scenario file {what}; expected a YAML file")
    stat = path.stat()
    return _load_file(str(path), str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=64)
def _load_file(source: str, resolved: str, mtime_ns: int, size: int) -> Scenario:
    # Scenarios are immutable, so a file unchanged since the last load (same resolved path,
    # modification time and size) gives the same scenario: envs made in a loop parse it once.
    try:
        text = Path(resolved).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{source}: cannot read the scenario file ({exc})") from None
    return load_scenario_text(text, source=source, default_name=Path(source).stem)


# --- dumping: typed scenario -> YAML ----------------------------------------------------------
class _Flow(list):
    pass


class _FlowMap(dict):
    pass


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(
    _Flow, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True)
)
_Dumper.add_representer(
    _FlowMap, lambda d, v: d.represent_mapping("tag:yaml.org,2002:map", v, flow_style=True)
)


def _dump_value(v: Value) -> Any:
    if isinstance(v, Uniform):
        return _FlowMap(uniform=_Flow([float(v.low), float(v.high)]))
    return float(v)


def _dump_start(s: StartState | RelativeStart | StartChoice) -> dict[str, Any]:
    if isinstance(s, StartChoice):
        out: dict[str, Any] = {"choice": [_dump_start(o) for o in s.options]}
        if s.weights is not None:
            out["weights"] = _Flow(float(x) for x in s.weights)
        return out
    if isinstance(s, RelativeStart):
        return {
            "relative_to": s.reference,
            "t_cpa": _dump_value(s.t_cpa),
            "d_cpa": _dump_value(s.d_cpa),
            "approach_angle": _dump_value(s.approach_angle),
        }
    return {
        "x": _dump_value(s.x),
        "y": _dump_value(s.y),
        "psi": _dump_value(s.psi),
        "psi_relative_to_goal": bool(s.psi_relative_to_goal),
    }


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """Plain data of a scenario in the file format, every key written out."""
    aircraft = []
    for ac in sc.aircraft:
        aircraft.append(
            {
                "name": ac.name,
                "control": ac.control,
                "speed": float(ac.speed),
                "a_lat_max": float(ac.a_lat_max),
                "r_collision": float(ac.r_collision),
                "start": _dump_start(ac.start),
                "goal": None
                if ac.goal is None
                else {
                    "x": float(ac.goal.x),
                    "y": float(ac.goal.y),
                    "radius": float(ac.goal.radius),
                },
            }
        )
    r = sc.reward
    return {
        "version": FORMAT_VERSION,
        "name": sc.name,
        "description": sc.description,
        "airspace": {"width": float(sc.airspace.width), "height": float(sc.airspace.height)},
        "dt": float(sc.dt),
        "t_episode": float(sc.t_episode),
        "aircraft": aircraft,
        "reward": {
            f.name: (
                getattr(r, f.name)
                if f.name == "time_discount" or getattr(r, f.name) is None
                else float(getattr(r, f.name))
            )
            for f in fields(RewardParams)
        },
        "observation": {
            "normalise": bool(sc.observation.normalise),
            "heading_encoding": sc.observation.heading_encoding,
            "n_intruders": int(sc.observation.n_intruders),
        },
        "reward_mode": sc.reward_mode,
    }


def dump_scenario(sc: Scenario) -> str:
    """The scenario as YAML text; ``load_scenario_text(dump_scenario(sc)) == sc``."""
    body = yaml.dump(
        scenario_to_dict(sc),
        Dumper=_Dumper,
        sort_keys=False,
        allow_unicode=True,
        default_flow_style=False,
        width=100,
    )
    return f"# acas_marl scenario {sc.name!r} (format: docs/scenarios.md)\n{body}"


def save_scenario(sc: Scenario, path: str | os.PathLike[str]) -> Path:
    """Write the scenario to ``path`` as YAML (what a run directory keeps); return the path."""
    p = Path(path)
    try:
        p.write_text(dump_scenario(sc), encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot write the scenario file ({exc})") from None
    return p
