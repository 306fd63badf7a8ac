"""The batched Monte-Carlo engine against the one-encounter path, and the evaluation numbers."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import acas_marl
from acas_marl import pretrained
from acas_marl.errors import UserError
from acas_marl.evaluation import (
    SB3Controller,
    baseline_controllers,
    encounters,
    load_policy,
    policy_controllers,
    run_batched,
)
from acas_marl.evaluation.reference import run_reference
from acas_marl.evaluation.stats import clopper_pearson, rate_ratio_interval
from acas_marl.run_record import PolicyRecord, scenario_for, training_scenario
from acas_marl.seeding import eval_seeds
from acas_marl.sim.core import A_MIN_DSEP, A_PATH, COLLISION, GOAL, TIMEOUT
from acas_marl.sim.scenario import paper

MIN_DSEP = A_MIN_DSEP - A_PATH


@pytest.fixture(scope="module")
def ppo_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained PPO (seed 0) whose action head is scaled by 30 so that it steers hard:
    on the paper's encounters it reaches the goal, collides and times out (about 55/53/92 of
    200), so the identity tests cover every outcome and a policy far from straight flight."""
    import gymnasium
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = gymnasium.make("acas_marl/Acas2D-v0", scenario="paper")
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    with torch.no_grad():
        model.policy.action_net.weight.mul_(30.0)
    path = tmp_path_factory.mktemp("ppo") / "model.zip"
    model.save(path)
    return path


def _assert_identical(batched: Any, reference: Any, exact: bool) -> None:
    np.testing.assert_array_equal(batched.seeds, reference.seeds)
    np.testing.assert_array_equal(batched.outcome, reference.outcome)
    np.testing.assert_array_equal(batched.steps, reference.steps)
    if exact:
        np.testing.assert_array_equal(batched.acc, reference.acc)
    else:
        # the batched network sees 4096 rows, predict() one: float32 GEMM rounding differs by
        # ~1e-9 in the action; measured effect on the minimum separation 1e-7 to 3e-6 m
        np.testing.assert_allclose(
            batched.acc[:, :, MIN_DSEP], reference.acc[:, :, MIN_DSEP], rtol=0, atol=1e-4
        )
        np.testing.assert_allclose(batched.acc, reference.acc, rtol=1e-6, atol=1e-4)


def test_encounters_are_those_of_env_reset() -> None:
    sc = paper()
    seeds = eval_seeds(0, 20)
    init = encounters(sc, seeds)
    env = acas_marl.parallel_env(sc)
    for k, s in enumerate(seeds.tolist()):
        _, infos = env.reset(seed=s)
        for i, a in enumerate(env.possible_agents):
            assert (infos[a]["x"], infos[a]["y"]) == (init[k, i, 0], init[k, i, 1])
            assert infos[a]["psi"] == pytest.approx(init[k, i, 2], abs=1e-9)


@pytest.mark.slow  # ~3.6 s; the pretrained and PPO equivalence tests stay in the default suite
def test_batched_equals_one_encounter_baseline_200_seeds() -> None:
    sc = paper()
    seeds = eval_seeds(0, 200)
    ctrl = baseline_controllers(sc)
    batched = run_batched(sc, seeds, ctrl, batch=4096, rewards=True)
    reference = run_reference(sc, seeds, ctrl)
    _assert_identical(batched, reference, exact=True)
    # both outcomes occur, so the comparison covers goal and collision episodes
    assert {GOAL, COLLISION} <= set(batched.outcome[:, 0].tolist())


def _assert_batched_equals_one_encounter_ppo(ppo_path: Path, n: int) -> None:
    sc = paper()
    seeds = eval_seeds(1, n)
    ctrl = policy_controllers(sc, load_policy(ppo_path, sc))
    # a batch smaller than the run exercises the replacement of finished encounters
    batched = run_batched(sc, seeds, ctrl, batch=min(64, n // 3), rewards=True)
    reference = run_reference(sc, seeds, ctrl)
    _assert_identical(batched, reference, exact=False)
    assert {GOAL, COLLISION, TIMEOUT} <= set(batched.outcome[:, 0].tolist())
    base = run_batched(sc, seeds, baseline_controllers(sc))
    # the policy steers: its episodes differ from straight flight
    assert np.mean(batched.outcome[:, 0] != base.outcome[:, 0]) > 0.2


def test_batched_equals_one_encounter_ppo_40_seeds(ppo_path: Path) -> None:
    """The cheap version of the identity check, in the default run (all three outcomes occur
    in the first 20 of these seeds)."""
    _assert_batched_equals_one_encounter_ppo(ppo_path, 40)


@pytest.mark.slow
def test_batched_equals_one_encounter_ppo_200_seeds(ppo_path: Path) -> None:
    _assert_batched_equals_one_encounter_ppo(ppo_path, 200)


@pytest.mark.slow  # ~5 s: model.predict once per step
def test_batched_equals_model_predict_path(ppo_path: Path) -> None:
    """The one-encounter path through SB3's own ``model.predict`` (fewer seeds: it is slow)."""
    sc = paper()
    seeds = eval_seeds(1, 30)
    ctrl = policy_controllers(sc, load_policy(ppo_path, sc))
    _assert_identical(
        run_batched(sc, seeds, ctrl, batch=16, rewards=True),
        run_reference(sc, seeds, ctrl, use_predict=True),
        exact=False,
    )


def test_batched_equals_pretrained_one_encounter_200_seeds() -> None:
    """The shipped policy (a missing one is a failure, not a skip)."""
    path = Path(pretrained.path())
    assert path.is_file(), path
    sc, _ = training_scenario(path)
    assert sc is not None
    seeds = eval_seeds(2, 200)
    ctrl = policy_controllers(sc, load_policy(path, sc))
    _assert_identical(run_batched(sc, seeds, ctrl, rewards=True), run_reference(sc, seeds, ctrl),
                      exact=False)


def test_batch_size_does_not_change_results(ppo_path: Path) -> None:
    sc = paper()
    seeds = eval_seeds(3, 150)
    ctrl = policy_controllers(sc, load_policy(ppo_path, sc))
    a = run_batched(sc, seeds, ctrl, batch=150, record=5)
    b = run_batched(sc, seeds, ctrl, batch=7, record=5)
    np.testing.assert_array_equal(a.outcome, b.outcome)
    np.testing.assert_array_equal(a.steps, b.steps)
    np.testing.assert_allclose(a.acc, b.acc, rtol=1e-6, atol=1e-4)
    assert a.trajectories is not None and b.trajectories is not None
    np.testing.assert_allclose(a.trajectories, b.trajectories, atol=1e-3)


def test_recorded_trajectories_match_env_and_traffic_is_common() -> None:
    """Policy and baseline meet the same traffic: same seeds -> same traffic tracks."""
    sc = paper()
    seeds = eval_seeds(4, 6)
    policy = policy_controllers(sc, _Weave())
    res_p = run_batched(sc, seeds, policy, batch=4, record=6)
    res_b = run_batched(sc, seeds, baseline_controllers(sc), batch=4, record=6)
    tp, tb = res_p.trajectories, res_b.trajectories
    assert tp is not None and tb is not None
    for k in range(6):
        n = int(min(res_p.steps[k], res_b.steps[k])) + 1
        # traffic (aircraft 1) flies straight whatever the ownship does
        np.testing.assert_array_equal(tp[k, :n, 1, 1:3], tb[k, :n, 1, 1:3])
        assert np.abs(tp[k, :n, 0, 2] - tb[k, :n, 0, 2]).max() > 0.01
    # the recorded ownship track is the one the env reports step by step
    env = acas_marl.parallel_env(sc)
    weave = _Weave()
    obs, infos = env.reset(seed=int(seeds[0]))
    xs = [infos["ownship"]["x"]]
    while env.agents:
        act = {a: np.zeros(1) for a in env.agents}
        if "ownship" in env.agents:
            act["ownship"] = weave.act(obs["ownship"][None], {})
        obs, _, _, _, infos = env.step(act)
        if "ownship" in infos:
            xs.append(infos["ownship"]["x"])
    assert len(xs) == res_p.steps[0] + 1
    np.testing.assert_allclose(tp[0, : len(xs), 0, 1], xs, rtol=0, atol=1e-4)
    assert np.all(np.isnan(tp[0, len(xs) :, 0, 1]))


class _Weave:
    """A scripted weave on the observation's time feature (deterministic, row-independent)."""

    def act(self, obs: np.ndarray, info: Any) -> np.ndarray:
        return np.sin(6.0 * obs[:, 0].astype(np.float64) * 10.0)


def test_load_policy_errors(tmp_path: Path, ppo_path: Path) -> None:
    with pytest.raises(UserError, match="does not exist"):
        load_policy(tmp_path / "nope.zip")
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"not a zip")
    with pytest.raises(UserError, match="not a loadable"):
        load_policy(bad)
    sincos = paper().with_overrides(
        observation=acas_marl.sim.scenario.ObservationParams(heading_encoding="sincos")
    )
    with pytest.raises(UserError, match="observations of size 8"):
        load_policy(ppo_path, sincos)


def test_sb3_controller_matches_predict(ppo_path: Path) -> None:
    ctrl = load_policy(ppo_path, paper())
    assert isinstance(ctrl, SB3Controller)
    rng = np.random.default_rng(0)
    obs = rng.uniform(0, 1, (50, 8)).astype(np.float32)
    batch = ctrl.act(obs)
    one = np.array([ctrl.predict_one(o)[0] for o in obs])
    np.testing.assert_allclose(batch, one, rtol=0, atol=1e-6)
    assert np.all(np.abs(batch) <= 1.0)
    assert batch.std() > 0.01
    # the fused addmm path, with its kept per-size buffers, gives the modules' numbers
    # exactly, whatever sizes came before (a tail, one encounter, the batch again), and the
    # returned actions are not views of a buffer the next call overwrites
    assert ctrl._plan is not None
    fused = {n: ctrl.act(obs[:n]) for n in (50, 7, 1, 50, 7)}
    kept = fused[50].copy()
    ctrl.act(-obs)
    np.testing.assert_array_equal(fused[50], kept)
    ctrl._plan = None
    for n, a in fused.items():
        np.testing.assert_array_equal(ctrl.act(obs[:n]), a)
    np.testing.assert_array_equal(ctrl.act(obs), batch)


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_evaluate_cli_summary_recomputed_from_csv(tmp_path: Path, ppo_path: Path) -> None:
    from acas_marl.cli import main

    out = tmp_path / "ev"
    rc = main(["evaluate", "--policy", str(ppo_path), "--episodes", "300", "--seed", "5",
               "--out", str(out), "--batch", "128", "--trajectories", "20", "--no-progress"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = _read_csv(out / "episodes.csv")
    assert summary["scenario"] == "paper"
    assert (summary["episodes"], summary["seed"]) == (300, 5)
    for run in ("policy", "baseline"):
        r = [row for row in rows if row["run"] == run]
        assert len(r) == 300
        assert [int(x["seed"]) for x in r] == eval_seeds(5, 300).tolist()
        s = summary[run]
        counts = {k: sum(x["outcome"] == k for x in r) for k in ("goal", "collision", "timeout")}
        assert s["outcomes"] == counts
        k = sum(int(x["nmac"]) for x in r)
        assert s["p_nmac"] == k / 300
        assert s["p_nmac_ci95"] == list(clopper_pearson(k, 300))
        min_sep = np.array([float(x["min_d_sep"]) for x in r])
        assert s["min_d_sep"]["min"] == min_sep.min()
        assert s["los"] == int(np.sum(min_sep < summary["d_safe"]))
        goal_len = [float(x["path_length"]) for x in r if x["outcome"] == "goal"]
        assert goal_len
        assert s["goal_path_length"]["mean"] == pytest.approx(np.mean(goal_len), rel=1e-12)
        tt = np.array([float(x["time_threat"]) for x in r])
        assert s["time_threat"]["median"] == pytest.approx(np.median(tt), rel=1e-12)
        assert s["worst"][0]["seed"] == int(r[int(np.argmin(min_sep))]["seed"])
    k1 = summary["policy"]["nmac"]
    k2 = summary["baseline"]["nmac"]
    crr, lo, hi = rate_ratio_interval(k1, 300, k2, 300)
    assert summary["crr"] == crr
    assert summary["crr_ci95"] == [lo, hi]
    assert not math.isnan(crr)
    npz = np.load(out / "trajectories.npz")
    assert npz["policy"].shape[0] == 20
    assert list(npz["fields"])[:3] == ["t", "x", "y"]


def test_evaluate_cli_user_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from acas_marl.cli import main

    assert main(["evaluate", "--policy", str(tmp_path / "missing.zip"), "--episodes", "5"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "baseline", "--episodes", "0"]) == 2
    assert main(["evaluate", "--policy", "baseline", "--episodes", "3",
                 "--scenario", str(tmp_path / "nope.yaml")]) == 2


def test_evaluate_baseline_only(tmp_path: Path) -> None:
    """--policy baseline: both runs are straight flight on the default seed's encounters, the
    numbers those of the engine run directly, the CRR 1 (or undefined without an NMAC)."""
    from acas_marl.cli import main

    out = tmp_path / "b"
    rc = main(["evaluate", "--policy", "baseline", "--episodes", "50", "--out", str(out),
               "--no-progress"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    sc = paper()
    direct = run_batched(sc, eval_seeds(0, 50), baseline_controllers(sc))
    counts = np.bincount(direct.outcome[:, 0], minlength=TIMEOUT + 1)
    expected = {"goal": int(counts[GOAL]), "collision": int(counts[COLLISION]),
                "timeout": int(counts[TIMEOUT])}
    assert (summary["episodes"], summary["seed"]) == (50, 0)
    nmac = int(direct.nmac.sum())
    assert nmac > 0  # the paper's encounters flown straight do collide
    for run in ("policy", "baseline"):
        assert summary[run]["outcomes"] == expected
        assert summary[run]["nmac"] == nmac
    assert summary["crr"] == 1.0


def test_scenario_follows_the_policy_record(tmp_path: Path) -> None:
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"scenario": "paper",
                                                 "heading_encoding": "sincos"}))
    sc, source = training_scenario(run / "best_model.zip")
    assert sc is not None and source == str(run / "config.json")
    assert (sc.name, sc.observation.heading_encoding) == ("paper", "sincos")
    # a checkpoint inside the run directory has the run's scenario too
    sc, source = training_scenario(run / "checkpoints" / "ckpt_000001000.zip")
    assert sc is not None and sc.observation.heading_encoding == "sincos"
    record = PolicyRecord("file", "x", run / "best_model.zip", sc, source)
    assert scenario_for(None, record)[0].observation.heading_encoding == "sincos"
    sc, name = scenario_for("paper", record)  # --scenario wins
    assert (sc.observation.heading_encoding, name) == ("paper", "paper")
    assert scenario_for(None, None)[0].name == "paper"
    assert training_scenario(tmp_path / "alone.zip") == (None, None)
    # a shipped policy's record: the env_kwargs it was trained with (dt, heading encoding)
    (tmp_path / "pol.json").write_text(json.dumps({
        "scenario": "paper",
        "hyperparams": {"env_kwargs": {"dt": 0.1, "observation": {"heading_encoding": "sincos"}}},
    }))
    sc, _ = training_scenario(tmp_path / "pol.zip")
    assert sc is not None
    assert (sc.dt, sc.max_steps, sc.observation.heading_encoding) == (0.1, 100, "sincos")
    with pytest.raises(UserError):
        scenario_for(str(tmp_path / "missing.yaml"))


def test_summary_of_a_scenario_without_traffic_is_valid_json() -> None:
    """No intruder: separations are infinite, which JSON cannot hold; they become null."""
    from dataclasses import replace

    from acas_marl.evaluation import compare, summarize

    sc = paper()
    alone = replace(sc, aircraft=sc.aircraft[:1], name="alone")
    seeds = eval_seeds(0, 20)
    pol = run_batched(alone, seeds, policy_controllers(alone, _Weave()))
    base = run_batched(alone, seeds, baseline_controllers(alone))
    assert np.all(np.isinf(base.metric("min_d_sep")))
    assert not base.nmac.any()
    s = {"policy": summarize(pol), "baseline": summarize(base), **compare(pol, base)}
    text = json.dumps(s, allow_nan=False)
    assert json.loads(text)["crr"] is None  # no baseline NMAC: undefined
    assert s["baseline"]["outcomes"]["goal"] == 20


def test_rewards_and_unread_observations_are_skipped_without_changing_results() -> None:
    """The engine's default (no rewards; observations only where a controller reads them, goal
    geometry only where one reads them or its info) against rewards on and every aircraft
    observed: the same episodes, tracks and metrics to
    the bit; only ``return`` is NaN, and NaN everywhere, so it cannot pass for a number."""
    from acas_marl.sim.core import ACCUMULATOR_FIELDS
    from acas_marl.sim.policies import FlyToGoal, StraightFlight

    class ReadsObs(FlyToGoal):
        uses_obs = True  # the same actions, but the core must write its observation

    class ReadsInfo(StraightFlight):
        uses_info = True  # the same actions, but the core must compute its goal geometry

    path = Path(pretrained.path())
    sc, _ = training_scenario(path)
    assert sc is not None
    seeds = eval_seeds(4, 300)
    ctrl = policy_controllers(sc, load_policy(path, sc))
    scripted: list[FlyToGoal] = [FlyToGoal(), ReadsObs()]
    for p in scripted:
        p.bind(sc.aircraft[0], sc)
    straight: list[StraightFlight] = [StraightFlight(), ReadsInfo()]
    for p in straight:
        p.bind(sc.aircraft[0], sc)
    for controllers, observed in ((ctrl, ctrl), ({0: scripted[0]}, {0: scripted[1]}),
                                  ({0: straight[0]}, {0: straight[1]})):
        lean = run_batched(sc, seeds, controllers, batch=64, record=20)
        full = run_batched(sc, seeds, observed, batch=64, record=20, rewards=True)
        np.testing.assert_array_equal(lean.outcome, full.outcome)
        np.testing.assert_array_equal(lean.steps, full.steps)
        np.testing.assert_array_equal(lean.trajectories, full.trajectories)
        ret = ACCUMULATOR_FIELDS.index("return")
        keep = [k for k in range(len(ACCUMULATOR_FIELDS)) if k != ret]
        np.testing.assert_array_equal(lean.acc[:, :, keep], full.acc[:, :, keep])
        assert np.isnan(lean.metric("return", 0)).all()
        assert np.isfinite(full.metric("return", 0)).all()


def test_smallest_is_the_head_of_a_stable_argsort() -> None:
    from acas_marl.evaluation.summary import smallest

    rng = np.random.default_rng(3)
    for _trial in range(300):
        n = int(rng.integers(1, 60))
        v = rng.integers(0, 6, n).astype(np.float64)  # many ties
        v[rng.random(n) < 0.2] = np.nan
        v[rng.random(n) < 0.1] = np.inf
        k = int(rng.integers(0, n + 3))
        np.testing.assert_array_equal(smallest(v, k), np.argsort(v, kind="stable")[:k])
