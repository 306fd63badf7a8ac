"""Rare-event estimation (acas_marl.evaluation.rare_events) and stress testing (issue 15)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from acas_marl.cli import main
from acas_marl.evaluation.engine import baseline_controllers, encounters
from acas_marl.evaluation.importance import replicated_estimate, stratified_estimate
from acas_marl.evaluation.rare_events import (
    EncounterSpace,
    Estimate,
    Sample,
    cross_entropy,
    estimate,
    mixture_weights,
    r_nmac,
    simulator,
)
from acas_marl.evaluation.reference import run_reference
from acas_marl.evaluation.space import fit
from acas_marl.evaluation.stress import find_failures, replay_scenario
from acas_marl.evaluation.workers import run_parallel
from acas_marl.sim.core import COLLISION
from acas_marl.sim.scenario import paper
from acas_marl.sim.scenario_io import load_scenario, resolve_scenario, save_scenario


def test_space_of_paper_and_its_mapping() -> None:
    sc = paper()
    sp = EncounterSpace(sc)
    assert sp.labels() == ["a0.psi", "a1[0].psi", "a1[1].psi", "a1.choice"]
    init = sp.states(np.array([[0.5, 0.0, 1.0]]), np.array([[1]]))
    assert init[0, 0].tolist() == pytest.approx([9.6, 100.0, 0.0])  # on the goal bearing
    assert init[0, 1].tolist() == pytest.approx([310.4, 9.6, 175.0])  # SE corner, psi high
    assert sp.used(np.array([[0], [1]])).tolist() == [[True, True, False], [True, False, True]]


def test_nominal_distribution_is_the_scenarios() -> None:
    """States built from nominal (u, k) have the distribution sample_encounter draws."""
    sc = paper()
    sp = EncounterSpace(sc)
    u, k = sp.nominal().sample(np.random.default_rng(3), 20000)
    a = sp.states(u, k)
    b = encounters(sc, np.arange(20000))
    rel = lambda s: (s[:, 0, 2] + 180.0) % 360.0 - 180.0  # noqa: E731
    assert stats.ks_2samp(rel(a), rel(b)).pvalue > 1e-3
    assert stats.ks_2samp(a[:, 1, 2], b[:, 1, 2]).pvalue > 1e-3
    assert stats.ks_2samp(a[:, 1, 1], b[:, 1, 1]).pvalue > 1e-3
    nominal = sp.nominal()
    assert np.allclose(nominal.log_density(u, k), sp.log_nominal(u, k))


def test_relative_starts_have_the_scenarios_distribution() -> None:
    """Nominal (u, k) with the scenario's redraws (weight 1_A / Z) is what it samples."""
    sc = resolve_scenario("random_encounters")
    sp = EncounterSpace(sc)
    assert sp.labels() == ["a0.psi", "a1.t_cpa", "a1.d_cpa", "a1.approach_angle"]
    n = 20000
    u, k = sp.nominal().sample(np.random.default_rng(3), n)
    init, acc = sp.place(u, k)
    assert 0.4 < acc.mean() < 0.55
    lt = sp.log_target(u, k, init, acc)
    assert np.isneginf(lt[~acc]).all() and np.isfinite(lt[acc]).all()
    w = np.exp(lt[acc])
    w = w / w.sum()
    a, b = init[acc], encounters(sc, np.arange(n))
    n_eff = 1.0 / np.sum(w**2)
    for c in range(3):  # weighted two-sample Kolmogorov-Smirnov, at the 0.1 % level
        grid = np.sort(np.concatenate([a[:, 1, c], b[:, 1, c]]))
        order = np.argsort(a[:, 1, c])
        cdf_a = np.concatenate([[0.0], np.cumsum(w[order])])[
            np.searchsorted(a[order, 1, c], grid, side="right")]
        cdf_b = np.searchsorted(np.sort(b[:, 1, c]), grid, side="right") / n
        assert np.abs(cdf_a - cdf_b).max() < 1.95 * math.sqrt((n_eff + n) / (n_eff * n))
    # Z against a plain Monte-Carlo acceptance rate of 10^6 draws (se ~5e-4)
    row = np.flatnonzero(acc)[:1]
    s = sc.aircraft[1].start
    q = np.random.default_rng(5).random((1, 1_000_000, 3))
    vals = [f.low + q[..., j] * (f.high - f.low)
            for j, f in enumerate((s.t_cpa, s.d_cpa, s.approach_angle))]
    mc = sp._relative(1, s, init[row], *vals)[3].mean()
    assert math.exp(sp.log_z(init[row], k[row])[0]) == pytest.approx(mc, abs=2e-3)


def test_estimate_with_relative_starts_agrees_with_crude_monte_carlo() -> None:
    sc = resolve_scenario("random_encounters")
    ctrl = baseline_controllers(sc)
    crude = run_parallel(sc, np.arange(20000), ctrl, workers=1)
    p = float(np.mean(crude.outcome[:, 0] == COLLISION))
    se_c = math.sqrt(p * (1 - p) / 20000)
    run = stratified_estimate(EncounterSpace(sc), simulator(sc, ctrl, workers=1), r_nmac(sc),
                              3000, np.random.default_rng(0))
    e = run.estimate
    assert 0.01 < e.cv < 0.05
    assert abs(e.p - p) < 4 * math.hypot(e.se, se_c)


def _toy(space: EncounterSpace):  # type: ignore[no-untyped-def]
    """A known rare event: ownship offset in [-3, -2.99] deg, NE traffic psi in [215.9, 216]."""
    def sim(init: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        off = (init[:, 0, 2] + 180.0) % 360.0 - 180.0
        ne = init[:, 1, 1] > 100.0
        d1 = np.maximum(off - (-2.99), 0.0) / 6.0
        d2 = np.where(ne, np.abs(init[:, 1, 2] - 215.95) - 0.05,
                      10.0 + np.abs(init[:, 1, 2] - 145.0)).clip(0.0) / 60.0
        score = 19.2 * (1.0 + d1 + d2) - 1e-9
        return (d1 <= 0) & (d2 <= 0), score

    return sim, (0.01 / 6.0) * 0.5 * (0.1 / 60.0)


def test_importance_sampling_covers_a_known_rare_probability() -> None:
    sp = EncounterSpace(paper())
    sim, p_true = _toy(sp)
    covered = 0
    for seed in range(5):
        run = estimate(sp, sim, 19.2, 30000, np.random.default_rng(seed), max_stages=20)
        est = run.estimate
        assert run.ce.reached
        assert est.cv is not None and est.cv < 0.2
        covered += est.ci95[0] <= p_true <= est.ci95[1]
    assert covered >= 4  # a 95 % interval; 5 runs


def test_mixture_weights_are_the_balance_heuristic() -> None:
    """p / sum_t (n_t / n) q_t over two stages, by hand, and unbiased for a known region."""
    sp = EncounterSpace(paper())
    nominal = sp.nominal()
    q = nominal.widened(1.0)
    q.mu, q.sigma, q.defensive = np.array([0.2, 0.6, 0.5]), np.array([0.05, 0.1, np.inf]), 0.1
    rng = np.random.default_rng(0)
    parts = []
    for stage, (prop, n) in enumerate(((nominal, 30_000), (q, 90_000))):
        u, k = prop.sample(rng, n)
        parts.append(Sample(np.full(n, stage), u, k, sp.log_nominal(u, k),
                            prop.log_density(u, k), np.zeros(n, bool), np.zeros(n),
                            np.zeros((n, 2, 3))))
    s = Sample.concat(parts)
    w = mixture_weights(s, [nominal, q])
    used = sp.used(s.k)
    dens_q = np.ones(s.u.shape[0])
    for j in (0, 1):  # q's adapted truncated normals, on the coordinates a row uses
        a, b = (0 - q.mu[j]) / q.sigma[j], (1 - q.mu[j]) / q.sigma[j]
        f = stats.truncnorm.pdf(s.u[:, j], a, b, loc=q.mu[j], scale=q.sigma[j])
        dens_q *= np.where(used[:, j], f, 1.0)
    q_mix = 0.1 + 0.9 * dens_q  # choices: q keeps the nominal weights
    assert w == pytest.approx(1.0 / (0.25 * 1.0 + 0.75 * q_mix), rel=1e-9)
    box = (s.u[:, 0] < 0.25) & (s.k[:, 0] == 0)  # nominal probability 0.25 * 0.5
    y = w * box
    assert abs(y.mean() - 0.125) < 4 * y.std() / math.sqrt(y.shape[0])


def test_refinement_refits_on_every_failure_found() -> None:
    """After the level is reached, ``refine`` widened stages, and the proposal is the fit of
    every stage's failures with the balance-heuristic weights."""
    sp = EncounterSpace(paper())
    sim, _ = _toy(sp)
    ce = cross_entropy(sp, sim, 19.2, np.random.default_rng(1), n_stage=1000, refine=2,
                       spread=3.0)
    assert ce.reached and ce.refined == 2
    assert [h.get("refine", False) for h in ce.history][-3:] == [False, True, True]
    assert ce.levels[-3:] == [19.2] * 3
    stages = np.unique(ce.samples.stage)
    assert len(ce.proposals) == stages.shape[0] == len(ce.history)
    last = ce.proposals[-1]  # drawn from the previous fit, widened 3x
    s = ce.samples
    w = mixture_weights(s, ce.proposals)
    m = s.nmac
    ww = w[m] / w[m].sum()
    for j in (0, 1):  # a0.psi and the NE traffic heading: every failure uses both
        mean = float(np.sum(ww * s.u[m, j]))
        assert ce.proposal.mu[j] == pytest.approx(mean)
        assert ce.proposal.sigma[j] == pytest.approx(
            math.sqrt(float(np.sum(ww * (s.u[m, j] - mean) ** 2))))
        assert last.sigma[j] > 2.0 * ce.proposal.sigma[j]
    with_none = cross_entropy(sp, sim, 19.2, np.random.default_rng(1), n_stage=1000)
    assert with_none.refined == 0 and not any(h.get("refine") for h in with_none.history)
    # without refinement the search ends with the smoothed fit of the last stage's failures
    s = with_none.samples
    last = s.stage == s.stage.max()
    m = last & s.nmac
    expect = fit(with_none.proposals[-1], s.u[m], s.k[m], s.weight[m], 0.9)
    assert np.allclose(with_none.proposal.mu, expect.mu)
    assert np.allclose(with_none.proposal.sigma, expect.sigma)


def test_the_level_is_reached_by_the_stages_together() -> None:
    """With refinement, failures found by all stages so far count towards reaching the
    level; without, one stage must find them all."""
    sp = EncounterSpace(paper())

    def sim(init: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # 3 %: offset < -2.82 deg
        off = (init[:, 0, 2] + 180.0) % 360.0 - 180.0
        return off < -2.82, 19.2 + (off + 2.82).clip(0.0) + 1e-9 * np.arange(init.shape[0])

    kw = {"n_stage": 1000, "rho": 0.5, "max_stages": 20}
    enough = 250  # max(10, rho n_stage / 2)
    ce = cross_entropy(sp, sim, 19.2, np.random.default_rng(0), refine=1, spread=3.0, **kw)
    first = next(t for t, h in enumerate(ce.history) if h["level_m"] == 19.2)
    found = [h["nmac"] for h in ce.history]
    assert found[first] < enough <= sum(found[: first + 1]) == ce.history[first]["elite"]
    alone = cross_entropy(sp, sim, 19.2, np.random.default_rng(0), **kw)
    assert alone.history[first]["level_m"] > 19.2  # the same stage: not reached by itself


def test_the_budget_decides_the_refinement_stages() -> None:
    """Refinement stages come out of the final sample's share, which keeps at least one
    stage's episodes; the total is the budget."""
    sc = paper()
    sp = EncounterSpace(sc)
    sim = simulator(sc, baseline_controllers(sc), workers=1)
    for budget, room in ((600, 1), (1000, 2), (399, 0)):
        run = estimate(sp, sim, r_nmac(sc), budget, np.random.default_rng(0))
        n_ce = run.ce.samples.stage.shape[0]
        assert run.refine_room == room and run.ce.refined == room
        assert n_ce + run.final.stage.shape[0] == budget
        assert run.final.stage.shape[0] >= run.ce.history[0]["episodes"]


def test_stratified_estimate_covers_the_known_probability() -> None:
    sp = EncounterSpace(paper())
    sim, p_true = _toy(sp)
    run = stratified_estimate(sp, sim, 19.2, 20000, np.random.default_rng(0))
    assert [st.k for st in run.strata] == [(0,), (1,)]
    assert [st.prob for st in run.strata] == [0.5, 0.5]
    est = run.estimate
    assert est.ci95[0] <= p_true <= est.ci95[1] and est.cv is not None and est.cv < 0.1
    assert run.runs[1].estimate.p == 0.0  # no failure in the South-East stratum


def test_replicates_are_the_single_runs_and_their_t_interval() -> None:
    sp = EncounterSpace(paper())
    sim, p_true = _toy(sp)
    rep = replicated_estimate(sp, sim, 19.2, 3 * 8000, 1, 3)
    assert rep.seeds == [3, 4, 5]
    single = [stratified_estimate(sp, sim, 19.2, 8000, np.random.default_rng(s)).estimate.p
              for s in (3, 4, 5)]
    assert [r.estimate.p for r in rep.runs] == single
    e = rep.estimate
    assert e.p == pytest.approx(np.mean(single))
    half = stats.t.ppf(0.975, 2) * np.std(single, ddof=1) / math.sqrt(3)
    assert e.ci95 == pytest.approx((e.p - half, e.p + half))
    assert e.ci95[0] <= p_true <= e.ci95[1]
    with pytest.raises(ValueError, match="replicates must be >= 2"):
        replicated_estimate(sp, sim, 19.2, 8000, 0, 1)


def test_estimate_of_the_straight_flight_baseline() -> None:
    """P(NMAC) of straight flight on paper: 0.2347 (234,741 of 10^6, se 4.2e-4: `acas-marl
    evaluate --policy baseline --episodes 1000000 --seed 0`; the 0.2299 this test had came
    from before NMAC was tested at any time within a step)."""
    sc = paper()
    sp = EncounterSpace(sc)
    sim = simulator(sc, baseline_controllers(sc))
    run = estimate(sp, sim, r_nmac(sc), 4000, np.random.default_rng(0))
    est = run.estimate
    assert est.ci95[0] <= 0.2347 <= est.ci95[1]
    assert est.ess_failures > 0.2 * est.failures


def test_estimate_from_weights_and_degenerate_case() -> None:
    sp = EncounterSpace(paper())
    sim, _ = _toy(sp)
    ce = cross_entropy(sp, sim, 19.2, np.random.default_rng(0), n_stage=200, max_stages=1)
    e = Estimate.of(ce.samples)
    assert e.failures == 0 and e.p == 0.0 and e.cv is None
    assert e.to_dict()["relative_half_width"] is None


def test_stress_finds_and_replays_a_straight_flight_nmac(tmp_path: Path) -> None:
    sc = paper()
    sp = EncounterSpace(sc)
    ctrls = baseline_controllers(sc)
    res = find_failures(sp, simulator(sc, ctrls), r_nmac(sc), 500, np.random.default_rng(0),
                        top=2)
    assert res.failures
    f = res.failures[0]
    assert f.log_p == pytest.approx(math.log(0.5))
    path = save_scenario(replay_scenario(sc, f.init, "replay"), tmp_path / "f.yaml")
    loaded = load_scenario(path)
    ref = run_reference(loaded, [0, 7], baseline_controllers(loaded))
    assert (ref.outcome[:, 0] == COLLISION).all()  # any seed: the starts are fixed
    assert ref.metric("min_d_sep", 0)[0] == pytest.approx(f.min_d_sep, abs=1e-6)


def test_stress_cli_writes_replayable_failures(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "stress"
    assert main(["stress", "--policy", "baseline", "--budget", "400", "--top", "2",
                 "--out", str(out)]) == 0
    report = json.loads((out / "stress.json").read_text())
    assert report["failures"] and all(r["replayed_nmac"] for r in report["failures"])
    assert (out / "failure_0.yaml").is_file()
    assert "acas-marl render --policy baseline --scenario" in capsys.readouterr().out


def test_estimate_cli_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "est"
    assert main(["estimate", "--policy", "baseline", "--budget", "2000", "--seed", "1",
                 "--out", str(out)]) == 0
    assert "P(NMAC) =" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == summary["episodes_total"] == 2000
    p = 0.0
    for j, st in enumerate(summary["strata"]):  # sum_k p_k mean(weight nmac | stratum k)
        final = [r for r in rows if r["stage"] == "-1" and r["stratum"] == str(j)]
        p += st["p_nominal"] * sum(float(r["weight"]) * int(r["nmac"]) for r in final) / len(
            final)
    assert p == pytest.approx(summary["estimate"]["p_nmac"], rel=1e-9)
    assert summary["settings"] == {
        "method": "stratified", "stage_fraction": 0.5, "stage_size": None, "rho": 0.1,
        "defensive": 0.1, "spread": 1.5, "refine": 2, "refine_spread": 3.0}
    # straight flight reaches the level at once: each stratum refines twice
    for st in summary["strata"]:
        assert [h.get("refine", False) for h in st["ce_stages"]] == [False, True, True]
        assert st["ce_refinement_stages"] == st["refine_room"] == 2
        assert st["ce_stage_size"] == 200
    assert not any("refinement stages" in w for w in summary["warnings"])
    assert main(["estimate", "--policy", "baseline", "--budget", "50"]) == 2
    small = tmp_path / "small"
    assert main(["estimate", "--policy", "baseline", "--budget", "800", "--out",
                 str(small)]) == 0
    warned = json.loads((small / "summary.json").read_text())["warnings"]
    assert ("the budget leaves room for 0 of the --refine 2 refinement stages (each search "
            "needs 3 stages beyond its CE share): raise --budget") in warned
    for bad, what in ((["--refine", "-1"], "--refine must be >= 0"),
                      (["--refine-spread", "0.5"], "--refine-spread must be >= 1")):
        assert main(["estimate", "--policy", "baseline", *bad]) == 2
        assert what in capsys.readouterr().err


def test_estimate_cli_replicates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "rep"
    assert main(["estimate", "--policy", "baseline", "--budget", "800", "--replicates", "2",
                 "--seed", "3", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["replicate_seeds"] == [6, 7] and len(s["replicate_estimates"]) == 2
    ps = [r["p_nmac"] for r in s["replicate_estimates"]]
    assert s["estimate"]["p_nmac"] == pytest.approx(sum(ps) / 2)
    assert "t, 1 degrees of freedom" in capsys.readouterr().out
    assert main(["estimate", "--policy", "baseline", "--replicates", "2", "--method",
                 "subset"]) == 2
    assert "--replicates 2 needs --method stratified" in capsys.readouterr().err


def test_subset_simulation_on_the_known_probability() -> None:
    from acas_marl.evaluation.subset import subset_simulation

    sp = EncounterSpace(paper())
    sim, p_true = _toy(sp)
    ests = [subset_simulation(sp, sim, 19.2, np.random.default_rng(s), n=500)[0]
            for s in range(4)]
    assert all(e > 0 for e in ests)
    assert 0.2 < float(np.mean(ests)) / p_true < 3.0  # high variance: a coarse check


def test_estimate_cli_subset(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["estimate", "--policy", "baseline", "--method", "subset",
                 "--stage-size", "200"]) == 0
    assert "subset simulation" in capsys.readouterr().out
