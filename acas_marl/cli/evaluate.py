"""``acas-marl evaluate``: a policy and the baseline on the same Monte-Carlo encounters."""

from __future__ import annotations

import argparse
import contextlib
import shlex
import sys
from pathlib import Path
from typing import Any

from acas_marl.cli.avoiders import add_avoider_period, avoider_params
from acas_marl.errors import UserError
from acas_marl.evaluation.controllers import Controller, load_policy
from acas_marl.evaluation.distributed import ControllerRecipe, evaluate_on_ray
from acas_marl.evaluation.engine import (
    EpisodeResults,
    baseline_controllers,
    d_safe,
    policy_controllers,
    primary_aircraft,
    scripted_controllers,
    trajectory_shape,
)
from acas_marl.evaluation.files import (
    ResultDirectory,
    write_episodes_csv,
    write_summary,
    write_trajectories,
)
from acas_marl.evaluation.multi_agent import format_per_aircraft, per_aircraft_summary
from acas_marl.evaluation.oracle import (
    avoidable,
    check_oracle_scenario,
    conditional_nmac,
    format_oracle,
)
from acas_marl.evaluation.report import BASELINE, format_report
from acas_marl.evaluation.summary import compare, summarize
from acas_marl.evaluation.workers import default_workers, encounters_parallel, run_parallel
from acas_marl.policy_file import is_mappo_policy
from acas_marl.run_record import apply_policy_settings, resolve_policy, scenario_for
from acas_marl.seeding import EVAL_SEED_BASE, eval_seeds
from acas_marl.sim.scenario import Scenario

#: The most memory the recorded tracks of a run (policy and baseline together) may take.
TRAJECTORY_MEMORY_LIMIT = 2 * 1024**3

# --- the command ------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", required=True,
                        help="SB3 model .zip (or a training run directory), 'pretrained' (the "
                             "policy shipped with acas_marl), 'baseline' (straight flight) or a "
                             "scripted avoider: mvp, vo, mdp (docs/baselines.md), fly_to_goal")
    add_avoider_period(parser)
    parser.add_argument("--episodes", type=int, default=1000,
                        help="Monte-Carlo encounters per run (default 1000)")
    parser.add_argument("--seed", type=int, default=0,
                        help="evaluation seed: episode k resets with seed 10^9 (1 + SEED) + k "
                             "(default 0)")
    parser.add_argument("--out", default=None,
                        help="output directory for summary.json, episodes.csv and "
                             "trajectories.npz, put in place all at once when the run ends "
                             "(default: print only)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the results already in --out (default: refuse them)")
    parser.add_argument("--scenario", default=None,
                        help="scenario name or YAML path (default: the scenario.yaml beside the "
                             "policy if there is one, else paper)")
    parser.add_argument("--batch", type=int, default=None,
                        help="encounters simulated at once (default: 4096 for a run a network "
                             "flies, 2048 for scripted runs such as the baseline; results do "
                             "not depend on it)")
    parser.add_argument("--workers", type=int, default=None,
                        help="processes sharing the encounters (default: every core this "
                             f"process may use, {default_workers()} here); with --ray: Ray "
                             "tasks in flight at once (default: the cluster's CPUs); the "
                             "results do not depend on it")
    parser.add_argument("--trajectories", type=int, default=1000,
                        help="record the per-step tracks of the first K episodes of each run "
                             "for the plots (default 1000; 0: none)")
    parser.add_argument("--trajectory-stride", type=int, default=5,
                        help="record every n-th step of those tracks (default 5)")
    parser.add_argument("--worst", type=int, default=10,
                        help="worst encounters listed in summary.json (default 10)")
    parser.add_argument("--oracle", action="store_true",
                        help="also report P(NMAC | avoidable) and the count of unavoidable "
                             "encounters (acas_marl.evaluation.oracle: a turn-hold-return "
                             "search; needs every other aircraft scripted)")
    parser.add_argument("--rewards", action="store_true",
                        help="also compute the rewards, for each episode's return (the "
                             "'return' column and statistic; without: nan and null, and "
                             "the run is faster)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="fly the episodes as Ray tasks: 'local' (a Ray instance on this "
                             "machine for the run), 'auto' (the cluster this machine belongs "
                             "to) or a cluster address; same results as without (needs "
                             "acas_marl[ray]; docs/scaling.md)")
    parser.add_argument("--trust-policy", action="store_true",
                        help="load the policy with SB3's own loader, which unpickles the file "
                             "and so runs any code it carries: only for files you trust "
                             "(default: the safe loader, PPO/A2C MlpPolicy zips; "
                             "docs/security.md)")


def _check_memory(sc: Scenario, args: argparse.Namespace, runs: int) -> None:
    """Refuse, before anything runs, a track buffer beyond :data:`TRAJECTORY_MEMORY_LIMIT`."""
    shape = trajectory_shape(sc, args.episodes, args.trajectories, args.trajectory_stride)
    K, L, N, F = shape
    need = 4 * K * L * N * F * runs
    if need > TRAJECTORY_MEMORY_LIMIT:
        raise UserError(
            f"--trajectories {args.trajectories} would hold {need / 1024**3:.1f} GiB of tracks, "
            f"more than the {TRAJECTORY_MEMORY_LIMIT / 1024**3:g} GiB allowed ({K} episodes x "
            f"{L} points for the step limit of {sc.max_steps} steps (t_episode / dt) at "
            f"--trajectory-stride {args.trajectory_stride} x {N} aircraft x {F} fields x {runs} "
            "runs); lower --trajectories (0: none) or raise --trajectory-stride"
        )


def load_controller(path: Path, scenario: Any, trust: bool = False) -> Controller:
    """A policy file as a batched controller: a MAPPO / IPPO file
    (:func:`acas_marl.policy_file.is_mappo_policy`; needs the extra ``[torchrl]``) by
    :func:`acas_marl.training.mappo_eval.load_mappo_controller`, an SB3 zip by
    :func:`acas_marl.evaluation.load_policy`."""
    if is_mappo_policy(path):
        try:
            from acas_marl.training.mappo_eval import load_mappo_controller
        except ImportError as exc:
            raise UserError(f"policy {str(path)!r} is a MAPPO policy file, which needs "
                            f"acas_marl[torchrl] ({exc})") from None
        return load_mappo_controller(path, scenario)
    return load_policy(path, scenario, trust=trust)


def run(args: argparse.Namespace) -> int:
    with contextlib.ExitStack() as stack:
        return _run(args, stack)


def _run(args: argparse.Namespace, stack: contextlib.ExitStack) -> int:
    if args.episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {args.episodes}")
    if args.batch is not None and args.batch < 1:
        raise UserError(f"--batch must be >= 1, got {args.batch}")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    if args.trajectories < 0 or args.trajectory_stride < 1:
        raise UserError("--trajectories must be >= 0 and --trajectory-stride >= 1")
    avoider_params(args)  # checked before anything runs
    policy = resolve_policy(args.policy)
    kind, ppath = policy.kind, policy.path
    sc, sc_name = scenario_for(args.scenario, policy)
    applied = None
    if args.scenario is not None:  # another scenario: fly it with the policy's own settings
        sc, applied = apply_policy_settings(sc, policy)
    if not any(ac.control == "learn" for ac in sc.aircraft):
        raise UserError(f"scenario {sc_name!r} has no learning aircraft to evaluate")
    try:
        seeds = eval_seeds(args.seed, args.episodes)
    except ValueError as exc:
        raise UserError(f"--seed/--episodes: {exc}") from None
    _check_memory(sc, args, 1 if kind == "baseline" else 2)
    out = None  # locked, checked and staged before the run: no surprise at its end
    if args.out is not None:
        out = stack.enter_context(ResultDirectory(args.out, overwrite=args.overwrite))
    runs: dict[str, dict[int, Controller]] = {}
    if args.oracle:
        check_oracle_scenario(sc, primary_aircraft(sc))
    if kind == "baseline":
        policy_name = "baseline"
    elif kind == "scripted":
        policy_name = args.policy
        try:
            runs["policy"] = scripted_controllers(sc, args.policy, **avoider_params(args))
        except ValueError as exc:
            raise UserError(f"--policy {args.policy}: {exc}") from None
    else:
        assert ppath is not None
        import torch

        torch.set_num_threads(1)
        if args.ray is not None and is_mappo_policy(ppath):
            raise UserError("--ray: MAPPO / IPPO policies are evaluated in this process only "
                            "(drop --ray)")
        ctrl = load_controller(ppath, sc, trust=args.trust_policy)
        policy_name = "pretrained" if kind == "pretrained" else str(ppath)
        runs["policy"] = policy_controllers(sc, ctrl)
    runs["baseline"] = baseline_controllers(sc)
    results: dict[str, EpisodeResults] = {}
    from tqdm import tqdm

    # drawn once for both runs here (Ray workers draw their own shards')
    init = (encounters_parallel(sc, seeds, args.workers) if args.ray is None or args.oracle
            else None)
    if args.ray is not None:  # the same runs as Ray tasks (acas_marl.evaluation.distributed)
        results = evaluate_on_ray(
            sc, seeds, _recipes(runs, kind, args, ppath), args.ray, args.workers,
            batch=args.batch, record=args.trajectories, record_stride=args.trajectory_stride,
            show_progress=not args.no_progress, rewards=args.rewards)
    for name, ctrls in runs.items() if args.ray is None else ():
        with tqdm(total=args.episodes, desc=name, unit="ep", disable=args.no_progress,
                  dynamic_ncols=True, smoothing=0.1, file=sys.stderr) as bar:
            results[name] = run_parallel(
                sc, seeds, ctrls, workers=args.workers, batch=args.batch,
                record=args.trajectories, record_stride=args.trajectory_stride,
                progress=bar.update, initial_states=init, rewards=args.rewards,
            )
    if "policy" not in results:  # --policy baseline: the policy is the baseline
        results["policy"] = results["baseline"]
    i0 = primary_aircraft(sc)
    summary: dict[str, Any] = {
        "scenario": sc.name,
        "scenario_arg": sc_name,
        "applied_settings": applied,
        "heading_encoding": sc.observation.heading_encoding,
        "episodes": args.episodes,
        "seed": args.seed,
        "seeds": f"{EVAL_SEED_BASE} * (1 + seed) + k, k = 0 .. episodes - 1",
        "policy_name": policy_name,
        "avoider_period": args.avoider_period,
        "replay": shlex.join(
            ["acas-marl", "render", "--policy", args.policy]
            + ([] if args.scenario is None else ["--scenario", args.scenario])
        ) + " --seed SEED --out encounter.gif",
        "policy_path": None if ppath is None else str(ppath),
        "batch": {name: res.extra.get("batch", args.batch) for name, res in results.items()},
        "workers": (default_workers() if args.workers is None else args.workers)
                   if args.ray is None else results["baseline"].extra["workers"],
        "primary_aircraft": sc.aircraft[i0].name,
        "n_aircraft": len(sc.aircraft),
        "r_nmac": min((sc.aircraft[i0].r_collision + ac.r_collision
                       for j, ac in enumerate(sc.aircraft) if j != i0), default=None),
        "baseline_name": BASELINE,
        "d_safe": d_safe(sc, i0),
        "policy": summarize(results["policy"], worst=args.worst),
        "baseline": summarize(results["baseline"], worst=args.worst),
    }
    summary.update(compare(results["policy"], results["baseline"]))
    if len(sc.learning_agents) > 1:  # every aircraft: acas_marl.evaluation.multi_agent

        summary["per_aircraft"] = per_aircraft_summary(results["policy"], results["baseline"])
    summary["wall_s"] = sum(r.wall_s for k, r in results.items() if k in runs)
    if args.ray is not None:
        r0 = results["baseline"].extra
        summary["ray"] = {"address": args.ray, "shards": r0["shards"],
                          "worker_pids": r0["worker_pids"],
                          "retried": sum(results[k].extra["retried"] for k in runs)}
    if args.oracle:
        assert init is not None
        mask = avoidable(sc, init).avoidable
        summary["oracle"] = {k: conditional_nmac(results[k], mask) for k in ("policy", "baseline")}
    print(format_report(summary))
    if "per_aircraft" in summary:
        print(format_per_aircraft(summary["per_aircraft"]))
    if args.oracle:
        print(format_oracle(summary["oracle"], ("policy", "baseline")))
    if out is not None:
        _write(out, summary, results, kind, args)
    return 0


def _recipes(runs: dict[str, dict[int, Controller]], kind: str, args: argparse.Namespace,
             ppath: Any) -> dict[str, ControllerRecipe]:
    """What each Ray worker needs to build the controllers of ``runs`` itself."""
    recipes = {"baseline": ControllerRecipe("baseline")}
    if kind == "scripted":
        recipes["policy"] = ControllerRecipe("scripted", name=args.policy,
                                             params=avoider_params(args))
    elif "policy" in runs:
        recipes["policy"] = ControllerRecipe.from_file(ppath, trust=args.trust_policy)
    return {k: recipes[k] for k in runs}


def _write(out: ResultDirectory, summary: dict[str, Any], results: dict[str, EpisodeResults],
           kind: str, args: argparse.Namespace) -> None:
    """The result files into the staging folder, summary.json last, then all in place."""
    written = {k: results[k] for k in ("policy", "baseline")}
    if kind == "baseline":
        written = {"baseline": results["baseline"]}
    assert out.staging is not None
    names = ["episodes.csv"] + (["trajectories.npz"] if args.trajectories > 0 else [])
    try:
        write_episodes_csv(out.staging / "episodes.csv", written)
        if args.trajectories > 0:
            write_trajectories(out.staging / "trajectories.npz", written)
        write_summary(out.staging / "summary.json", summary)
    except OSError as exc:
        raise UserError(f"--out {args.out}: cannot write the results "
                        f"({exc.strerror or exc}); nothing was changed there") from None
    out.commit()
    gone = [n for n in out.replaced if n not in names and n != "summary.json"]
    note = (" (replacing the earlier results" + (f"; removed: {', '.join(gone)}" if gone else "")
            + ")") if out.replaced else ""
    print(f"\nwrote {args.out}: {', '.join(names)}, summary.json{note}")
