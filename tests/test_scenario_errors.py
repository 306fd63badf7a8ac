"""Broken scenario files: each gives one ScenarioError naming the file, line, key path, what was
found and what was expected; the CLI prints that message and exits with status 2."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from acas_marl.cli import main
from acas_marl.errors import ScenarioError, UserError
from acas_marl.sim.scenario import Uniform, paper
from acas_marl.sim.scenario_io import (
    list_scenarios,
    load_scenario,
    load_scenario_text,
    validate_scenario,
)

#: A valid scenario; each case below breaks one thing in it (line numbers refer to this text).
BASE = """\
version: 1
name: base
airspace: {width: 320.0, height: 200.0}
dt: 0.01
t_episode: 10.0
aircraft:
  - name: ownship
    control: learn
    speed: 40.0
    start: {x: 9.6, y: 100.0, psi: {uniform: [-3.0, 3.0]}, psi_relative_to_goal: true}
    goal: {x: 291.2, y: 100.0, radius: 28.8}
  - name: traffic_0
    control: straight
    speed: 40.0
    r_collision: 9.6
    start:
      x: 310.4
      y: 190.4
      psi: {uniform: [185.0, 245.0]}
observation:
  n_intruders: 1
"""

# (id, text to replace in BASE, replacement, exact message with {file} for the file's path)
CASES: list[tuple[str, str, str, str]] = [
    (
        "yaml_syntax",
        "name: base",
        "name: base: x",
        "{file}, line 2, column 11: invalid YAML: mapping values are not allowed here",
    ),
    (
        "yaml_unclosed_flow",
        "dt: 0.01",
        "dt: [0.01",
        "{file}, line 5, column 10: invalid YAML: while parsing a flow sequence (from line 4), "
        "expected ',' or ']', but got ':'",
    ),
    (
        "duplicate_yaml_key",
        "dt: 0.01\n",
        "dt: 0.01\ndt: 0.02\n",
        "{file}, line 5: duplicate key 'dt' (first on line 4); expected each key once",
    ),
    (
        "empty_file",
        BASE,
        "# nothing here\n",
        "{file}: the file is empty; expected a scenario mapping",
    ),
    (
        "top_level_list",
        BASE,
        "- 1\n- 2\n",
        "{file}: (top level): expected a mapping of keys, found a list of 2",
    ),
    (
        "unsupported_version",
        "version: 1",
        "version: 2",
        "{file}, line 1: version: unsupported version 2; expected 1 (this library reads "
        "version 1 only)",
    ),
    (
        "unknown_top_key",
        "t_episode: 10.0",
        "t_epsiode: 10.0",
        "{file}, line 5: t_epsiode: unknown key 't_epsiode'; did you mean 't_episode'? "
        "(expected one of: version, name, description, airspace, dt, t_episode, aircraft, "
        "reward, observation, reward_mode, authors_code, traffic_count)",
    ),
    (
        "unknown_aircraft_key",
        "    speed: 40.0\n    r_collision",
        "    sped: 40.0\n    r_collision",
        "{file}, line 14: aircraft[1].sped: unknown key 'sped'; did you mean 'speed'? "
        "(expected one of: name, control, speed, a_lat_max, a_lat_max_g, r_collision, start, "
        "goal, turns)",
    ),
    (
        "missing_control",
        "    control: learn\n",
        "",
        "{file}, line 7: aircraft[0]: missing key 'control' (required: name, control, start)",
    ),
    (
        "speed_wrong_type",
        "    speed: 40.0\n    start",
        "    speed: fast\n    start",
        "{file}, line 9: aircraft[0].speed: expected a number (m/s) or {{uniform: [low, high]}}, "
        "found 'fast'",
    ),
    (
        "speed_bool",
        "    speed: 40.0\n    start",
        "    speed: true\n    start",
        "{file}, line 9: aircraft[0].speed: expected a number (m/s) or {{uniform: [low, high]}}, "
        "found true",
    ),
    (
        "speed_zero",
        "    speed: 40.0\n    r_collision",
        "    speed: 0\n    r_collision",
        "{file}, line 14: aircraft[1].speed: expected a positive number (m/s), found 0.0",
    ),
    (
        "radius_negative",
        "r_collision: 9.6",
        "r_collision: -9.6",
        "{file}, line 15: aircraft[1].r_collision: expected a positive number (m), found -9.6",
    ),
    (
        "goal_radius_zero",
        "radius: 28.8",
        "radius: 0.0",
        "{file}, line 11: aircraft[0].goal.radius: expected a positive number (m), found 0.0",
    ),
    (
        "dt_zero",
        "dt: 0.01",
        "dt: 0",
        "{file}, line 4: dt: expected a positive number (s), found 0.0",
    ),
    (
        "t_episode_negative",
        "t_episode: 10.0",
        "t_episode: -10.0",
        "{file}, line 5: t_episode: expected a positive number (s), found -10.0",
    ),
    (
        "airspace_width_zero",
        "width: 320.0",
        "width: 0.0",
        "{file}, line 3: airspace.width: expected a positive number (m), found 0.0",
    ),
    (
        "range_min_gt_max",
        "psi: {uniform: [185.0, 245.0]}",
        "psi: {uniform: [245.0, 185.0]}",
        "{file}, line 19: aircraft[1].start.psi.uniform: expected [low, high] with "
        "low <= high, found [245.0, 185.0]",
    ),
    (
        "range_three_numbers",
        "psi: {uniform: [185.0, 245.0]}",
        "psi: {uniform: [185.0, 200.0, 245.0]}",
        "{file}, line 19: aircraft[1].start.psi.uniform: expected a list [low, high] of "
        "2 numbers, found 3",
    ),
    (
        "goal_outside",
        "goal: {x: 291.2",
        "goal: {x: 391.2",
        "{file}, line 11: aircraft[0].goal.x: goal outside the airspace: found x = 391.2, "
        "expected within [0, 320.0] m",
    ),
    (
        "start_range_outside",
        "      x: 310.4",
        "      x: {uniform: [300.0, 340.0]}",
        "{file}, line 17: aircraft[1].start.x.uniform: start outside the airspace: found "
        "x = [300.0, 340.0], expected the whole range within [0, 320.0] m",
    ),
    (
        "starts_overlap",
        "      x: 310.4\n      y: 190.4",
        "      x: {uniform: [20.0, 40.0]}\n      y: 100.0",
        "{file}, line 16: aircraft[1].start: start region can put 'traffic_0' within "
        "10.4 m of 'ownship' (aircraft[0].start); expected every start at least the sum of "
        "their collision radii, 19.2 m, apart",
    ),
    (
        "duplicate_names",
        "name: traffic_0",
        "name: ownship",
        "{file}, line 12: aircraft[1].name: duplicate aircraft name 'ownship' (also "
        "aircraft[0]); expected unique names",
    ),
    (
        "unknown_policy",
        "control: straight",
        "control: stright",
        "{file}, line 13: aircraft[1].control: unknown policy 'stright': use one of "
        "['fly_to_goal', 'mdp', 'mvp', 'straight', 'turns', 'vo'] or an import path "
        "'module:Class'; did you mean "
        "'straight'? (expected 'learn', a scripted policy or an importable module:Class)",
    ),
    (
        "policy_module_missing",
        "control: straight",
        "control: no_such_module_xyz:Policy",
        "{file}, line 13: aircraft[1].control: policy 'no_such_module_xyz:Policy': cannot "
        "import module 'no_such_module_xyz' (No module named 'no_such_module_xyz') (expected "
        "'learn', a scripted policy or an importable module:Class)",
    ),
    (
        "policy_class_missing",
        "control: straight",
        "control: acas_marl.sim.policies:NoSuchPolicy",
        "{file}, line 13: aircraft[1].control: policy 'acas_marl.sim.policies:NoSuchPolicy': "
        "module 'acas_marl.sim.policies' has no 'NoSuchPolicy' (expected 'learn', a scripted "
        "policy or an importable module:Class)",
    ),
    (
        "fly_to_goal_without_goal",
        "control: straight",
        "control: fly_to_goal",
        "{file}, line 13: aircraft[1].control: 'fly_to_goal' flies to a goal, found "
        "goal: null; expected a goal",
    ),
    (
        "psi_relative_without_goal",
        "    goal: {x: 291.2, y: 100.0, radius: 28.8}\n",
        "",
        "{file}, line 10: aircraft[0].start.psi_relative_to_goal: found true for an aircraft "
        "with goal: null; expected a goal to aim at",
    ),
    (
        "n_intruders_zero",
        "n_intruders: 1",
        "n_intruders: 0",
        "{file}, line 21: observation.n_intruders: expected an integer >= 1 (intruders "
        "observed), found 0",
    ),
    (
        "heading_encoding_typo",
        "  n_intruders: 1",
        "  n_intruders: 1\n  heading_encoding: sin_cos",
        "{file}, line 22: observation.heading_encoding: expected one of paper, sincos, ego, found "
        "'sin_cos'; did you mean 'sincos'?",
    ),
    (
        "intruder_features_typo",
        "  n_intruders: 1",
        "  n_intruders: 1\n  intruder_features: relativ",
        "{file}, line 22: observation.intruder_features: expected one of paper, relative, "
        "found 'relativ'; did you mean 'relative'?",
    ),
    (
        "reward_mode_unknown",
        "dt: 0.01",
        "dt: 0.01\nreward_mode: team",
        "{file}, line 5: reward_mode: expected one of independent, shared, found 'team'",
    ),
    (
        "d_devmax_negative",
        "dt: 0.01",
        "dt: 0.01\nreward: {d_devmax: -5.0}",
        "{file}, line 5: reward.d_devmax: expected a positive number (m, or null for "
        "d_goal(0) / 2), found -5.0",
    ),
    (
        "a_lat_max_twice",
        "    speed: 40.0\n    start",
        "    speed: 40.0\n    a_lat_max: 39.0\n    a_lat_max_g: 4\n    start",
        "{file}, line 11: aircraft[0].a_lat_max_g: found both a_lat_max (m/s^2) and "
        "a_lat_max_g (g); expected only one of them",
    ),
    (
        "weights_mismatch",
        "      x: 310.4\n      y: 190.4\n      psi: {uniform: [185.0, 245.0]}",
        "      choice:\n        - {x: 310.4, y: 190.4, psi: 215.0}\n"
        "        - {x: 310.4, y: 9.6, psi: 145.0}\n      weights: [1.0]",
        "{file}, line 20: aircraft[1].start.weights: expected 2 weights (one per choice), found 1",
    ),
    (
        "nested_choice",
        "      x: 310.4\n      y: 190.4\n      psi: {uniform: [185.0, 245.0]}",
        "      choice:\n        - choice: [{x: 310.4, y: 190.4, psi: 215.0}]",
        "{file}, line 18: aircraft[1].start.choice[0]: found a choice inside a choice; "
        "expected a start state",
    ),
    (
        "relative_to_unknown",
        "      x: 310.4\n      y: 190.4\n      psi: {uniform: [185.0, 245.0]}",
        "      relative_to: ownshp\n      t_cpa: 3.0\n      d_cpa: 0.0\n      approach_angle: 180",
        "{file}, line 17: aircraft[1].start.relative_to: expected the name of an aircraft "
        "listed before this one (ownship), found 'ownshp'",
    ),
    (
        "relative_start_impossible",
        "      x: 310.4\n      y: 190.4\n      psi: {uniform: [185.0, 245.0]}",
        "      relative_to: ownship\n      t_cpa: 30.0\n      d_cpa: 0.0\n      approach_angle: 90",
        "{file}, line 16: aircraft[1].start: cannot draw a start: aircraft 'traffic_0': no "
        "start relative to 'ownship' inside the airspace and clear of the other aircraft in "
        "1000 draws; widen or move the t_cpa, d_cpa and approach_angle ranges",
    ),
    (
        "speed_range_reversed",
        "    speed: 40.0\n    r_collision",
        "    speed: {uniform: [60.0, 20.0]}\n    r_collision",
        "{file}, line 14: aircraft[1].speed.uniform: expected [low, high] with low <= high, "
        "found [60.0, 20.0]",
    ),
    (
        "speed_range_negative",
        "    speed: 40.0\n    r_collision",
        "    speed: {uniform: [-5.0, 20.0]}\n    r_collision",
        "{file}, line 14: aircraft[1].speed.uniform[0]: expected a positive number (m/s), "
        "found -5.0",
    ),
    (
        "traffic_count_too_many",
        "observation:\n  n_intruders: 1",
        "traffic_count: {counts: [0, 1, 2]}\nobservation:\n  n_intruders: 1",
        "{file}, line 20: traffic_count.counts[2]: expected an integer from 0 to 1 (the "
        "aircraft that are not learning), found 2",
    ),
    (
        "traffic_count_weights",
        "observation:\n  n_intruders: 1",
        "traffic_count: {counts: [0, 1], weights: [1.0]}\nobservation:\n  n_intruders: 1",
        "{file}, line 20: traffic_count.weights: expected 2 weights (one per count), found 1",
    ),
    (
        "traffic_count_unknown_key",
        "observation:\n  n_intruders: 1",
        "traffic_count: {count: [0, 1]}\nobservation:\n  n_intruders: 1",
        "{file}, line 20: traffic_count.count: unknown key 'count'; did you mean 'counts'? "
        "(expected one of: counts, weights)",
    ),
    (
        "speed_scale_zero",
        "  n_intruders: 1",
        "  n_intruders: 1\n  speed_scale: 0.0",
        "{file}, line 22: observation.speed_scale: expected a positive number (m/s), found 0.0",
    ),
]


def _text(case: tuple[str, str, str, str]) -> str:
    _, old, new, _ = case
    assert old in BASE, old
    return BASE.replace(old, new, 1)


def test_base_is_valid(tmp_path: Path) -> None:
    path = tmp_path / "base.yaml"
    path.write_text(BASE)
    sc = load_scenario(path)
    assert sc.agents == ("ownship", "traffic_0")


def test_case_ids_unique() -> None:
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids)) >= 15


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_broken_file_message(case: tuple[str, str, str, str], tmp_path: Path) -> None:
    path = tmp_path / f"{case[0]}.yaml"
    path.write_text(_text(case))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == case[3].format(file=path)
    assert isinstance(info.value, UserError)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    assert str(info.value) == f"{path}: scenario file not found; expected a YAML file"


def test_directory_is_not_a_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="scenario file is a directory"):
        load_scenario(tmp_path)


def test_unknown_shipped_name_lists_the_shipped_ones() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("headon")
    msg = str(info.value)
    assert msg.startswith("unknown scenario 'headon'; did you mean 'head_on'? (shipped: ")
    for name in ("paper", "head_on", "crossing", "random_encounters"):
        assert name in msg


def test_text_source_is_named() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario_text("version: 1\naircraft: 3\n", source="inline")
    assert str(info.value) == "inline, line 2: aircraft: expected a list of aircraft, found 3"


def test_validate_python_scenario() -> None:
    sc = paper()
    assert validate_scenario(sc) is sc
    bad = replace(sc, aircraft=(replace(sc.aircraft[0], speed=-1.0), sc.aircraft[1]))
    with pytest.raises(ScenarioError) as info:
        validate_scenario(bad)
    assert str(info.value) == (
        "scenario 'paper': aircraft[0].speed: expected a positive number (m/s), found -1.0"
    )
    start = replace(sc.aircraft[0].start, psi=Uniform(3.0, -3.0))
    bad = replace(sc, aircraft=(replace(sc.aircraft[0], start=start), sc.aircraft[1]))
    with pytest.raises(ScenarioError, match=r"aircraft\[0\]\.start\.psi\.uniform: expected"):
        validate_scenario(bad, source="mine")


def test_cli_validate_exit_status(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    case = next(c for c in CASES if c[0] == "range_min_gt_max")
    broken = tmp_path / "broken.yaml"
    broken.write_text(_text(case))
    good = tmp_path / "good.yaml"
    good.write_text(BASE)
    assert main(["scenario", "validate", str(good), str(broken)]) == 2
    out, err = capsys.readouterr()
    assert err.strip().splitlines() == [
        f"acas-marl scenario: error: {case[3].format(file=broken)}"]
    assert out.startswith(f"{good}: ok: scenario 'base', 2 aircraft")

    missing = tmp_path / "missing.yaml"
    assert main(["scenario", "validate", str(missing)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"acas-marl scenario: error: {missing}: scenario file not found; expected a YAML file"]

    assert main(["scenario", "validate", str(good)]) == 0
    assert capsys.readouterr().err == ""


def test_cli_list_and_show(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario", "list"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert names == list_scenarios()
    assert main(["scenario", "show", "head_on"]) == 0
    assert load_scenario_text(capsys.readouterr().out) == load_scenario("head_on")
