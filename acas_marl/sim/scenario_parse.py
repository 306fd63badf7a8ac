"""Scenario files, step 1: YAML text -> a typed :class:`~acas_marl.sim.scenario.Scenario`.

A safe YAML loader whose mappings and sequences remember their line numbers (and which rejects
duplicate keys), the error context that turns a key path into ``file, line N: path: message``,
and the parser from plain YAML data to the scenario dataclasses. Nothing in a file is ever
evaluated: :class:`LineLoader` is a ``yaml.SafeLoader``.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from dataclasses import fields
from typing import Any, NoReturn, get_args

import yaml

from acas_marl.errors import ScenarioError
from acas_marl.sim.authors_code import SWITCHES, AuthorsCode
from acas_marl.sim.limits import finite, show
from acas_marl.sim.scenario import (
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
    Scenario,
    StartChoice,
    StartState,
    TrafficCount,
    Turns,
    Uniform,
    Value,
)

#: The only format version this library reads and writes.
FORMAT_VERSION = 1

HEADING_ENCODINGS: tuple[str, ...] = get_args(HeadingEncoding)
INTRUDER_FEATURES: tuple[str, ...] = get_args(IntruderFeatures)
REWARD_MODES: tuple[str, ...] = get_args(RewardMode)

TOP_KEYS = (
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
    "authors_code",
    "traffic_count",
)
TRAFFIC_COUNT_KEYS = ("counts", "weights")
AIRCRAFT_KEYS = (
    "name",
    "control",
    "speed",
    "a_lat_max",
    "a_lat_max_g",
    "r_collision",
    "start",
    "goal",
    "turns",
)
TURNS_KEYS = ("max_rate", "interval", "rates")
STATE_KEYS = ("x", "y", "psi", "psi_relative_to_goal")
CHOICE_KEYS = ("choice", "weights")
RELATIVE_KEYS = ("relative_to", "t_cpa", "d_cpa", "approach_angle")
GOAL_KEYS = ("x", "y", "radius")
AIRSPACE_KEYS = tuple(f.name for f in fields(Airspace))
REWARD_KEYS = tuple(f.name for f in fields(RewardParams))
OBSERVATION_KEYS = tuple(f.name for f in fields(ObservationParams))


# --- the safe loader, with line numbers -------------------------------------------------------
class YamlMap(dict):
    """A YAML mapping that remembers the line of each key."""

    line: int = 0
    key_lines: dict[Any, int]


class YamlSeq(list):
    """A YAML sequence that remembers the line of each item."""

    line: int = 0
    item_lines: list[int]


class DuplicateKeyError(Exception):
    def __init__(self, key: Any, line: int, first: int) -> None:
        super().__init__(key, line, first)
        self.key, self.line, self.first = key, line, first


class LineLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` whose mappings and sequences carry line numbers (1-based) and
    which rejects duplicate keys (``safe_load`` silently keeps the last one)."""


def _construct_map(loader: LineLoader, node: yaml.MappingNode) -> YamlMap:
    loader.flatten_mapping(node)
    m = YamlMap()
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
            raise DuplicateKeyError(key, line, m.key_lines[key])
        m[key] = loader.construct_object(value_node, deep=True)
        m.key_lines[key] = line
    return m


def _construct_seq(loader: LineLoader, node: yaml.SequenceNode) -> YamlSeq:
    s = YamlSeq(loader.construct_object(child, deep=True) for child in node.value)
    s.line = node.start_mark.line + 1
    s.item_lines = [child.start_mark.line + 1 for child in node.value]
    return s


LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_map)
LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_seq)


# --- errors -----------------------------------------------------------------------------------
def _parent(path: str) -> str:
    cut = max(path.rfind("."), path.rfind("["))
    return path[:cut] if cut > 0 else ""


class Context:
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
        shown = path if path.isprintable() else repr(path)  # a key with a newline, say
        text = f"{where}: {shown or '(top level)'}: {message}"
        raise ScenarioError(" ".join(text.splitlines()))  # always one line


def found(value: Any) -> str:
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return show(value)  # null, true/false, a huge integer by its digits, a short repr


def suggest(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


# --- parsing: YAML data -> typed scenario -----------------------------------------------------
class Parser:
    def __init__(self, ctx: Context) -> None:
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
            self.fail(path, f"expected {what}, found {found(data)}")
        for key in data:
            if not isinstance(key, str):
                self.fail(path, f"keys must be strings, found the key {found(key)}")
        if isinstance(data, YamlMap):
            for key, line in data.key_lines.items():
                self.ctx.lines[self._join(path, key)] = line
        for key in data:
            if key not in allowed:
                self.fail(
                    self._join(path, key),
                    f"unknown key {key!r}{suggest(key, allowed)} "
                    f"(expected one of: {', '.join(allowed)})",
                )
        for key in required:
            if key not in data:
                self.fail(path, f"missing key {key!r} (required: {', '.join(required)})")
        return dict(data)

    def sequence(self, data: Any, path: str, what: str) -> list[Any]:
        if not isinstance(data, list):
            self.fail(path, f"expected {what}, found {found(data)}")
        if isinstance(data, YamlSeq):
            for i, line in enumerate(data.item_lines):
                self.ctx.lines[f"{path}[{i}]"] = line
        return list(data)

    def number(self, data: Any, path: str, unit: str = "") -> float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            self.fail(path, f"expected a number{unit and f' ({unit})'}, found {found(data)}")
        if not finite(data):  # inf, nan, or an integer too large for a float
            self.fail(path, f"expected a finite number, found {found(data)}")
        return float(data)

    def integer(self, data: Any, path: str) -> int:
        if isinstance(data, bool) or not isinstance(data, int):
            self.fail(path, f"expected an integer, found {found(data)}")
        return int(data)

    def boolean(self, data: Any, path: str) -> bool:
        if not isinstance(data, bool):
            self.fail(path, f"expected true or false, found {found(data)}")
        return data

    def string(self, data: Any, path: str) -> str:
        if not isinstance(data, str):
            self.fail(path, f"expected a string, found {found(data)}")
        return data

    def choice(self, data: Any, path: str, options: tuple[str, ...]) -> str:
        if not isinstance(data, str) or data not in options:
            hint = suggest(data, options) if isinstance(data, str) else ""
            self.fail(path, f"expected one of {', '.join(options)}, found {found(data)}{hint}")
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
                f"expected a number ({unit}) or {{uniform: [low, high]}}, found {found(data)}",
            )
        return self.number(data, path, unit)

    # -- sections ----------------------------------------------------------------------------
    def scenario(self, data: Any, default_name: str) -> Scenario:
        m = self.mapping(data, "", TOP_KEYS, ("version", "aircraft"), "a mapping of keys")
        version = m["version"]
        if isinstance(version, bool) or version != FORMAT_VERSION:
            self.fail(
                "version",
                f"unsupported version {found(version)}; expected {FORMAT_VERSION} (this "
                f"library reads version {FORMAT_VERSION} only)",
            )
        name = self.string(m.get("name", default_name), "name")
        if not name.strip():
            self.fail("name", "expected a non-empty string, found ''")
        kwargs: dict[str, Any] = {"name": name}
        if "description" in m:
            kwargs["description"] = self.string(m["description"], "description")
        if "airspace" in m:
            a = self.mapping(m["airspace"], "airspace", AIRSPACE_KEYS)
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
            kwargs["reward_mode"] = self.choice(m["reward_mode"], "reward_mode", REWARD_MODES)
        if "authors_code" in m:
            a = self.mapping(m["authors_code"], "authors_code", SWITCHES)
            kwargs["authors_code"] = AuthorsCode(
                **{k: self.boolean(v, f"authors_code.{k}") for k, v in a.items()}
            )
        if m.get("traffic_count") is not None:
            kwargs["traffic_count"] = self.traffic_count(m["traffic_count"])
        items = self.sequence(m["aircraft"], "aircraft", "a list of aircraft")
        if not items:
            self.fail("aircraft", "expected a list of at least one aircraft, found an empty list")
        kwargs["aircraft"] = tuple(self.aircraft(a, f"aircraft[{i}]") for i, a in enumerate(items))
        return Scenario(**kwargs)

    def reward(self, data: Any) -> RewardParams:
        m = self.mapping(data, "reward", REWARD_KEYS)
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

    def traffic_count(self, data: Any) -> TrafficCount:
        path = "traffic_count"
        m = self.mapping(data, path, TRAFFIC_COUNT_KEYS, ("counts",), "a mapping or null")
        c = self.sequence(m["counts"], f"{path}.counts", "a list of integers")
        if not c:
            self.fail(f"{path}.counts", "expected at least one count, found an empty list")
        counts = tuple(self.integer(v, f"{path}.counts[{i}]") for i, v in enumerate(c))
        weights = None
        if m.get("weights") is not None:
            w = self.sequence(m["weights"], f"{path}.weights", "a list of numbers")
            weights = tuple(self.number(v, f"{path}.weights[{i}]") for i, v in enumerate(w))
        return TrafficCount(counts=counts, weights=weights)

    def observation(self, data: Any) -> ObservationParams:
        m = self.mapping(data, "observation", OBSERVATION_KEYS)
        kwargs: dict[str, Any] = {}
        if "normalise" in m:
            kwargs["normalise"] = self.boolean(m["normalise"], "observation.normalise")
        if "heading_encoding" in m:
            kwargs["heading_encoding"] = self.choice(
                m["heading_encoding"], "observation.heading_encoding", HEADING_ENCODINGS
            )
        if "n_intruders" in m:
            kwargs["n_intruders"] = self.integer(m["n_intruders"], "observation.n_intruders")
        if "intruder_features" in m:
            kwargs["intruder_features"] = self.choice(
                m["intruder_features"], "observation.intruder_features", INTRUDER_FEATURES
            )
        for key, unit in (("speed_scale", "m/s, or null"), ("length_scale", "m, or null")):
            if m.get(key) is not None:
                kwargs[key] = self.number(m[key], f"observation.{key}", unit)
        return ObservationParams(**kwargs)

    def aircraft(self, data: Any, path: str) -> AircraftSpec:
        m = self.mapping(data, path, AIRCRAFT_KEYS, ("name", "control", "start"))
        kwargs: dict[str, Any] = {
            "name": self.string(m["name"], f"{path}.name"),
            "control": self.string(m["control"], f"{path}.control"),
            "start": self.start(m["start"], f"{path}.start"),
        }
        if "speed" in m:
            kwargs["speed"] = self.value(m["speed"], f"{path}.speed", "m/s")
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
            g = self.mapping(m["goal"], f"{path}.goal", GOAL_KEYS, ("x", "y"), "a mapping or null")
            kwargs["goal"] = Goal(
                **{k: self.number(v, f"{path}.goal.{k}", "m") for k, v in g.items()}
            )
        if m.get("turns") is not None:
            kwargs["turns"] = self.turns(m["turns"], f"{path}.turns")
        return AircraftSpec(**kwargs)

    def turns(self, data: Any, path: str) -> Turns:
        m = self.mapping(data, path, TURNS_KEYS, ("max_rate", "interval"), "a mapping or null")
        rates = None
        if m.get("rates") is not None:
            r = self.sequence(m["rates"], f"{path}.rates", "a list of turn rates (deg/s)")
            rates = tuple(self.number(v, f"{path}.rates[{i}]", "deg/s") for i, v in enumerate(r))
        return Turns(max_rate=self.number(m["max_rate"], f"{path}.max_rate", "deg/s"),
                     interval=self.number(m["interval"], f"{path}.interval", "s"), rates=rates)

    def start(self, data: Any, path: str, nested: bool = False) -> Any:
        if isinstance(data, Mapping) and "choice" in data and not nested:
            m = self.mapping(data, path, CHOICE_KEYS, ("choice",))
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
            m = self.mapping(data, path, RELATIVE_KEYS, RELATIVE_KEYS)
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
        m = self.mapping(data, path, STATE_KEYS, ("x", "y", "psi"))
        return StartState(
            x=self.value(m["x"], f"{path}.x", "m"),
            y=self.value(m["y"], f"{path}.y", "m"),
            psi=self.value(m["psi"], f"{path}.psi", "deg"),
            psi_relative_to_goal=self.boolean(
                m.get("psi_relative_to_goal", False), f"{path}.psi_relative_to_goal"
            ),
        )

