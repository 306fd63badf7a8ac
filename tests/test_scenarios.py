"""The shipped scenario files: each loads, round-trips and passes PettingZoo's API and seed tests;
paper.yaml is the built-in paper scenario exactly; the relative starts of random_encounters make
the encounters they promise."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils import seeding
from pettingzoo.test import parallel_api_test, parallel_seed_test

import acas_marl
from acas_marl.sim.scenario import (
    G0,
    AircraftSpec,
    Goal,
    ObservationParams,
    RelativeStart,
    RewardParams,
    Scenario,
    StartChoice,
    StartState,
    Uniform,
    paper,
)
from acas_marl.sim.scenario_io import (
    dump_scenario,
    list_scenarios,
    load_scenario,
    load_scenario_text,
    save_scenario,
    shipped_path,
)

REPO_SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
SHIPPED = sorted(p.stem for p in REPO_SCENARIOS.glob("*.yaml"))
EXPECTED = {
    "paper",
    "paper_authors_code",
    "head_on",
    "crossing",
    "overtaking",
    "two_intruders",
    "random_encounters",
    "cooperative_pair",
}


def test_the_library_is_shipped() -> None:
    assert set(SHIPPED) >= EXPECTED
    assert list_scenarios() == SHIPPED  # the package folder is the top-level folder


@pytest.mark.parametrize("name", SHIPPED)
def test_loads_and_round_trips(name: str, tmp_path: Path) -> None:
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.description
    hash(sc)
    text = dump_scenario(sc)
    assert load_scenario_text(text) == sc
    path = save_scenario(sc, tmp_path / "copy.yaml")
    assert load_scenario(path) == sc
    assert load_scenario(str(REPO_SCENARIOS / f"{name}.yaml")) == sc
    assert dump_scenario(load_scenario_text(text)) == text


@pytest.mark.parametrize("name", SHIPPED)
def test_has_a_comment_header(name: str) -> None:
    text = (REPO_SCENARIOS / f"{name}.yaml").read_text()
    assert text.startswith(f"# {name}: ")


@pytest.mark.parametrize("name", SHIPPED)
def test_parallel_api(name: str) -> None:
    parallel_api_test(acas_marl.parallel_env(scenario=name), num_cycles=200)


@pytest.mark.parametrize("name", SHIPPED)
def test_parallel_seed(name: str) -> None:
    parallel_seed_test(lambda: acas_marl.parallel_env(scenario=name), num_cycles=200)


def test_paper_yaml_is_the_builtin() -> None:
    assert load_scenario("paper") == paper()
    assert load_scenario(REPO_SCENARIOS / "paper.yaml") == paper()
    assert shipped_path("paper") is not None


def _rollout(env: acas_marl.AcasParallelEnv, seed: int) -> list:
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    trace: list = [obs, infos]
    while env.agents:
        actions = {a: rng.uniform(-1, 1, size=1).astype(np.float32) for a in env.agents}
        trace.append(env.step(actions))
    return trace


def _same(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


@pytest.mark.parametrize("seed", [0, 1, 7, 123])
def test_paper_yaml_gives_the_builtin_episodes(seed: int) -> None:
    builtin = _rollout(acas_marl.parallel_env(scenario=paper()), seed)
    from_file = _rollout(acas_marl.parallel_env(scenario=str(REPO_SCENARIOS / "paper.yaml")), seed)
    assert len(builtin) > 2
    assert _same(builtin, from_file)


def test_by_name_and_by_path() -> None:
    by_name = acas_marl.parallel_env(scenario="head_on")
    by_path = acas_marl.parallel_env(scenario=str(REPO_SCENARIOS / "head_on.yaml"))
    assert by_name.scenario == by_path.scenario == load_scenario("head_on")
    o1, _ = by_name.reset(seed=3)
    o2, _ = by_path.reset(seed=3)
    assert _same(o1, o2)


def test_a_lat_max_g_is_in_g() -> None:
    assert load_scenario("paper").aircraft[0].a_lat_max == 4.0 * G0


def _encounters(name: str, n: int) -> np.ndarray:
    sc = load_scenario(name)
    return np.stack([sc.sample_encounter(seeding.np_random(s)[0]) for s in range(n)])


def test_paper_authors_code_headings() -> None:
    psi = _encounters("paper_authors_code", 300)[:, 1, 2]
    ne = (psi >= 200.0) & (psi <= 230.0)
    se = (psi >= 130.0) & (psi <= 160.0)
    assert np.all(ne | se) and ne.any() and se.any()


def test_geometries() -> None:
    head_on = _encounters("head_on", 50)
    assert np.all(np.abs(head_on[:, 1, 2] - 180.0) <= 3.0)
    crossing = _encounters("crossing", 50)
    rel = (crossing[:, 1, 2] - crossing[:, 0, 2] + 180.0) % 360.0 - 180.0
    assert np.all(np.abs(rel - 90.0) <= 6.0)
    sc = load_scenario("overtaking")
    assert sc.aircraft[1].speed < sc.aircraft[0].speed
    over = _encounters("overtaking", 50)
    assert np.all(over[:, 1, 0] > over[:, 0, 0] + 40.0)
    assert np.all(np.abs(over[:, 1, 1] - 100.0) <= 3.0)


def test_two_intruders_observes_both() -> None:
    env = acas_marl.parallel_env(scenario="two_intruders")
    obs, _ = env.reset(seed=0)
    assert env.scenario.observation.n_intruders == 2
    assert obs["ownship"].shape == (11,)


def test_cooperative_pair_shares_its_reward() -> None:
    env = acas_marl.parallel_env(scenario="cooperative_pair")
    assert env.scenario.learning_agents == ("ownship_0", "ownship_1")
    assert env.scenario.reward_mode == "shared"
    env.reset(seed=0)
    _, rewards, _, _, _ = env.step({a: np.zeros(1, np.float32) for a in env.agents})
    assert rewards["ownship_0"] == rewards["ownship_1"] != 0.0


def _cpa(e: np.ndarray, v_ref: float, v: float) -> tuple[float, float]:
    """(d_cpa with eq. 14's sign from the reference, time to CPA) of straight-line motion."""
    (xa, ya, pa), (xt, yt, pt) = e
    vx = v_ref * math.cos(math.radians(pa)) - v * math.cos(math.radians(pt))
    vy = v_ref * math.sin(math.radians(pa)) - v * math.sin(math.radians(pt))
    rx, ry = xt - xa, yt - ya
    v2 = vx * vx + vy * vy
    return (vx * ry - vy * rx) / math.sqrt(v2), (rx * vx + ry * vy) / v2


def test_random_encounters_make_the_drawn_encounters() -> None:
    sc = load_scenario("random_encounters")
    start = sc.aircraft[1].start
    assert isinstance(start, RelativeStart)
    assert isinstance(start.t_cpa, Uniform) and isinstance(start.d_cpa, Uniform)
    enc = _encounters("random_encounters", 400)
    assert np.all((enc[:, :, 0] >= 0) & (enc[:, :, 0] <= sc.airspace.width))
    assert np.all((enc[:, :, 1] >= 0) & (enc[:, :, 1] <= sc.airspace.height))
    cpa = np.array([_cpa(e, 40.0, 40.0) for e in enc])
    eps = 1e-9
    assert np.all((cpa[:, 0] >= start.d_cpa.low - eps) & (cpa[:, 0] <= start.d_cpa.high + eps))
    assert np.all((cpa[:, 1] >= start.t_cpa.low - eps) & (cpa[:, 1] <= start.t_cpa.high + eps))
    # a spread, not a point: both sides, short and long times, many approach angles
    assert (cpa[:, 0] < -20).any() and (cpa[:, 0] > 20).any()
    assert (cpa[:, 1] < 2).any() and (cpa[:, 1] > 4).any()
    angle = (enc[:, 1, 2] - enc[:, 0, 2]) % 360.0
    assert np.histogram(angle, bins=12, range=(0, 360))[0].min() > 0


def test_relative_start_matches_the_core_sign() -> None:
    env = acas_marl.parallel_env(scenario="random_encounters")
    for seed in range(20):
        _, infos = env.reset(seed=seed)
        enc = env.scenario.sample_encounter(seeding.np_random(seed)[0])
        d_cpa, _ = _cpa(enc, 40.0, 40.0)
        assert infos["ownship"]["d_cpa"] == pytest.approx(d_cpa, abs=1e-6)


def test_a_python_scenario_round_trips_every_feature() -> None:
    own = AircraftSpec(
        name="a",
        control="fly_to_goal",
        speed=35.5,
        a_lat_max=12.25,
        r_collision=5.0,
        start=StartChoice(
            options=(
                StartState(x=Uniform(5.0, 10.0), y=50.0, psi=0.1, psi_relative_to_goal=True),
                StartState(x=5.0, y=Uniform(40.0, 60.0), psi=Uniform(-1.0, 1.0)),
            ),
            weights=(0.25, 0.75),
        ),
        goal=Goal(x=250.0, y=50.0, radius=10.0),
    )
    other = AircraftSpec(
        name="b",
        control="acas_marl.sim.policies:StraightFlight",
        start=RelativeStart(
            reference="a", t_cpa=Uniform(1.0, 2.0), d_cpa=3.0, approach_angle=150.0
        ),
    )
    sc = Scenario(
        name="every_feature",
        aircraft=(own, other),
        dt=0.05,
        t_episode=7.5,
        reward=RewardParams(r_goal=10.0, d_devmax=33.3, time_discount=False, k_d_dev=1.0 / 3.0),
        observation=ObservationParams(normalise=False, heading_encoding="sincos", n_intruders=3),
        reward_mode="shared",
        description="line one\nline two: with a colon",
    )
    assert load_scenario_text(dump_scenario(sc)) == sc
    env = acas_marl.parallel_env(scenario=sc)
    env.reset(seed=0)


DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"


def test_docs_cover_every_key() -> None:
    from acas_marl.sim import scenario_parse as io

    text = DOCS.read_text()
    keys = (
        io.TOP_KEYS
        + io.AIRCRAFT_KEYS
        + io.STATE_KEYS
        + io.CHOICE_KEYS
        + io.RELATIVE_KEYS
        + io.GOAL_KEYS
        + io.AIRSPACE_KEYS
        + io.REWARD_KEYS
        + io.OBSERVATION_KEYS
        + ("uniform",)
    )
    missing = [k for k in keys if f"| `{k}` |" not in text]
    assert not missing
    for name in SHIPPED:
        assert f"| `{name}` |" in text


def test_docs_example_is_complete_and_valid() -> None:
    text = DOCS.read_text()
    example = text.split("## A complete annotated example")[1].split("```yaml\n")[1].split("```")[0]
    sc = load_scenario_text(example, source="docs example")
    assert load_scenario_text(dump_scenario(sc)) == sc
    # every key of the format appears in the example itself
    from acas_marl.sim import scenario_parse as io

    for key in io.TOP_KEYS + io.AIRCRAFT_KEYS + io.RELATIVE_KEYS + io.REWARD_KEYS:
        if key != "a_lat_max_g" or "a_lat_max_g:" in example:
            assert f"{key}:" in example, key


def test_a_path_object_and_an_edited_file(tmp_path: Path) -> None:
    import os

    path = tmp_path / "mine.yaml"
    save_scenario(load_scenario("head_on"), path)
    env = acas_marl.parallel_env(scenario=path)
    assert env.scenario == load_scenario("head_on")
    text = path.read_text().replace("t_episode: 10.0", "t_episode: 5.0")
    path.write_text(text)
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert load_scenario(path).t_episode == 5.0
