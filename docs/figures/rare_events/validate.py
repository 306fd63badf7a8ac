"""Validation of acas-marl estimate against brute force (docs/rare_events.md#validation).

    python docs/figures/rare_events/validate.py [--repeats R] [--quick]

For each case (policy, scenario): a crude Monte-Carlo run of 10^6 nominal encounters through
the same parametrisation and engine (seed 12345; cached in brute_CASE.json), then R
stratified importance-sampling runs (acas-marl estimate's default; seeds 0 .. R-1) at a
fixed budget; writes validation.json and validation.png beside this file.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from acas_marl.evaluation.controllers import load_policy
from acas_marl.evaluation.engine import baseline_controllers, policy_controllers
from acas_marl.evaluation.importance import stratified_estimate
from acas_marl.evaluation.rare_events import EncounterSpace, draw, r_nmac, simulator
from acas_marl.evaluation.stats import clopper_pearson
from acas_marl.run_record import apply_policy_settings, resolve_policy, scenario_for

HERE = Path(__file__).resolve().parent
#: name -> (policy, scenario or None, IS budget)
CASES = {
    "straight_paper": ("baseline", None, 5_000),
    "pretrained_psi4": ("pretrained", str(HERE / "paper_psi4.yaml"), 10_000),
    "pretrained_paper": ("pretrained", None, 50_000),
}


def setup(policy: str, scenario: str | None):  # type: ignore[no-untyped-def]
    import torch

    torch.set_num_threads(1)
    pol = resolve_policy(policy)
    sc, _ = scenario_for(scenario, pol)
    if scenario is not None:
        sc, _ = apply_policy_settings(sc, pol)
    if pol.path is None:
        ctrl = baseline_controllers(sc)
    else:
        ctrl = policy_controllers(sc, load_policy(pol.path, sc))
    return sc, EncounterSpace(sc), simulator(sc, ctrl)


def brute(name: str, n: int) -> dict[str, float]:
    path = HERE / f"brute_{name}.json"
    if path.is_file():
        return json.loads(path.read_text())  # type: ignore[no-any-return]
    policy, scenario, _ = CASES[name]
    _, sp, sim = setup(policy, scenario)
    t = time.perf_counter()
    k = 0
    rng = np.random.default_rng(12345)
    for _ in range(n // 100_000):
        k += int(draw(sp, sp.nominal(), sim, rng, 100_000, 0).nmac.sum())
    lo, hi = clopper_pearson(k, n)
    out = {"episodes": n, "nmac": k, "p_nmac": k / n, "ci95": [lo, hi],
           "wall_s": time.perf_counter() - t}
    path.write_text(json.dumps(out, indent=2) + "\n")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--brute", type=int, default=1_000_000)
    args = ap.parse_args()
    report = {}
    for name, (policy, scenario, budget) in CASES.items():
        bf = brute(name, args.brute)
        sc, sp, sim = setup(policy, scenario)
        runs = []
        for seed in range(args.repeats):
            t = time.perf_counter()
            r = stratified_estimate(sp, sim, r_nmac(sc), budget, np.random.default_rng(seed))
            e = r.estimate
            runs.append({"seed": seed, **e.to_dict(), "wall_s": time.perf_counter() - t,
                         "ce_reached": r.reached, "crude_equivalent": e.crude_equivalent(),
                         "given_stratum": [x.estimate.p for x in r.runs]})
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(report), figsize=(4.2 * len(report), 3.6))
    for ax, rep in zip(axes, report.values(), strict=True):
        bf = rep["brute_force"]
        lo, hi = bf["ci95"]
        ax.axhspan(lo, hi, color="0.85", label=f"brute force 10^{round(math.log10(bf['episodes']))}"
                   f" ({bf['nmac']} NMAC), 95 %")
        ax.axhline(bf["p_nmac"], color="0.4", lw=1)
        for i, r in enumerate(rep["runs"]):
            a, b = r["p_nmac_ci95"]
            ok = a <= bf["p_nmac"] <= b
            ax.errorbar(i, r["p_nmac"], yerr=[[r["p_nmac"] - a], [b - r["p_nmac"]]], fmt="o",
                        ms=3, color="C0" if ok else "C3")
        ax.set_title(f"{rep['policy']} on {Path(rep['scenario']).stem}\n"
                     f"{rep['repeats']} IS runs of {rep['budget']} episodes: "
                     f"{rep['covering_brute_force_point']} cover", fontsize=9)
        ax.set_xlabel("IS run (seed)")
        ax.set_ylabel("P(NMAC)")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(HERE / "validation.png", dpi=120)


if __name__ == "__main__":
    main()
