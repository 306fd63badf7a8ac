"""The run record: what a training run directory holds, and which scenario a policy needs.

A run directory written by ``acas-marl train``::

    RUN/config.json          scenario, hyperparameters, seed, command line, package versions
    RUN/scenario.yaml        the exact scenario the run trained on
    RUN/evaluations.csv      timesteps, mean/std reward, mean length, goal/collision/timeout
    RUN/best_model.zip       the policy with the best mean evaluation reward so far
    RUN/checkpoints/         ckpt_<timesteps>.zip every --checkpoint-freq steps and at the end
    RUN/final_model.zip      the policy after the last step
    RUN/state.json           progress (timesteps, best reward, evaluations) for --resume
    RUN/train_summary.json   wall time, steps/s, outcome of the run
    RUN/tb/                  TensorBoard log

A policy file is an SB3 ``.zip``; its record is whichever of these exists, in this order: a
sidecar ``NAME.yaml`` (the exact scenario, as the shipped policies have), the ``scenario.yaml``
of the run directory it lies in (``RUN/best_model.zip``) or above it
(``RUN/checkpoints/ckpt_*.zip``), a sidecar ``NAME.json`` or the run's ``config.json`` naming
the scenario and its ``env_kwargs``. :func:`resolve_policy` answers every command's question
"which file, and which scenario, decision interval and observation does it need?" in one place.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import platform
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from acas_marl import pretrained
from acas_marl.errors import UserError
from acas_marl.sim.policies import AVOIDERS, POLICIES
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import (
    apply_env_kwargs,
    load_scenario,
    resolve_scenario,
    save_scenario,
)
from acas_marl.sim.scenario_parse import HEADING_ENCODINGS
from acas_marl.version import __version__

CONFIG = "config.json"
STATE = "state.json"
SCENARIO = "scenario.yaml"
BEST_MODEL = "best_model.zip"
FINAL_MODEL = "final_model.zip"
#: A MAPPO / IPPO run's policies (acas_marl.training.mappo_run).
MAPPO_BEST = "best_policy.mappo.zip"
MAPPO_FINAL = "final_policy.mappo.zip"
CHECKPOINTS = "checkpoints"
EVALUATIONS = "evaluations.csv"
TRAIN_SUMMARY = "train_summary.json"
TENSORBOARD = "tb"

PolicyKind = Literal["baseline", "pretrained", "file", "scripted"]


# --- atomic writes ------------------------------------------------------------------------------
def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and
    ``os.replace``: a reader sees the old file or the new one, never a part."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json_atomic(path: Path, data: Any) -> None:
    """``data`` as indented JSON, atomically (:func:`write_bytes_atomic`)."""
    write_bytes_atomic(path, (json.dumps(data, indent=2, default=str) + "\n").encode())


def save_model_atomic(model: Any, path: Path) -> None:
    """``model.save`` to ``path`` atomically."""
    buf = io.BytesIO()
    model.save(buf)
    write_bytes_atomic(path, buf.getvalue())


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages a result depends on."""
    from importlib.metadata import PackageNotFoundError, version


    out = {"python": platform.python_version(), "acas_marl": __version__}
    for dist in ("stable-baselines3", "torch", "gymnasium", "pettingzoo", "numpy", "numba"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:  # pragma: no cover
            out[dist] = "not installed"
    return out


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except OSError as exc:
        raise UserError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    except (ValueError, RecursionError) as exc:  # RecursionError: nested too deeply
        raise UserError(f"{path}: not valid JSON ({str(exc)[:120]})") from None


# --- the run directory --------------------------------------------------------------------------
class RunDirectory:
    """The files of one training run (see the module docstring)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDirectory({str(self.path)!r})"

    def file(self, name: str) -> Path:
        return self.path / name

    @property
    def is_run(self) -> bool:
        """Whether the directory holds a run (its ``config.json``)."""
        return self.file(CONFIG).is_file()

    def config(self) -> dict[str, Any]:
        """The run's ``config.json``; UserError when it is missing or corrupt."""
        data = _read_json(self.file(CONFIG))
        if not isinstance(data, dict):
            raise UserError(f"{self.file(CONFIG)}: expected a JSON object")
        return data

    def state(self) -> dict[str, Any]:
        data = _read_json(self.file(STATE))
        if not isinstance(data, dict):
            raise UserError(f"{self.file(STATE)}: expected a JSON object")
        return data

    def write_config(self, data: Mapping[str, Any]) -> None:
        write_json_atomic(self.file(CONFIG), dict(data))

    def write_state(self, data: Mapping[str, Any]) -> None:
        write_json_atomic(self.file(STATE), dict(data))

    def write_summary(self, data: Mapping[str, Any]) -> None:
        write_json_atomic(self.file(TRAIN_SUMMARY), dict(data))

    def save_scenario(self, sc: Scenario) -> Path:
        """Write the exact scenario of the run (``scenario.yaml``)."""

        return save_scenario(sc, self.file(SCENARIO))

    def checkpoints(self) -> list[Path]:
        """The checkpoints, oldest first."""
        return sorted(self.file(CHECKPOINTS).glob("ckpt_*.zip"))

    def checkpoint_path(self, timesteps: int) -> Path:
        folder = self.file(CHECKPOINTS)
        folder.mkdir(exist_ok=True)
        return folder / f"ckpt_{timesteps:09d}.zip"

    def policy(self) -> Path:
        """The policy a user means by the run: its best model, else its final one, else its
        newest checkpoint (a run interrupted before any evaluation)."""
        for name in (BEST_MODEL, FINAL_MODEL, MAPPO_BEST, MAPPO_FINAL):
            if self.file(name).is_file():
                return self.file(name)
        ckpts = self.checkpoints()
        if ckpts:
            return ckpts[-1]
        raise UserError(f"{self.path}: the directory has no {BEST_MODEL}, {FINAL_MODEL}, "
                        f"{MAPPO_BEST}, {MAPPO_FINAL} or "
                        "checkpoint")

    def scenario(self) -> Scenario:
        """The exact scenario the run trained on: ``scenario.yaml``, else rebuilt from
        ``config.json`` (scenario name, ``env_kwargs``, heading encoding)."""
        if self.file(SCENARIO).is_file():
            return load_scenario(self.file(SCENARIO))
        config = self.config()
        name = config.get("scenario")
        if not isinstance(name, str):
            raise UserError(f"{self.file(CONFIG)}: no scenario recorded")
        return _from_record(name, config, f"{self.file(CONFIG)}")


def _from_record(name: str, record: Mapping[str, Any], where: str) -> Scenario:
    """A scenario rebuilt from a JSON record: its name, ``env_kwargs`` (top level or under
    ``hyperparams``) and ``heading_encoding``."""
    sc = resolve_scenario(name)
    hp = record.get("hyperparams")
    env_kwargs = record.get("env_kwargs", hp.get("env_kwargs") if isinstance(hp, dict) else None)
    sc = apply_env_kwargs(sc, env_kwargs, where=f"env_kwargs recorded in {where}")
    encoding = record.get("heading_encoding")
    if encoding in HEADING_ENCODINGS and encoding != sc.observation.heading_encoding:
        sc = sc.with_overrides(
            observation=dataclasses.replace(sc.observation, heading_encoding=encoding)
        )
    return sc


# --- policies and their scenarios -----------------------------------------------------------------
@dataclass(frozen=True)
class PolicyRecord:
    """A policy named on the command line, resolved.

    Attributes:
        kind: ``"baseline"`` (straight flight, no file), ``"pretrained"``, ``"file"`` or
            ``"scripted"`` (a scripted policy by short name: ``mvp``, ``vo``, ``mdp``,
            ``fly_to_goal``, ``straight``; no file).
        name: how reports name it (``"pretrained"``, the path given, the short name).
        path: the SB3 ``.zip``, or None for the baseline and scripted policies.
        scenario: the exact scenario it was trained on, when a record says so, else None.
        scenario_source: the file that record came from (for messages), or None.
    """

    kind: PolicyKind
    name: str
    path: Path | None = None
    scenario: Scenario | None = None
    scenario_source: str | None = None


def training_scenario(policy_path: Path) -> tuple[Scenario | None, str | None]:
    """The scenario the policy file ``policy_path`` was trained on, and where that was read:
    (None, None) when no record lies beside it (see the module docstring for the order)."""
    run_dirs = [policy_path.parent]
    if policy_path.parent.name == CHECKPOINTS:  # RUN/checkpoints/ckpt_*.zip
        run_dirs.append(policy_path.parent.parent)
    for cand in [policy_path.with_suffix(".yaml")] + [d / SCENARIO for d in run_dirs]:
        if cand.is_file():
            return load_scenario(cand), str(cand)
    for rec in [policy_path.with_suffix(".json")] + [d / CONFIG for d in run_dirs]:
        if not rec.is_file():
            continue
        try:
            meta = json.loads(rec.read_text())
        except (OSError, ValueError, RecursionError):
            continue
        if not isinstance(meta, dict):
            continue
        found = meta.get("scenario")
        if isinstance(found, dict):  # {"name": ..., "heading_encoding": ...}
            meta = {"heading_encoding": found.get("heading_encoding"), **meta}
            found = found.get("name") or found.get("scenario")
        if isinstance(found, str):
            return _from_record(found, meta, str(rec)), str(rec)
    return None, None


def resolve_policy(arg: str) -> PolicyRecord:
    """``--policy ARG`` of every command: ``baseline``, ``pretrained`` (or ``pretrained:NAME``,
    or a shipped NAME other than ``paper`` alone, e.g. ``paper-safe``),
    a scripted policy's short name (:data:`acas_marl.sim.policies.POLICIES`, ``AVOIDERS``), a
    run directory (its best model), or a ``.zip`` (the suffix may be left out).

    Raises:
        UserError: no such file, or a run directory without a model.
    """
    if arg == "baseline":
        return PolicyRecord("baseline", "baseline")
    if arg in POLICIES or arg in AVOIDERS:
        return PolicyRecord("scripted", arg)
    if arg != "paper" and arg in pretrained.available() and not Path(arg).exists():
        arg = f"pretrained:{arg}"  # a shipped policy by its own name: --policy paper-safe
    if arg == "pretrained" or arg.startswith("pretrained:"):

        name = arg.partition(":")[2] or "paper"
        p = pretrained.path(name)
        sc, source = training_scenario(p)
        return PolicyRecord("pretrained", arg, p, sc, source)
    p = Path(arg)
    if p.is_dir():
        p = RunDirectory(p).policy()
    elif not p.exists() and p.suffix != ".zip" and p.with_suffix(".zip").is_file():
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise UserError(f"policy file {arg!r} does not exist (give an SB3 .zip, a training run "
                        "directory, 'pretrained', 'baseline' or a scripted policy: "
                        f"{', '.join(sorted([*POLICIES, *AVOIDERS]))})")
    sc, source = training_scenario(p)
    return PolicyRecord("file", arg, p, sc, source)


def scenario_for(arg: str | None, policy: PolicyRecord | None = None) -> tuple[Scenario, str]:
    """The scenario a command runs, and how it was named: ``--scenario ARG`` when given, else
    the scenario the policy was trained on, else the paper's.

    Raises:
        UserError: ``ARG`` names no scenario, or an invalid one.
    """
    if arg is None and policy is not None and policy.scenario is not None:
        return policy.scenario, str(policy.scenario_source)
    name = arg if arg is not None else "paper"
    try:
        return resolve_scenario(name), name
    except UserError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"--scenario {name}: {exc}") from None


def apply_policy_settings(scenario: Scenario, policy: PolicyRecord) -> tuple[Scenario, str | None]:
    """``scenario`` flown as ``policy`` needs it: the decision interval ``dt`` and the
    observation settings (heading encoding, normalisation, intruders observed) the policy was
    trained with; the encounters, airspace, aircraft and episode length stay the scenario's.

    Returns:
        The scenario to fly, and a one-line description of what was changed (None if nothing).

    Raises:
        UserError: the scenario has more other aircraft than the policy observes (its
            ``observation.n_intruders``) and the policy was trained with no more aircraft than
            it observes: it would fly blind to some of them. A policy trained among more
            aircraft than it observes (the K most threatening) may fly any number.
    """
    own = policy.scenario
    if own is None:
        return scenario, None
    return flown_as(scenario, own, f"policy {policy.name!r}", str(policy.scenario_source))


def flown_as(scenario: Scenario, own: Scenario, who: str,
             source: str) -> tuple[Scenario, str | None]:
    """``scenario`` with the ``dt`` and observation settings of ``own``, the scenario a policy
    was trained on (:func:`apply_policy_settings`; ``who`` and ``source`` name the policy and
    where its settings come from in messages).

    Raises:
        UserError: as :func:`apply_policy_settings`.
    """
    k = own.observation.n_intruders
    m = len(scenario.aircraft) - 1
    # a policy trained seeing every other aircraft would fly blind to the unobserved ones; one
    # trained among more aircraft than it observes (the K most threatening) was not
    if m > k and len(own.aircraft) - 1 <= k:
        raise UserError(
            f"{who} observes {k} intruder(s) (observation.n_intruders = {k} in "
            f"{source}), but scenario {scenario.name!r} has {m} other aircraft; "
            f"use a policy trained with observation.n_intruders >= {m}"
        )
    changes: list[str] = []
    if own.dt != scenario.dt:
        changes.append(f"dt {scenario.dt:g} -> {own.dt:g} s")
    for f in dataclasses.fields(own.observation):
        a, b = getattr(scenario.observation, f.name), getattr(own.observation, f.name)
        if a != b:
            changes.append(f"observation.{f.name} {a} -> {b}")
    if not changes:
        return scenario, None
    t_episode = scenario.t_episode
    if abs(t_episode / own.dt - round(t_episode / own.dt)) > 1e-9:
        raise UserError(
            f"scenario {scenario.name!r}: t_episode = {t_episode:g} s is not a whole number of "
            f"the policy's decision interval dt = {own.dt:g} s"
        )
    flown = scenario.with_overrides(dt=own.dt, observation=own.observation)
    return flown, ", ".join(changes) + f" (from {source})"
