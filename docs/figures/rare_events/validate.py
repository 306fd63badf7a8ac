"""Validation of acas-marl estimate against brute force (docs/rare_events.md#validation).

    python docs/figures/rare_events/validate.py [--repeats R] [--cases NAME ...] [--plot-only]

For each case (policy, scenario): a crude Monte-Carlo run of 10^6 nominal encounters through
the same parametrisation and engine (seed 12345; cached in brute_CASE.json), then R
stratified importance-sampling runs (acas-marl estimate's default; seeds 0 .. R-1) at a
fixed budget; writes validation.json and validation.png beside this file. Every IS run is
appended to results/rare_events_validation/runs_CASE.jsonl (--work) as it finishes, with
its strata's moments of w I (other intervals are computed from them), so a killed run resumes
where it stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from acas_marl.evaluation.controllers import load_policy
from acas_marl.evaluation.engine import (
    baseline_controllers,
    policy_controllers,
    primary_aircraft,
    scripted_controllers,
)
from acas_marl.evaluation.importance import stratified_estimate
from acas_marl.evaluation.rare_events import EncounterSpace, draw, r_nmac, simulator
from acas_marl.evaluation.stats import clopper_pearson
from acas_marl.evaluation.workers import run_parallel
from acas_marl.run_record import apply_policy_settings, resolve_policy, scenario_for
from acas_marl.sim.core import COLLISION

HERE = Path(__file__).resolve().parent
#: name -> (policy, scenario or None, IS budget)
CASES = {
    "straight_paper": ("baseline", None, 5_000),
    "pretrained_psi4": ("pretrained", str(HERE / "paper_psi4.yaml"), 10_000),
    "pretrained_paper": ("pretrained", None, 50_000),
    "straight_random": ("baseline", "random_encounters", 5_000),
    "vo_random": ("vo", "random_encounters", 10_000),
}
#: Brute-force encounters of each case (default --brute).
BRUTE = {"vo_random": 500_000}


def setup(policy: str, scenario: str | None):  # type: ignore[no-untyped-def]
    import torch

    torch.set_num_threads(1)
    pol = resolve_policy(policy)
    sc, _ = scenario_for(scenario, pol)
    if scenario is not None:
        sc, _ = apply_policy_settings(sc, pol)
    if pol.kind == "scripted":
        ctrl = scripted_controllers(sc, policy)
    elif pol.path is None:
        ctrl = baseline_controllers(sc)
    else:
        ctrl = policy_controllers(sc, load_policy(pol.path, sc))
    return sc, EncounterSpace(sc), simulator(sc, ctrl), ctrl


def brute(name: str, n: int) -> dict[str, float]:
    path = HERE / f"brute_{name}.json"
    if path.is_file():
        return json.loads(path.read_text())  # type: ignore[no-any-return]
    policy, scenario, _ = CASES[name]
    sc, sp, sim, ctrl = setup(policy, scenario)
    t = time.perf_counter()
    k = 0
    rng = np.random.default_rng(12345)
    for c in range(n // 100_000):
        if sp.relative:  # the scenario's own sampler (its redraws): reset seeds 10^8 + i
            seeds = 100_000_000 + np.arange(c * 100_000, (c + 1) * 100_000)
            res = run_parallel(sc, seeds, ctrl)
            k += int(np.sum(res.outcome[:, primary_aircraft(sc)] == COLLISION))
        else:
            k += int(draw(sp, sp.nominal(), sim, rng, 100_000, 0).nmac.sum())
    lo, hi = clopper_pearson(k, n)
    out = {"episodes": n, "nmac": k, "p_nmac": k / n, "ci95": [lo, hi],
           "sampler": "scenario (reset seeds 10^8 + i)" if sp.relative else "parametrisation",
           "wall_s": time.perf_counter() - t}
    path.write_text(json.dumps(out, indent=2) + "\n")
    return out


def moments(y: np.ndarray) -> dict[str, float]:
    """n, mean, sd and skewness of one stratum's w I (for intervals computed afterwards)."""
    from scipy import stats

    sd = float(y.std(ddof=1))
    return {"n": int(y.shape[0]), "mean": float(y.mean()), "sd": sd,
            "skew": float(stats.skew(y)) if sd > 0 else 0.0}


def is_runs(name: str, repeats: int, work: Path) -> list[dict]:  # type: ignore[type-arg]
    """IS runs of seeds 0 .. repeats-1, resumed from WORK/runs_NAME.jsonl."""
    policy, scenario, budget = CASES[name]
    work.mkdir(parents=True, exist_ok=True)
    path = work / f"runs_{name}.jsonl"
    runs = [json.loads(line) for line in path.read_text().splitlines()] if path.is_file() else []
    done = {r["seed"] for r in runs}
    if all(s in done for s in range(repeats)):
        return [r for r in runs if r["seed"] < repeats]
    sc, sp, sim, _ = setup(policy, scenario)
    with open(path, "a") as f:
        for seed in range(repeats):
            if seed in done:
                continue
            t = time.perf_counter()
            r = stratified_estimate(sp, sim, r_nmac(sc), budget, np.random.default_rng(seed))
            e = r.estimate
            row = {"seed": seed, **e.to_dict(), "wall_s": time.perf_counter() - t,
                   "ce_reached": r.reached, "crude_equivalent": e.crude_equivalent(),
                   "given_stratum": [x.estimate.p for x in r.runs],
                   "flown": int(np.isfinite(r.samples()[0].score).sum()),
                   "p_strata": [st.prob for st in r.strata],
                   "strata_moments": [moments(x.final.weight * x.final.nmac) for x in r.runs]}
            runs.append(row)
            f.write(json.dumps(row) + "\n")
            f.flush()
    return sorted(runs, key=lambda r: r["seed"])[:repeats]


def coverage(runs: list[dict], bf: dict[str, float]) -> dict[str, object]:  # type: ignore[type-arg]
    """How often the runs' 95 % intervals cover, with a Clopper-Pearson interval of each count.

    ``point``: the normal interval p -+ 1.96 se covers the brute-force value; ``expected_point``:
    the count a calibrated interval would reach there, sum_r (2 Phi(1.96 se_r / sqrt(se_r^2 +
    se_bf^2)) - 1), as the brute force is itself uncertain (se_bf from its binomial count);
    ``consistent``: |p - p_bf| <= 1.96 sqrt(se^2 + se_bf^2), the test of agreement that a
    calibrated se passes 95 % of the time whatever the brute force's own error; ``pooled``: the
    same against the mean of the other runs (se: their sd / sqrt(R - 1)), the reference with the
    smallest error where the brute force saw few NMACs; ``log_point``: the log-scale interval
    p exp(-+1.96 cv) covers the brute-force value."""
    from scipy import stats

    p_bf, n_bf = bf["p_nmac"], bf["episodes"]
    se_bf = math.sqrt(p_bf * (1 - p_bf) / n_bf)
    p = np.array([r["p_nmac"] for r in runs])
    se = np.array([r["se"] for r in runs])
    R = len(runs)
    z = 1.959963984540054
    others = (p.sum() - p) / (R - 1)
    sd_others = np.array([np.delete(p, i).std(ddof=1) for i in range(R)]) / math.sqrt(R - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cv = np.where(p > 0, se / p, np.inf)
    counts = {
        "point": int(np.sum(np.abs(p - p_bf) <= z * se)),
        "consistent": int(np.sum(np.abs(p - p_bf) <= z * np.hypot(se, se_bf))),
        "pooled": int(np.sum(np.abs(p - others) <= z * np.hypot(se, sd_others))),
        "log_point": int(np.sum((p * np.exp(-z * cv) <= p_bf) & (p_bf <= p * np.exp(z * cv)))),
    }
    out: dict[str, object] = {"runs": R, "se_brute_force": se_bf,
                              "expected_point": float(np.sum(
                                  2 * stats.norm.cdf(z * se / np.hypot(se, se_bf)) - 1))}
    for key, k in counts.items():
        out[key] = k
        out[f"{key}_ci95"] = list(clopper_pearson(k, R))
    out["replicated_4"] = replicated(p, p_bf, se_bf, 4)
    return out


def replicated(p: np.ndarray, p_bf: float, se_bf: float, B: int) -> dict[str, object]:
    """``acas-marl estimate --replicates B --budget B N --seed g`` for g = 0, 1, ...: its
    replicates are the single runs of seeds g B .. g B + B - 1 (exactly), so the groups of B
    consecutive runs give its estimates and t intervals; their coverage as in
    :func:`coverage`, the reference of ``pooled`` being the mean of the other groups' runs."""
    from scipy import stats

    G = len(p) // B
    t = float(stats.t.ppf(0.975, B - 1))
    m, half, cons, pooled = [], [], 0, 0
    for g in range(G):
        x = p[g * B : (g + 1) * B]
        h = t * float(x.std(ddof=1)) / math.sqrt(B)
        rest = np.delete(p, np.arange(g * B, (g + 1) * B))
        se_rest = float(rest.std(ddof=1)) / math.sqrt(len(rest))
        cons += abs(x.mean() - p_bf) <= math.hypot(h, 1.96 * se_bf)
        pooled += abs(x.mean() - rest.mean()) <= math.hypot(h, 1.96 * se_rest)
        m.append(float(x.mean()))
        half.append(h)
    return {"B": B, "groups": G, "estimates": m, "half_widths": half,
            "median_relative_half_width": float(np.median(np.array(half) / np.array(m))),
            "consistent": int(cons), "consistent_ci95": list(clopper_pearson(int(cons), G)),
            "pooled": int(pooled), "pooled_ci95": list(clopper_pearson(int(pooled), G))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--brute", type=int, default=None,
                    help="brute-force encounters (default 10^6, vo_random 5 x 10^5)")
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--work", type=Path, default=Path("results/rare_events_validation"))
    args = ap.parse_args()
    report = {}
    for name in args.cases:
        policy, scenario, budget = CASES[name]
        bf = brute(name, args.brute or BRUTE.get(name, 1_000_000))
        runs = is_runs(name, args.repeats, args.work)
        p = bf["p_nmac"]
        covered = sum(r["p_nmac_ci95"][0] <= p <= r["p_nmac_ci95"][1] for r in runs)
        lo_b, hi_b = bf["ci95"]
        overlap = sum(r["p_nmac_ci95"][0] <= hi_b and lo_b <= r["p_nmac_ci95"][1] for r in runs)
        ests = np.array([r["p_nmac"] for r in runs])
        rel_sd = float(ests.std(ddof=1) / ests.mean())  # the spread across runs
        crude_rel = math.sqrt((1 - p) / (p * budget)) if p > 0 else None
        need = (1 - p) / (p * rel_sd**2) if p > 0 else None  # crude episodes, same rel. error
        report[name] = {
            "policy": policy, "scenario": scenario or "paper", "budget": budget,
            "brute_force": bf, "repeats": len(runs),
            "covering_brute_force_point": covered, "overlapping_brute_force_interval": overlap,
            "coverage": coverage(runs, bf),
            "mean_flown": float(np.mean([r.get("flown", budget) for r in runs])),
            "mean_estimate": float(ests.mean()), "relative_sd_across_runs": rel_sd,
            "median_reported_cv": float(np.median([r["cv"] or np.nan for r in runs])),
            "crude_relative_error_same_budget": crude_rel,
            "crude_episodes_for_same_relative_error": need,
            "episode_ratio": None if need is None else need / budget,
            "runs": runs,
        }
        print(name, {k: v for k, v in report[name].items() if k != "runs"}, flush=True)
    (HERE / "validation.json").write_text(json.dumps(report, indent=2) + "\n")
    plot(report)


def plot(report: dict) -> None:  # type: ignore[type-arg]
    """Top: every single run's normal interval (red: not consistent with the brute force,
    its own error included); bottom: the ``--replicates 4`` t intervals of the same runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(report)
    fig, axes = plt.subplots(2, n, figsize=(3.6 * n, 6.4), squeeze=False)
    for j, rep in enumerate(report.values()):
        bf, cov = rep["brute_force"], rep["coverage"]
        lo, hi = bf["ci95"]
        se_bf = cov["se_brute_force"]
        for ax in axes[:, j]:
            ax.axhspan(lo, hi, color="0.85", label=f"brute force {bf['episodes']:,} "
                       f"({bf['nmac']:,} NMAC), 95 %")
            ax.axhline(bf["p_nmac"], color="0.4", lw=1)
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
            ax.set_ylabel("P(NMAC)")
        ax = axes[0, j]
        for i, r in enumerate(rep["runs"]):
            a, b = r["p_nmac_ci95"]
            ok = abs(r["p_nmac"] - bf["p_nmac"]) <= 1.96 * math.hypot(r["se"], se_bf)
            ax.errorbar(i, r["p_nmac"], yerr=[[r["p_nmac"] - a], [b - r["p_nmac"]]], fmt="o",
                        ms=2, lw=0.8, color="C0" if ok else "C3")
        ax.set_title(f"{rep['policy']} on {Path(rep['scenario']).stem}, {rep['budget']:,} "
                     f"episodes\n{cov['runs']} runs: {cov['consistent']} agree, "
                     f"{cov['pooled']} with the others' mean", fontsize=8)
        ax.set_xlabel("IS run (seed)")
        ax.legend(fontsize=6, loc="lower right")
        rp, ax = cov["replicated_4"], axes[1, j]
        for g, (m, h) in enumerate(zip(rp["estimates"], rp["half_widths"], strict=True)):
            ok = abs(m - bf["p_nmac"]) <= math.hypot(h, 1.96 * se_bf)
            ax.errorbar(g, m, yerr=h, fmt="s", ms=3, color="C2" if ok else "C3")
        ax.set_title(f"--replicates 4 (t, 3 df), {4 * rep['budget']:,} episodes\n"
                     f"{rp['groups']} runs: {rp['consistent']} agree, {rp['pooled']} with the "
                     "others' mean", fontsize=8)
        ax.set_xlabel("replicated run (seed)")
    fig.tight_layout()
    fig.savefig(HERE / "validation.png", dpi=100)


if __name__ == "__main__":
    main()
