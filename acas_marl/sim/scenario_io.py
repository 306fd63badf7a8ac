"""Scenario files: load, validate and save scenarios as YAML (the format: ``docs/scenarios.md``).

    >>> from acas_marl.sim.scenario_io import load_scenario, dump_scenario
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

import functools
import os
import re
import sys
from collections.abc import Mapping
from dataclasses import fields
from importlib import resources
from pathlib import Path
from typing import Any, cast

import yaml

from acas_marl.errors import ScenarioError
from acas_marl.sim.authors_code import as_dict as authors_code_dict
from acas_marl.sim.limits import show
from acas_marl.sim.policies import code_trusted
from acas_marl.sim.scenario import (
    BUILTIN,
    RelativeStart,
    RewardParams,
    Scenario,
    StartChoice,
    StartState,
    Uniform,
    Value,
    paper,
)
from acas_marl.sim.scenario_parse import (
    FORMAT_VERSION,
    Context,
    DuplicateKeyError,
    LineLoader,
    Parser,
    suggest,
)
from acas_marl.sim.scenario_validate import validate, validate_scenario

__all__ = [
    "apply_env_kwargs",
    "dump_scenario",
    "list_scenarios",
    "load_scenario",
    "load_scenario_text",
    "resolve_scenario",
    "save_scenario",
    "scenario_to_dict",
    "shipped_path",
    "validate_scenario",
]

#: ``env_kwargs`` keys (hyperparameter files, policy records): scenario fields to override.
ENV_KWARGS = ("observation", "reward", "dt", "t_episode", "max_cycles", "reward_mode")

#: Package holding the shipped scenario files.
SHIPPED_PACKAGE = "acas_marl.scenarios"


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
    text: str, source: str = "<string>", default_name: str = "scenario",
    trust: bool | None = None,
) -> Scenario:
    """Parse and validate a scenario from YAML text; ``source`` names it in messages.

    ``trust``: allow ``control: module:Class`` to import its module (which runs its code);
    None (the default) trusts only when ``ACAS_MARL_TRUST_CODE=1`` is set
    (:func:`acas_marl.sim.policies.policy_class`).
    """
    ctx = Context(source)
    try:
        data = yaml.load(text, Loader=LineLoader)  # a SafeLoader subclass: safe
    except RecursionError:
        raise ScenarioError(
            f"{source}: invalid YAML: nested too deeply to read; expected a scenario mapping "
            "a few levels deep"
        ) from None
    except ValueError as exc:  # a constructor's int()/datetime() on a scalar it cannot take
        digits = re.search(rf"[0-9_]{{{sys.get_int_max_str_digits() or 4300},}}", text)
        if digits is not None:
            line = text.count("\n", 0, digits.start()) + 1
            raise ScenarioError(
                f"{source}, line {line}: invalid YAML: an integer of more than "
                f"{sys.get_int_max_str_digits()} digits; expected a number such as 40.0"
            ) from None
        raise ScenarioError(f"{source}: invalid YAML: cannot read a value ({exc})") from None
    except DuplicateKeyError as exc:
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
    sc = Parser(ctx).scenario(data, default_name)
    return validate(sc, ctx, trust)


def load_scenario(
    name_or_path: str | os.PathLike[str], trust: bool | None = None
) -> Scenario:
    """A validated scenario by shipped name (``"paper"``, ``"head_on"``, ...) or YAML path.

    Args:
        name_or_path: a shipped name, or the path of a YAML file.
        trust: allow ``control: module:Class`` to import its module, which runs that module's
            code; only for files you trust. None (the default): trusted only when
            ``ACAS_MARL_TRUST_CODE=1`` is set. Registered and installed policies
            (:func:`acas_marl.sim.policies.policy_class`) need no trust.

    Raises:
        ScenarioError: unknown name, missing or unreadable file, an invalid scenario, or a
            ``module:Class`` control without trust.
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
                f"unknown scenario {name!r}{suggest(name, known)} (shipped: "
                f"{', '.join(known)}; or give a path to a .yaml file)"
            )
    if not path.is_file():
        what = "is a directory" if path.is_dir() else "not found"
        raise ScenarioError(f"{path}: scenario file {what}; expected a YAML file")
    stat = path.stat()
    trusted = code_trusted(trust)
    return _load_file(str(path), str(path.resolve()), stat.st_mtime_ns, stat.st_size, trusted)


@functools.lru_cache(maxsize=64)
def _load_file(source: str, resolved: str, mtime_ns: int, size: int, trust: bool) -> Scenario:
    # Scenarios are immutable, so a file unchanged since the last load (same resolved path,
    # modification time and size) gives the same scenario: envs made in a loop parse it once.
    try:
        text = Path(resolved).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{source}: cannot read the scenario file ({exc})") from None
    return load_scenario_text(text, source=source, default_name=Path(source).stem, trust=trust)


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
                "speed": _dump_value(ac.speed),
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
        if ac.turns is not None:
            t = ac.turns
            aircraft[-1]["turns"] = {"max_rate": float(t.max_rate), "interval": float(t.interval)}
            if t.rates is not None:
                aircraft[-1]["turns"]["rates"] = _Flow(float(r) for r in t.rates)
    r = sc.reward
    out: dict[str, Any] = {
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
            "speed_scale": _optional(sc.observation.speed_scale),
            "length_scale": _optional(sc.observation.length_scale),
            "intruder_features": sc.observation.intruder_features,
        },
        "reward_mode": sc.reward_mode,
        "traffic_count": None
        if sc.traffic_count is None
        else {
            "counts": [int(n) for n in sc.traffic_count.counts],
            "weights": None
            if sc.traffic_count.weights is None
            else [float(w) for w in sc.traffic_count.weights],
        },
    }
    if sc.authors_code.any:  # written only when set, so other scenarios' files are unchanged
        out["authors_code"] = authors_code_dict(sc.authors_code)
    return out


def _optional(v: float | None) -> float | None:
    return None if v is None else float(v)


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


def resolve_scenario(
    scenario: Scenario | str | os.PathLike[str] | None,
    overrides: Mapping[str, Any] | None = None,
    trust: bool | None = None,
) -> Scenario:
    """A validated :class:`Scenario` from an object, a built-in or shipped name, or a YAML
    path, with ``overrides`` (``Scenario.with_overrides``: ``dt``, ``max_cycles``, ...) applied.

    Every scenario gets the checks a file gets (:func:`validate_scenario`), after its
    overrides, so ``parallel_env(dt=20.0)`` is refused like ``dt: 20.0`` in a file.

    Raises:
        ScenarioError: an invalid scenario or override (``UnknownOverrideError``, also a
            ``TypeError``, for a name that is no scenario field).
    """
    if scenario is None:
        sc = paper()
    elif isinstance(scenario, Scenario):
        sc = scenario if overrides else validate_scenario(scenario, trust=trust)
    elif isinstance(scenario, (str, os.PathLike)):
        sc = load_scenario(scenario, trust=trust)
    else:
        raise ScenarioError(
            f"scenario must be a Scenario, a name or a path, found {type(scenario).__name__}"
        )
    if not overrides:
        return sc
    changed = sc.with_overrides(**overrides)
    shown = ", ".join(f"{k}={show(v)}" for k, v in overrides.items())
    return validate_scenario(changed, f"scenario {sc.name!r} with overrides ({shown})", trust)


def apply_env_kwargs(sc: Scenario, env_kwargs: Any, where: str = "env_kwargs") -> Scenario:
    """``sc`` with the fields of a hyperparameter file's ``env_kwargs`` replaced, validated
    like a scenario file (:func:`validate_scenario`); ``where`` names them in messages."""
    if env_kwargs is None:
        return sc
    if not isinstance(env_kwargs, Mapping):
        raise ScenarioError(f"{where} must be a mapping, got {show(env_kwargs)}")
    unknown = sorted(show(k) for k in env_kwargs if k not in ENV_KWARGS)
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {unknown}; valid: {list(ENV_KWARGS)}")
    for key in ("observation", "reward"):
        if key in env_kwargs and not isinstance(env_kwargs[key], Mapping):
            raise ScenarioError(f"{where}.{key} must be a mapping of "
                                f"{type(getattr(sc, key)).__name__} fields")
    try:
        changed = sc.with_overrides(**env_kwargs)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    return validate_scenario(changed, f"{where}: scenario {sc.name!r}")
