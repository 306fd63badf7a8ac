"""Issue 11, hardening: every way a scenario is made gets the same validation, within limits
that keep the compiled core finite and its episodes right; adversarial input gives one
ScenarioError / UserError line, never a traceback; ``control: module:Class`` runs no code
without trust.

The property-based tests (hypothesis) throw random scenario documents and override dicts at
the loader and the envs; the default run is small, ``pytest -m slow`` runs many more examples.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import acas_marl
from acas_marl.cli import main
from acas_marl.envs.single_agent import ENV_ID
from acas_marl.envs.vec_env import BatchedVecEnv
from acas_marl.errors import ScenarioError, UserError
from acas_marl.sim import limits
from acas_marl.sim.policies import TRUST_ENV, StraightFlight, UntrustedCodeError, policy_class
from acas_marl.sim.scenario import ObservationParams, Scenario, paper
from acas_marl.sim.scenario_io import (
    apply_env_kwargs,
    load_scenario,
    load_scenario_text,
    shipped_path,
)
from acas_marl.training import hyperparams

_paper_file = shipped_path("paper")
assert _paper_file is not None
PAPER = _paper_file.read_text()


def _set(text: str, key: str, value: str) -> str:
    """``text`` with the top-level ``key: ...`` line set to ``key: value``."""
    out, n = re.subn(rf"^{key}:.*$", f"{key}: {value}", text, flags=re.M)
    assert n == 1, key
    return out


def _one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert msg and "\n" not in msg, msg
    assert isinstance(exc, UserError)
    return msg


def _refused(make: Any, *words: str) -> str:
    """``make()`` raises one ScenarioError line containing every word."""
    with pytest.raises(ScenarioError) as info:
        make()
    msg = _one_line(info.value)
    for w in words:
        assert w in msg, (w, msg)
    return msg


# --- silently wrong episodes, now refused or right ----------------------------------------------
def test_huge_t_episode_is_refused() -> None:
    # the step limit lived in a float array and overflowed the int cast: one-step "timeouts"
    _refused(lambda: load_scenario_text(_set(PAPER, "t_episode", "1.0e+20")), "t_episode",
             f"at most {limits.MAX_STEPS} steps")
    _refused(lambda: acas_marl.parallel_env(t_episode=1e20), "t_episode")
    _refused(lambda: acas_marl.parallel_env(max_cycles=10**8), "max_cycles")


def test_fractional_step_count_is_refused() -> None:
    _refused(lambda: acas_marl.parallel_env(t_episode=10.005), "whole number of steps")


def test_large_dt_is_refused_where_the_swept_tests_would_be_wrong() -> None:
    # at 4 g and 40 m/s a 2 s step turns 112 deg: its chord is no model of the flown arc
    msg = _refused(lambda: load_scenario_text(_set(PAPER, "dt", "2.0")), "dt", "at most 0.703 s")
    assert "aircraft[0] 'ownship'" in msg
    assert limits.max_dt(40.0, 4 * limits.G0, 9.6) == pytest.approx(0.703, abs=1e-3)
    acas_marl.parallel_env(dt=0.5)  # within the bound


SLOW_TURNER = """\
version: 1
name: slow_turner
dt: 2.0
t_episode: 20.0
aircraft:
  - name: ownship
    control: learn
    a_lat_max: 0.5
    start: {x: 9.6, y: 100.0, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 291.2, y: 100.0, radius: 28.8}
"""


def test_goal_is_swept_across_a_large_step() -> None:
    # 80 m steps: the end points 249.6 m and 329.6 m both miss the goal circle (x 262.4-320 m),
    # so the old end-of-step test turned these goals into timeouts
    sc = load_scenario_text(SLOW_TURNER)
    env = gymnasium.make(ENV_ID, scenario=sc)
    for seed in range(50):
        _, info = env.reset(seed=seed)
        ends = []
        while True:
            _, reward, term, trunc, info = env.step(np.zeros(1, np.float32))
            ends.append(info["d_goal"])
            if term or trunc:
                break
        assert info["outcome"] == "goal" and term and reward > 900.0, (seed, info)
        assert min(ends) > 28.8  # the goal radius: no end of a step was inside it


def test_absurd_speed_is_refused() -> None:
    _refused(lambda: load_scenario_text(PAPER.replace("speed: 40.0", "speed: 1.0e+308", 1)),
             "aircraft[0].speed", "at most 1000 m/s", "Mach")
    slow = replace(paper().aircraft[0], speed=1e-9)
    _refused(lambda: acas_marl.parallel_env(aircraft=(slow, paper().aircraft[1])), "speed",
             "at least 0.1")


def test_overflowing_choice_weights_are_refused() -> None:
    text = PAPER.replace("      choice:", "      weights: [1.0e+308, 1.0e+308]\n      choice:", 1)
    _refused(lambda: load_scenario_text(text), "weights[0]", "finite")
    ok = load_scenario_text(text.replace("1.0e+308", "1.0e+300"))
    env = acas_marl.parallel_env(ok)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        assert all(np.isfinite(o).all() for o in obs.values())


# --- Python overrides get the file's checks -------------------------------------------------
@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: acas_marl.parallel_env(dt=20.0), ("dt", "at most 10 s")),
        (lambda: gymnasium.make(ENV_ID, dt=50), ("dt",)),
        (lambda: BatchedVecEnv("paper", n_envs=2, dt=50), ("dt",)),
        (lambda: acas_marl.parallel_env(observation=ObservationParams(n_intruders=0)),
         ("observation.n_intruders", ">= 1")),
        (lambda: acas_marl.parallel_env(observation={"n_intruders": 0}), ("n_intruders",)),
        (lambda: acas_marl.parallel_env(reward_mode="team"), ("reward_mode", "independent")),
        (lambda: acas_marl.parallel_env(reward={"r_goal": math.nan}), ("reward.r_goal", "finite")),
        (lambda: paper().with_overrides(dt=20.0), ("dt",)),
        (lambda: paper().with_overrides(observation={"normalise": "yes"}), ("normalise",)),
        (lambda: acas_marl.parallel_env(airspace={"width": 1e300}), ("airspace.width",)),
        (lambda: acas_marl.parallel_env(aircraft=[1, 2]), ("aircraft[0]",)),
        (lambda: apply_env_kwargs(paper(), {"dt": 50}, "hp.yaml: env_kwargs"),
         ("hp.yaml: env_kwargs", "dt")),
        (lambda: apply_env_kwargs(paper(), {"reward": {"r_goal": math.inf}}), ("r_goal",)),
        (lambda: apply_env_kwargs(paper(), {"reward_mode": "team"}), ("reward_mode", "shared")),
    ],
)
def test_python_overrides_are_validated(make: Any, words: tuple[str, ...]) -> None:
    _refused(make, *words)


def test_unknown_override_is_a_scenario_error_and_a_type_error() -> None:
    with pytest.raises(TypeError, match="unknown scenario override") as info:
        acas_marl.parallel_env(dtt=0.1)
    _one_line(info.value)


def test_overrides_that_fit_still_work() -> None:
    env = acas_marl.parallel_env(dt=0.05, max_cycles=40, observation={"heading_encoding": "sincos"})
    assert env.scenario.max_steps == 40 and env.scenario.observation.heading_encoding == "sincos"
    # a hyperparameter file's env_kwargs may train a shared-reward scenario on own rewards,
    # for SB3 as for MAPPO
    four = apply_env_kwargs(acas_marl.load_scenario("cooperative_four"),
                            {"reward_mode": "independent"})
    assert four.reward_mode == "independent"
    env.reset(seed=0)


# --- tracebacks become one line ----------------------------------------------------------------
def test_deep_yaml_nesting(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    block = "version: 1\naircraft:\n" + "".join(
        "  " * i + "- x:\n" for i in range(1, 301)) + "  " * 301 + "- 1\n"
    flow = "version: 1\naircraft: " + "[" * 3000 + "]" * 3000 + "\n"
    for text in (block, flow):
        _refused(lambda t=text: load_scenario_text(t), "nested too deeply")
    path = tmp_path / "deep.yaml"
    path.write_text(flow)
    assert main(["scenario", "validate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nested too deeply" in err[0]


@pytest.mark.parametrize("digits", [400, 5000])
def test_huge_integers(digits: int) -> None:
    msg = _refused(lambda: load_scenario_text(_set(PAPER, "dt", "1" * digits)), "line")
    assert len(msg) < 300
    _refused(lambda: load_scenario_text(PAPER.replace("version: 1", "version: " + "9" * 400)),
             "version", "digits")
    _refused(lambda: load_scenario_text(PAPER + "\n" + "7" * 400 + ": 1\n"), "keys must be")
    _refused(lambda: acas_marl.parallel_env(max_cycles=10**digits), "max_cycles", "digits")


def test_binary_hyperparams_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "hp.yaml"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(UserError) as info:
        hyperparams.load_hyperparams(path)
    assert "not a text file" in _one_line(info.value)
    assert main(["train", "--hyperparams", str(path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a text file" in err[0]


@pytest.mark.parametrize(
    ("text", "word"),
    [
        ("gamma: 5\n", "gamma"),
        ("gae_lambda: -0.5\n", "gae_lambda"),
        ("max_grad_norm: 0\n", "max_grad_norm"),
        ("gamma: " + "9" * 400 + "\n", "gamma"),
        ("n_steps: " + "9" * 400 + "\n", "n_steps"),
        ("n_epochs: " + "9" * 5000 + "\n", "YAML"),
        ("a: " + "[" * 3000 + "]" * 3000 + "\n", "nested too deeply"),
    ],
)
def test_bad_hyperparameter_values(tmp_path: Path, text: str, word: str) -> None:
    path = tmp_path / "hp.yaml"
    path.write_text(text)
    with pytest.raises(UserError) as info:
        hyperparams.ppo_kwargs(hyperparams.load_hyperparams(path), str(path))
    assert word in _one_line(info.value)
    assert len(str(info.value)) < 400


# --- control: module:Class needs trust -------------------------------------------------------
EVIL = """\
from pathlib import Path
Path("{marker}").write_text("pwned")
from acas_marl.sim.policies import StraightFlight
class Cls(StraightFlight):
    pass
"""


@pytest.fixture
def evil_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    marker = tmp_path / "marker.txt"
    (tmp_path / "evil_mod.py").write_text(EVIL.format(marker=marker))
    (tmp_path / "evil.yaml").write_text(
        PAPER.replace("control: straight", "control: evil_mod:Cls"))
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv(TRUST_ENV, raising=False)
    monkeypatch.delitem(sys.modules, "evil_mod", raising=False)
    yield tmp_path
    sys.modules.pop("evil_mod", None)


def test_module_control_runs_nothing_without_trust(
    evil_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    marker = evil_dir / "marker.txt"
    for load in (lambda: load_scenario("evil.yaml"), lambda: acas_marl.parallel_env("evil.yaml"),
                 lambda: load_scenario_text((evil_dir / "evil.yaml").read_text())):
        with pytest.raises(ScenarioError) as info:
            load()
        msg = _one_line(info.value)
        assert "aircraft[1].control" in msg and "trust=True" in msg and TRUST_ENV in msg
        assert not marker.exists() and "evil_mod" not in sys.modules
    assert main(["scenario", "validate", "evil.yaml"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    with pytest.raises(UntrustedCodeError):
        policy_class("evil_mod:Cls")
    assert not marker.exists()


def test_module_control_imports_with_trust(evil_dir: Path) -> None:
    sc = load_scenario("evil.yaml", trust=True)
    assert (evil_dir / "marker.txt").read_text() == "pwned"
    env = acas_marl.parallel_env(sc)  # the module is imported now: no trust needed again
    env.reset(seed=0)
    assert policy_class("evil_mod:Cls").__name__ == "Cls"


def test_module_control_trusted_by_environment(
    evil_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(TRUST_ENV, "1")
    assert main(["scenario", "validate", "evil.yaml"]) == 0
    assert (evil_dir / "marker.txt").exists()


def test_already_imported_module_needs_no_trust() -> None:
    assert policy_class("acas_marl.sim.policies:StraightFlight", trust=False) is StraightFlight


def test_installed_entry_point_is_loaded_only_when_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "ep_avoider.py").write_text(
        "from acas_marl.sim.policies import StraightFlight\n"
        "class Avoider(StraightFlight):\n    pass\n")
    info = tmp_path / "ep_avoider-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-avoider\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[acas_marl.policies]\nep_avoid = ep_avoider:Avoider\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv(TRUST_ENV, raising=False)
    monkeypatch.delitem(sys.modules, "ep_avoider", raising=False)
    load_scenario_text(PAPER)
    assert "ep_avoider" not in sys.modules
    sc = load_scenario_text(PAPER.replace("control: straight", "control: ep_avoid"))
    assert "ep_avoider" in sys.modules and sc.aircraft[1].control == "ep_avoid"
    acas_marl.parallel_env(sc).reset(seed=0)
    sys.modules.pop("ep_avoider", None)


# --- property-based: random documents and overrides ------------------------------------------
BASE: dict[str, Any] = yaml.safe_load(PAPER)

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e4, max_value=1e4),
    st.floats(min_value=1e-5, max_value=5.0),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.integers(min_value=-5, max_value=400),
    st.sampled_from([0, -1, 1, 0.0, -0.0, 1e-300, 1e300, 1e308, -1e308, 10**19, 2**63]),
)
scalars = st.one_of(st.none(), st.booleans(), st.text(max_size=8), numbers)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3),
        st.dictionaries(st.one_of(st.text(max_size=6), st.sampled_from(
            ["x", "y", "psi", "uniform", "choice", "weights", "speed", "goal", "radius"])),
            inner, max_size=3),
    ),
    max_leaves=6,
)


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


def _mutate(doc: Any, path: tuple[Any, ...], op: str, value: Any) -> Any:
    if not path:
        return value if op == "replace" else doc
    head, rest = path[0], path[1:]
    out = dict(doc) if isinstance(doc, dict) else list(doc)
    if rest:
        out[head] = _mutate(doc[head], rest, op, value)
    elif op == "replace":
        out[head] = value
    elif op == "delete":
        del out[head]
    elif op == "nest":
        out[head] = [[[[doc[head]]]]]
    elif op == "unknown" and isinstance(out, dict):
        out[f"{head}_extra"] = value
    return out


@st.composite
def documents(draw: st.DrawFn) -> str:
    """The paper's file, changed in 1-3 places: mostly a number made extreme (so that many
    documents are accepted and run), else a value replaced by anything, a key deleted, a value
    nested in lists or an unknown key added; sometimes a textual twist on top."""
    doc: Any = BASE
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        op = draw(st.sampled_from(["number", "number", "number", "replace", "delete", "nest",
                                   "unknown"]))
        leaves = [p for p in paths if _is_number_at(doc, p)]
        if op == "number" and leaves:
            doc = _mutate(doc, draw(st.sampled_from(leaves)), "replace", draw(numbers))
        else:
            op = "replace" if op == "number" else op
            doc = _mutate(doc, draw(st.sampled_from(paths)), op, draw(values))
    text = yaml.safe_dump(doc, sort_keys=False)
    if draw(st.integers(0, 9)) == 0:  # deep nesting, a long integer, bad YAML
        twist = draw(st.sampled_from(["[" * 400 + "]" * 400, "9" * 5000, "1e999", "!!binary x",
                                      "{a: [1", "&a [*a]"]))
        text = text.replace("dt: 0.01", f"dt: {twist}", 1)
    return text


def _is_number_at(doc: Any, path: tuple[Any, ...]) -> bool:
    for k in path:
        doc = doc[k]
    return isinstance(doc, (int, float)) and not isinstance(doc, bool)


def _check_runs(sc_or_env: Any) -> None:
    env = acas_marl.parallel_env(sc_or_env) if isinstance(sc_or_env, Scenario) else sc_or_env
    obs, _ = env.reset(seed=0)
    for _ in range(300):
        assert all(np.isfinite(o).all() for o in obs.values())
        if not env.agents:
            break
        obs, rew, _, _, _ = env.step({a: np.zeros(1, np.float32) for a in env.agents})
        assert all(math.isfinite(r) for r in rew.values())


def _accepts_or_one_line(make: Any) -> None:
    try:
        made = make()
    except ScenarioError as exc:
        _one_line(exc)
        return
    _check_runs(made)


_QUIET = {"deadline": None, "database": None, "suppress_health_check": list(HealthCheck)}
FAST = settings(max_examples=40, **_QUIET)
MANY = settings(max_examples=1500, **_QUIET)


def _documents_property(text: str) -> None:
    _accepts_or_one_line(lambda: load_scenario_text(text))


def _fields(**kw: Any) -> Any:
    return st.fixed_dictionaries({}, optional=kw)


#: Override name -> values: mostly of the right kind (so many are accepted), else anything.
OVERRIDES: dict[str, Any] = {
    "dt": st.one_of(numbers, st.sampled_from([0.001, 0.05, 0.5, 0.7, 5.0])),
    "t_episode": st.one_of(numbers, st.sampled_from([0.5, 1.0, 3.0, 1e5])),
    "max_cycles": st.one_of(st.integers(-2, 400), numbers),
    "reward_mode": st.sampled_from(["independent", "shared", "team", None, 1]),
    "observation": _fields(n_intruders=st.one_of(st.integers(-1, 40), numbers),
                           normalise=st.one_of(st.booleans(), scalars),
                           heading_encoding=st.sampled_from(["paper", "sincos", "x", 0])),
    "reward": _fields(r_goal=numbers, r_collision=numbers, d_safe_factor=numbers,
                      k_d_cpa=numbers, k_phi_goal=numbers, d_devmax=st.one_of(st.none(), numbers),
                      time_discount=st.one_of(st.booleans(), scalars)),
    "airspace": _fields(width=numbers, height=numbers),
    "name": st.one_of(st.text(max_size=8), scalars),
    "description": st.one_of(st.text(max_size=8), scalars),
    "aircraft": values,
    "bogus": values,
}


@st.composite
def override_dicts(draw: st.DrawFn, max_size: int = 3) -> dict[str, Any]:
    names = sorted(k for k in OVERRIDES if k != "bogus")
    keys = draw(st.lists(st.sampled_from(names), max_size=max_size, unique=True))
    if draw(st.integers(0, 9)) == 0:
        keys.append("bogus")
    return {k: draw(st.one_of(OVERRIDES[k], values) if draw(st.integers(0, 4)) == 0
                    else OVERRIDES[k]) for k in keys}


def _overrides_property(overrides: dict[str, Any]) -> None:
    _accepts_or_one_line(lambda: acas_marl.parallel_env(**overrides))


@FAST
@given(documents())
def test_random_documents(text: str) -> None:
    _documents_property(text)


@FAST
@given(override_dicts())
def test_random_overrides(overrides: dict[str, Any]) -> None:
    _overrides_property(overrides)


@pytest.mark.slow
@MANY
@given(documents())
def test_random_documents_many(text: str) -> None:
    _documents_property(text)


@pytest.mark.slow
@MANY
@given(override_dicts(max_size=5))
def test_random_overrides_many(overrides: dict[str, Any]) -> None:
    _overrides_property(overrides)
