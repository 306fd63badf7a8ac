"""``acas-marl estimate``: P(NMAC) of a policy by cross-entropy importance sampling.

The encounters are the scenario's, written as a function of its uniform and choice draws
(:mod:`acas_marl.evaluation.rare_events`); a cross-entropy search adapts a proposal towards
NMAC, then a fresh sample from it gives the importance-weighted P(NMAC), its standard error,
coefficient of variation, effective sample size and a 95 % interval. docs/rare_events.md.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.errors import UserError
from acas_marl.evaluation.controllers import Controller, load_policy
from acas_marl.evaluation.engine import (
    baseline_controllers,
    policy_controllers,
    scripted_controllers,
)
from acas_marl.evaluation.files import ResultDirectory, write_summary
from acas_marl.evaluation.importance import (
    ReplicatedRun,
    StratifiedRun,
    replicated_estimate,
    stratified_estimate,
)
from acas_marl.evaluation.rare_events import (
    EncounterSpace,
    Estimate,
    ImportanceRun,
    Sample,
    estimate,
    r_nmac,
    simulator,
)
from acas_marl.evaluation.subset import subset_simulation
from acas_marl.run_record import apply_policy_settings, resolve_policy, scenario_for
from acas_marl.sim.scenario import Scenario


@dataclass
class Flown:
    """A policy resolved like ``evaluate`` does, on its scenario."""

    scenario: Scenario
    scenario_arg: str
    applied: str | None
    controllers: dict[int, Controller]
    policy_name: str


def add_policy_arguments(parser: argparse.ArgumentParser) -> None:
    """``--policy``, ``--scenario``, ``--seed``, ``--batch``, ``--trust-policy``."""
    parser.add_argument("--policy", required=True,
                        help="SB3 model .zip (or a training run directory), 'pretrained', "
                             "'baseline' (straight flight) or a scripted avoider: mvp, vo, mdp, "
                             "fly_to_goal")
    parser.add_argument("--scenario", default=None,
                        help="scenario name or YAML path (default: the scenario.yaml beside the "
                             "policy if there is one, else paper)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of every random draw of the search (default 0)")
    parser.add_argument("--batch", type=int, default=4096,
                        help="encounters simulated at once (default 4096)")
    parser.add_argument("--trust-policy", action="store_true",
                        help="load the policy with SB3's own loader, which unpickles the file: "
                             "only for files you trust (docs/security.md)")


def fly(args: argparse.Namespace) -> Flown:
    """The scenario and controllers of ``--policy`` / ``--scenario`` (as ``evaluate``)."""
    policy = resolve_policy(args.policy)
    sc, sc_name = scenario_for(args.scenario, policy)
    applied = None
    if args.scenario is not None:
        sc, applied = apply_policy_settings(sc, policy)
    if not any(ac.control == "learn" for ac in sc.aircraft):
        raise UserError(f"scenario {sc_name!r} has no learning aircraft to evaluate")
    if policy.kind == "baseline":
        return Flown(sc, sc_name, applied, baseline_controllers(sc), "baseline")
    if policy.kind == "scripted":
        try:
            return Flown(sc, sc_name, applied, scripted_controllers(sc, args.policy), args.policy)
        except ValueError as exc:
            raise UserError(f"--policy {args.policy}: {exc}") from None
    assert policy.path is not None
    import torch

    torch.set_num_threads(1)
    ctrl = load_policy(policy.path, sc, trust=args.trust_policy)
    name = "pretrained" if policy.kind == "pretrained" else str(policy.path)
    return Flown(sc, sc_name, applied, policy_controllers(sc, ctrl), name)


def space_of(sc: Scenario) -> EncounterSpace:
    try:
        return EncounterSpace(sc)
    except ValueError as exc:
        raise UserError(f"scenario {sc.name!r}: {exc}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_policy_arguments(parser)
    parser.add_argument("--method", choices=("stratified", "single", "subset"),
                        default="stratified",
                        help="stratified: one CE search per combination of start choices "
                             "(default); single: one proposal over the whole space; subset: "
                             "subset simulation per stratum (--stage-size episodes per level, "
                             "default 1000; --budget unused)")
    parser.add_argument("--budget", type=int, default=100_000,
                        help="episodes in all, CE stages included (default 100000)")
    parser.add_argument("--stage-fraction", type=float, default=0.5,
                        help="at most this share of the budget adapts the proposal, before the "
                             "--refine stages (default 0.5)")
    parser.add_argument("--spread", type=float, default=1.5,
                        help="widen the final proposal's standard deviations by this factor "
                             "(default 1.5)")
    parser.add_argument("--refine", type=int, default=2,
                        help="CE stages after the NMAC level is reached, each refitting the "
                             "proposal on every failure found so far (default 2; 0: keep the "
                             "first fit that reaches it)")
    parser.add_argument("--refine-spread", type=float, default=3.0,
                        help="widen the proposal each refinement stage draws from by this "
                             "factor, to find the rest of the failure set (default 3)")
    parser.add_argument("--stage-size", type=int, default=None,
                        help="episodes per CE stage (default: from the budget, 200 to 2000)")
    parser.add_argument("--rho", type=float, default=0.1,
                        help="CE elite quantile (default 0.1)")
    parser.add_argument("--defensive", type=float, default=0.1,
                        help="share of the nominal distribution in the proposal; bounds every "
                             "weight by 1 / share (default 0.1)")
    parser.add_argument("--replicates", type=int, default=1,
                        help="split the budget into this many independent stratified runs and "
                             "give their mean with a t interval from their spread, which also "
                             "sees a failure region one run's search missed (default 1: one "
                             "run, normal interval; docs/rare_events.md#validation)")
    parser.add_argument("--out", default=None,
                        help="directory for summary.json and episodes.csv (default: print only)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the results already in --out")


def run(args: argparse.Namespace) -> int:
    with contextlib.ExitStack() as stack:
        return _run(args, stack)


def _check(args: argparse.Namespace) -> None:
    if args.budget < 100:
        raise UserError(f"--budget must be >= 100, got {args.budget}")
    if not 0.0 < args.stage_fraction < 1.0:
        raise UserError(f"--stage-fraction must lie in (0, 1), got {args.stage_fraction}")
    if not 0.0 < args.rho < 1.0:
        raise UserError(f"--rho must lie in (0, 1), got {args.rho}")
    if not 0.0 < args.defensive < 1.0:
        raise UserError(f"--defensive must lie in (0, 1), got {args.defensive}")
    if not args.spread >= 1.0:
        raise UserError(f"--spread must be >= 1, got {args.spread}")
    if not args.refine_spread >= 1.0:
        raise UserError(f"--refine-spread must be >= 1, got {args.refine_spread}")
    if args.refine < 0:
        raise UserError(f"--refine must be >= 0, got {args.refine}")
    if args.stage_size is not None and args.stage_size < 10:
        raise UserError(f"--stage-size must be >= 10, got {args.stage_size}")
    if args.batch < 1:
        raise UserError(f"--batch must be >= 1, got {args.batch}")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    if args.replicates < 1:
        raise UserError(f"--replicates must be >= 1, got {args.replicates}")
    if args.replicates > 1 and args.method != "stratified":
        raise UserError(f"--replicates {args.replicates} needs --method stratified")


def _run(args: argparse.Namespace, stack: contextlib.ExitStack) -> int:
    _check(args)
    flown = fly(args)
    sc = flown.scenario
    space = space_of(sc)
    out = None
    if args.out is not None:
        out = stack.enter_context(ResultDirectory(args.out, overwrite=args.overwrite))
    if flown.applied:
        print(f"policy settings applied to the scenario: {flown.applied}", file=sys.stderr)
    sim = simulator(sc, flown.controllers, batch=args.batch)
    t0 = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    kw = {"stage_fraction": args.stage_fraction, "n_stage": args.stage_size, "rho": args.rho,
          "defensive": args.defensive, "spread": args.spread, "refine": args.refine,
          "refine_spread": args.refine_spread}
    if args.method == "subset":
        return _subset(args, flown, space, sim, out, t0)
    if args.replicates > 1:
        return _replicated(args, flown, space, sim, out, t0, kw)
    result: ImportanceRun | StratifiedRun
    try:
        if args.method == "stratified":
            result = stratified_estimate(space, sim, r_nmac(sc), args.budget, rng, **kw)
        else:
            result = estimate(space, sim, r_nmac(sc), args.budget, rng, **kw)
    except ValueError as exc:
        raise UserError(f"--budget {args.budget}: {exc}") from None
    wall = time.perf_counter() - t0
    summary = summarize_run(result, flown, args, wall)
    print(format_estimate(summary))
    if out is not None:
        assert out.staging is not None
        if isinstance(result, StratifiedRun):
            sample, stratum = result.samples()
        else:
            sample = Sample.concat([result.ce.samples, result.final])
            stratum = np.zeros(sample.stage.shape[0], dtype=np.int64)
        try:
            write_samples(out.staging / "episodes.csv", space, sample, stratum)
            write_summary(out.staging / "summary.json", summary)
        except OSError as exc:
            raise UserError(f"--out {args.out}: cannot write the results ({exc})") from None
        out.commit()
        print(f"\nwrote {args.out}: episodes.csv, summary.json")
    return 0


def _replicated(args: argparse.Namespace, flown: Flown, space: EncounterSpace, sim: Any,
                out: ResultDirectory | None, t0: float, kw: dict[str, Any]) -> int:
    """``--replicates B``: B stratified runs, their mean and t interval; summary.json only."""
    try:
        rep: ReplicatedRun = replicated_estimate(space, sim, r_nmac(flown.scenario),
                                                 args.budget, args.seed, args.replicates, **kw)
    except ValueError as exc:
        raise UserError(f"--budget {args.budget} --replicates {args.replicates}: {exc}") from None
    wall = time.perf_counter() - t0
    each = [summarize_run(r, flown, args, 0.0) for r in rep.runs]
    e = rep.estimate
    summary = {
        "method": "cross-entropy importance sampling (stratified), replicated",
        "scenario": flown.scenario.name, "scenario_arg": flown.scenario_arg,
        "applied_settings": flown.applied, "policy_name": flown.policy_name,
        "seed": args.seed, "budget": args.budget, "settings": settings(args),
        "replicates": args.replicates,
        "replicate_seeds": rep.seeds, "r_nmac": rep.threshold,
        "estimate": e.to_dict() | {"interval": f"t, {args.replicates - 1} degrees of freedom"},
        "p_nmac_ci95_normal_within": list(rep.normal_ci95),
        "episodes_total": sum(x["episodes_total"] for x in each),
        "episodes_flown": sum(x["episodes_flown"] for x in each),
        "ce_reached_nmac": rep.reached,
        "replicate_estimates": [{"seed": sd, **x["estimate"], "ce_reached_nmac":
                                 x["ce_reached_nmac"], "warnings": x["warnings"]}
                                for sd, x in zip(rep.seeds, each, strict=True)],
        "wall_s": wall,
    }
    lo, hi = e.ci95
    print(f"P(NMAC) of policy {flown.policy_name} on scenario {flown.scenario.name!r} "
          f"(cross-entropy importance sampling, {args.replicates} replicates of "
          f"{args.budget // args.replicates} episodes, seeds {rep.seeds[0]}-{rep.seeds[-1]})\n"
          "  replicates: " + ", ".join(_num(r.estimate.p) for r in rep.runs)
          + f"\n  P(NMAC) = {_num(e.p)}  (se {_num(e.se)} from the replicates' spread, cv "
          f"{_num(e.cv)}, relative half-width "
          f"{_num(None if e.p <= 0 else (hi - e.p) / e.p)})\n"
          f"  95 % interval [{_num(lo)}, {_num(hi)}] (t, {args.replicates - 1} degrees of "
          f"freedom; from the replicates' own se: [{_num(rep.normal_ci95[0])}, "
          f"{_num(rep.normal_ci95[1])}])\n  wall {wall:.1f} s")
    for sd, x in zip(rep.seeds, each, strict=True):
        for w in x["warnings"]:
            print(f"  warning (replicate seed {sd}): {w}")
    _write_summary_only(out, summary, args.out)
    return 0


def _write_summary_only(out: ResultDirectory | None, summary: dict[str, Any], where: str
                        ) -> None:
    """The runs that write summary.json alone (--replicates, --method subset): written and
    committed, or one line naming the directory that could not be written."""
    if out is None:
        return
    assert out.staging is not None
    try:
        write_summary(out.staging / "summary.json", summary)
    except OSError as exc:
        raise UserError(f"--out {where}: cannot write the results ({exc})") from None
    out.commit()
    print(f"\nwrote {where}: summary.json")


def _subset(args: argparse.Namespace, flown: Flown, space: EncounterSpace, sim: Any,
            out: ResultDirectory | None, t0: float) -> int:
    """``--method subset``: subset simulation; summary.json only."""
    n = args.stage_size or 1000
    try:
        p, cv, runs = subset_simulation(space, sim, r_nmac(flown.scenario),
                                        np.random.default_rng(args.seed), n=n)
    except ValueError as exc:
        raise UserError(f"--method subset: {exc}") from None
    half = None if cv is None else 1.959963984540054 * cv * p
    summary = {
        "method": "subset simulation", "scenario": flown.scenario.name,
        "policy_name": flown.policy_name, "seed": args.seed, "episodes_per_level": n,
        "episodes_total": sum(r.episodes for r in runs), "p_nmac": p, "cv_approx": cv,
        "p_nmac_ci95_approx": None if half is None else [max(0.0, p - half), p + half],
        "strata": [{"stratum": list(r.stratum.k), "p_nominal": r.stratum.prob,
                    "p_given_stratum": r.p, "cv_approx": r.cv, "levels_m": r.levels,
                    "episodes": r.episodes, "reached_nmac": r.reached} for r in runs],
        "wall_s": time.perf_counter() - t0,
    }
    ci = summary["p_nmac_ci95_approx"]
    print(f"P(NMAC) of policy {flown.policy_name} on scenario {flown.scenario.name!r} "
          f"(subset simulation, seed {args.seed})\n"
          f"  {summary['episodes_total']} episodes, levels per stratum (m): "
          + "; ".join(", ".join(f"{v:.2f}" for v in r.levels) for r in runs)
          + f"\n  P(NMAC) = {_num(p)}  (approximate cv {_num(cv)}: chain correlation "
          "ignored, so the error is understated)"
          + ("" if ci is None else f"\n  approximate 95 % interval [{_num(ci[0])}, {_num(ci[1])}]"))
    _write_summary_only(out, summary, args.out)
    return 0


def summarize_run(result: ImportanceRun | StratifiedRun, flown: Flown,
                  args: argparse.Namespace, wall: float) -> dict[str, Any]:
    """summary.json of ``estimate``: the estimate, the CE stages and the final proposal(s)."""
    est = result.estimate
    if isinstance(result, StratifiedRun):
        total, n_ce, reached = result.episodes, result.episodes_ce, result.reached
        detail: dict[str, Any] = {"strata": result.describe(space_of(flown.scenario))}
        stages = [h for r in result.runs for h in r.ce.history]
    else:
        n_ce = int(result.ce.samples.stage.shape[0])
        total, reached = n_ce + int(result.final.stage.shape[0]), result.ce.reached
        detail = {"ce_stages": result.ce.history, "proposal": result.ce.proposal.describe(),
                  "ce_refinement_stages": result.ce.refined, "refine_room": result.refine_room}
        stages = result.ce.history
    crude = est.crude_equivalent()
    every = result.samples()[0] if isinstance(result, StratifiedRun) else Sample.concat(
        [result.ce.samples, result.final])
    n_flown = int(np.isfinite(every.score).sum())
    return {
        "method": f"cross-entropy importance sampling ({args.method})",
        "scenario": flown.scenario.name, "scenario_arg": flown.scenario_arg,
        "applied_settings": flown.applied, "policy_name": flown.policy_name,
        "seed": args.seed, "budget": args.budget, "settings": settings(args),
        "episodes_total": total, "episodes_ce": n_ce, "episodes_flown": n_flown,
        "r_nmac": result.threshold,
        "estimate": est.to_dict(),
        "crude_mc_equivalent_episodes": crude,
        "efficiency_vs_crude": None if crude is None else crude / n_flown,
        "ce_reached_nmac": reached, "levels_m": [h["level_m"] for h in stages],
        **detail,
        "coordinates": space_of(flown.scenario).labels(),
        "warnings": warnings(est, reached) + refine_notes(result, args.refine) + (
            stratum_notes(result) if isinstance(result, StratifiedRun) else []),
        "wall_s": wall,
    }


def settings(args: argparse.Namespace) -> dict[str, Any]:
    """The search's settings as asked (defaults filled in; ``stage_size`` None: from the
    budget), for the summary; what each search did is in its stages' records."""
    return {"method": args.method, "stage_fraction": args.stage_fraction,
            "stage_size": args.stage_size, "rho": args.rho, "defensive": args.defensive,
            "spread": args.spread, "refine": args.refine, "refine_spread": args.refine_spread}


def warnings(est: Estimate, reached: bool) -> list[str]:
    """When not to trust the estimate (docs/rare_events.md#when-to-trust-it)."""
    out = []
    if not reached and est.failures < 100:
        out.append("a CE search did not reach the NMAC level: the proposal may miss failure "
                   "regions; raise --budget or --stage-fraction")
    if est.failures == 0:
        out.append("no NMAC in the final sample: the estimate 0 has no interval")
    elif est.failures < 30 or est.ess_failures < 30:
        out.append(f"few failures ({est.failures}, ESS of their weights {est.ess_failures:.1f}): "
                   "the normal interval is unreliable")
    if est.max_weight_share > 0.2:
        out.append(f"one episode carries {100 * est.max_weight_share:.0f} % of the estimate: "
                   "weight degeneracy")
    return out


def refine_notes(result: ImportanceRun | StratifiedRun, asked: int) -> list[str]:
    """The refinement stages a search's share of the budget had no room for."""
    runs = result.runs if isinstance(result, StratifiedRun) else [result]
    room = min(r.refine_room for r in runs)
    if room >= asked:
        return []
    return [f"the budget leaves room for {room} of the --refine {asked} refinement stages "
            f"(each search needs {asked + 1} stages beyond its CE share): raise --budget"]


def stratum_notes(result: StratifiedRun) -> list[str]:
    """A stratum whose CE search stopped short of NMAC: it is estimated, but maybe as 0."""
    return [f"stratum {st.k} (p {st.prob:.3g}): CE stopped at "
            f"{min(h['level_m'] for h in r.ce.history):.2f} m, above the NMAC distance; its "
            f"final sample has {r.estimate.failures} NMAC(s), P(NMAC | stratum) = "
            f"{r.estimate.p:.3g}"
            for st, r in zip(result.strata, result.runs, strict=True) if not r.ce.reached]


def _num(x: float | None, fmt: str = ".3g") -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, fmt)


def format_estimate(s: dict[str, Any]) -> str:
    e = s["estimate"]
    lo, hi = e["p_nmac_ci95"]
    lines = [
        f"P(NMAC) of policy {s['policy_name']} on scenario {s['scenario']!r} "
        f"(cross-entropy importance sampling, seed {s['seed']})",
        f"  CE stages: {len(s['levels_m'])}, {s['episodes_ce']} episodes, "
        "levels (m): " + ", ".join(f"{v:.2f}" for v in s["levels_m"])
        + ("" if s["ce_reached_nmac"] else "  (NMAC level NOT reached)"),
        f"  final sample: {e['episodes']} episodes, {e['failures']} with an NMAC"
        + ("" if s["episodes_flown"] == s["episodes_total"] else
           f"  ({s['episodes_flown']} of all {s['episodes_total']} draws flown; the others are "
           "starts the scenario redraws, weight 0)"),
        f"  P(NMAC) = {_num(e['p_nmac'])}  (se {_num(e['se'])}, cv {_num(e['cv'])}, "
        f"relative half-width {_num(e['relative_half_width'])})",
        f"  95 % interval [{_num(lo)}, {_num(hi)}] (normal, importance-weighted)",
        f"  ESS: all weights {e['ess']:.0f} of {e['episodes']}, failures' weights "
        f"{e['ess_failures']:.1f}; largest share of one episode {e['max_weight_share']:.3f}",
        f"  crude Monte Carlo would need {_num(s['crude_mc_equivalent_episodes'], '.3g')} "
        f"episodes for this relative error ({_num(s['efficiency_vs_crude'], '.3g')}x the "
        f"{s['episodes_flown']} flown here)",
        f"  wall {s['wall_s']:.1f} s",
    ]
    lines += [f"  warning: {w}" for w in s["warnings"]]
    return "\n".join(lines)


def write_samples(path: Path, space: EncounterSpace, sample: Sample,
                  stratum: np.ndarray) -> None:
    """episodes.csv: one row per episode; ``stage`` -1 is the final sample the estimate uses,
    ``weight`` = p / q of the proposal it was drawn from, within its ``stratum`` (the
    stratified estimate is sum_k p_k mean(weight nmac) over the final rows of stratum k;
    summary.json gives p_k); coordinates of the stratum's space and initial states."""
    sc = space.scenario
    head = ["stratum", "stage", "episode", "weight", "log_p", "log_q", "nmac", "min_d_sep"]
    head += [f"{ac.name}.{f}0" for ac in sc.aircraft for f in ("x", "y", "psi")]
    w = sample.weight
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(head)
        for e in range(sample.stage.shape[0]):
            wr.writerow([int(stratum[e]), int(sample.stage[e]), e, repr(float(w[e])),
                         repr(float(sample.log_p[e])), repr(float(sample.log_q[e])),
                         int(sample.nmac[e]), repr(float(sample.score[e]))]
                        + [repr(float(x)) for x in sample.init[e].ravel()])
