"""The study of who should manoeuvre when both aircraft can learn (docs/cooperative.md).

Three regimes on ``cooperative_pair``'s encounters, each against both aircraft flying straight:
(a) ownship_0 learns and ownship_1 flies straight, (b) both learn with independent rewards,
(c) both learn with the shared reward. The encounters are flown with the ``dt``, ``t_episode``
and observation settings the runs were trained with, the both-straight baseline included
(:func:`evaluation_scenario`)::

    python experiments/cooperative_study.py --a RUN_A --b RUN_B --c RUN_C \
        --out docs/cooperative/results.json --figures docs/figures/cooperative
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.errors import UserError
from acas_marl.evaluation.controllers import load_policy
from acas_marl.evaluation.engine import (
    TRAJECTORY_FIELDS,
    baseline_controllers,
    encounters,
    run_batched,
)
from acas_marl.evaluation.multi_agent import num, pct_ci, per_aircraft_summary
from acas_marl.run_record import RunDirectory
from acas_marl.seeding import eval_seeds
from acas_marl.sim.policies import StraightFlight
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import resolve_scenario

#: How the three regimes of the study are named in its table and figures.
REGIMES = {
    "a": "(a) ownship_0 learns, ownship_1 straight",
    "b": "(b) both learn, independent rewards",
    "c": "(c) both learn, shared reward",
}


# --- the study -----------------------------------------------------------------------------------
def study_controllers(scenario: Scenario, regime: str, model_path: Path) -> dict[int, Any]:
    """Controllers of a regime on ``scenario`` (two aircraft): (a) the policy flies aircraft 0
    and aircraft 1 flies straight; (b), (c) the shared policy flies both."""

    ctrl = load_policy(model_path, scenario)
    if regime == "a":
        straight = StraightFlight()
        straight.bind(scenario.aircraft[1], scenario)
        return {0: ctrl, 1: straight}
    return {0: ctrl, 1: ctrl}


def run_scenario(run_dir: Path) -> Scenario:
    """The exact scenario a training run directory was trained on."""
    record = RunDirectory(run_dir)
    if not record.is_run:
        raise UserError(f"{str(run_dir)!r} is not a training run directory (no config.json)")
    return record.scenario()


#: Scenario fields a training run may change (``env_kwargs``) that the evaluation must share.
RUN_SETTINGS = ("dt", "t_episode", "observation")


def evaluation_scenario(base: Scenario, runs: Mapping[str, Path], seeds: np.ndarray) -> Scenario:
    """``base`` with the decision interval, episode length and observation settings the runs
    were trained with (every run must agree), checked to draw the same encounters as every
    run's own scenario on ``seeds``.

    Raises:
        UserError: the runs differ in those settings, or a run's scenario draws other
            encounters than ``base``.
    """

    if not runs:
        return base
    scs = {k: run_scenario(Path(v)) for k, v in runs.items()}
    first, sc0 = next(iter(scs.items()))
    for k, sc in scs.items():
        for f in RUN_SETTINGS:
            if getattr(sc, f) != getattr(sc0, f):
                raise UserError(
                    f"runs {first!r} and {k!r} were trained with different {f} "
                    f"({getattr(sc0, f)!r} vs {getattr(sc, f)!r}); the study compares them "
                    "on one scenario"
                )
    sc = base.with_overrides(**{f: getattr(sc0, f) for f in RUN_SETTINGS})
    init = encounters(sc, seeds)
    for k, run_sc in scs.items():
        if not np.array_equal(encounters(run_sc, seeds), init):
            raise UserError(
                f"run {k!r} ({str(runs[k])!r}, scenario {run_sc.name!r}) draws other "
                f"encounters than {base.name!r}"
            )
    return sc


def study(
    runs: Mapping[str, Path],
    scenario: Scenario | str = "cooperative_pair",
    episodes: int = 2000,
    seed: int = 0,
    out: Path | None = None,
    figures: Path | None = None,
    model: str = "best_model.zip",
) -> dict[str, Any]:
    """Evaluate each regime's policy (``runs[regime]`` is its training run directory) and the
    both-straight baseline on the encounters ``eval_seeds(seed, episodes)`` of ``scenario``,
    flown with the runs' ``dt``, ``t_episode`` and observation settings
    (:func:`evaluation_scenario`), the baseline included."""

    seeds = eval_seeds(seed, episodes)
    sc = evaluation_scenario(resolve_scenario(scenario), runs, np.asarray(seeds))
    base = run_batched(sc, seeds, baseline_controllers(sc), record=episodes, record_stride=1)
    results: dict[str, Any] = {
        "scenario": sc.name,
        "dt": sc.dt,
        "t_episode": sc.t_episode,
        "heading_encoding": sc.observation.heading_encoding,
        "episodes": episodes,
        "seed": seed,
        "model": model,
        "regimes": {},
    }
    tracks: dict[str, Any] = {"baseline": base}
    for regime, run_dir in runs.items():
        ctrls = study_controllers(sc, regime, Path(run_dir) / model)
        res = run_batched(sc, seeds, ctrls, record=episodes, record_stride=1)
        tracks[regime] = res
        summary = per_aircraft_summary(res, base)
        summary["run"] = str(run_dir)
        results["regimes"][regime] = summary
    results["baseline"] = per_aircraft_summary(base, base)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=2, allow_nan=False) + "\n")
    if figures is not None:
        study_figures(results, tracks, figures)
    return results


def _entries(results: Mapping[str, Any]) -> list[tuple[str, Mapping[str, Any]]]:
    return [("both straight", results["baseline"])] + [
        (REGIMES.get(k, k), v) for k, v in results["regimes"].items()
    ]


def markdown_tables(results: Mapping[str, Any]) -> str:
    """The study's two tables in Markdown, as docs/cooperative.md shows them: safety and
    efficiency (with extra time and the mean episode length in steps), then who manoeuvres
    (with every aircraft's outcome counts)."""
    safety = [
        "| regime | P(NMAC) [95 % CI] | CRR vs both straight [95 % CI] | goal 0 / 1 | "
        "both at goal [95 % CI] | extra path 0 / 1 / total (m) | extra time 0 / 1 / total (s) | "
        "min sep. mean (m) | steps per encounter, mean / max |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    who = [
        "| regime | outcomes 0 (goal / coll. / timeout) | outcomes 1 (goal / coll. / timeout) | "
        "max offset from straight track 0 / 1 (m) | heading change 0 / 1 (deg) | "
        "mean abs a_lat 0 / 1 (g) |",
        "|---|---|---|---|---|---|",
    ]
    for label, s in _entries(results):
        a0, a1 = list(s["aircraft"].values())[:2]
        hi = s["crr_ci95"][1]
        safety.append(
            f"| {label} | {pct_ci(s['p_nmac'], s['p_nmac_ci95'])} | "
            f"{num(s['crr'], '.3f')} [{num(s['crr_ci95'][0], '.3f')}, "
            f"{'inf' if hi is None else format(hi, '.3f')}] | "
            f"{100 * a0['p_goal']:.1f} % / {100 * a1['p_goal']:.1f} % | "
            f"{pct_ci(s['p_all_goal'], s['p_all_goal_ci95'])} | "
            f"{num(a0['extra_path_m'])} / {num(a1['extra_path_m'])} / "
            f"{num(s['total_extra_path_m'])} | "
            f"{num(a0['extra_time_s'], '.2f')} / {num(a1['extra_time_s'], '.2f')} / "
            f"{num(s.get('total_extra_time_s'), '.2f')} | "
            f"{s['min_d_sep_m']['mean']:.1f} | "
            f"{num(s.get('steps_mean'))} / {s.get('steps_max', '-')} |"
        )
        o0, o1 = a0["outcomes"], a1["outcomes"]
        who.append(
            f"| {label} | {o0['goal']} / {o0['collision']} / {o0['timeout']} | "
            f"{o1['goal']} / {o1['collision']} / {o1['timeout']} | "
            f"{num(a0['max_offset_m'])} / {num(a1['max_offset_m'])} | "
            f"{num(a0['heading_change_deg'])} / {num(a1['heading_change_deg'])} | "
            f"{num(a0['mean_abs_a_lat_g'], '.2f')} / {num(a1['mean_abs_a_lat_g'], '.2f')} |"
        )
    return "\n".join(safety) + "\n\n" + "\n".join(who)


def study_figures(results: Mapping[str, Any], tracks: Mapping[str, Any], folder: Path) -> None:
    """PNG figures of the study: safety, efficiency, who manoeuvres, example tracks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    folder.mkdir(parents=True, exist_ok=True)
    keys = ["baseline", *results["regimes"]]
    summaries = {"baseline": results["baseline"], **results["regimes"]}
    labels = [
        "both straight" if k == "baseline" else REGIMES.get(k, k).split(" ", 1)[0] for k in keys
    ]
    x = np.arange(len(keys))

    fig, ax = plt.subplots(figsize=(6, 3.5))
    p = np.array([summaries[k]["p_nmac"] for k in keys]) * 100
    ci = np.array([summaries[k]["p_nmac_ci95"] for k in keys]) * 100
    ax.bar(x, p, color="tab:red", alpha=0.7)
    ax.errorbar(x, p, yerr=[p - ci[:, 0], ci[:, 1] - p], fmt="none", ecolor="k", capsize=4)
    ax.set_xticks(x, labels)
    ax.set_ylabel("P(NMAC) per encounter (%)")
    ax.set_title(f"Safety, {results['episodes']} encounters (95 % Clopper-Pearson)")
    fig.tight_layout()
    fig.savefig(folder / "p_nmac.png", dpi=120)
    plt.close(fig)

    names = list(results["baseline"]["aircraft"])[:2]
    for metric, ylabel, fname in (
        ("extra_path_m", "extra path to goal (m)", "extra_path.png"),
        ("mean_abs_a_lat_g", "mean |a_lat| (g)", "mean_abs_a_lat.png"),
        ("max_offset_m", "max offset from straight track (m)", "who_manoeuvres.png"),
    ):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        w = 0.38
        for j, name in enumerate(names):
            vals = [summaries[k]["aircraft"][name][metric] for k in keys]
            ax.bar(x + (j - 0.5) * w, [np.nan if v is None else v for v in vals], w, label=name)
        ax.set_xticks(x, labels)
        ax.set_ylabel(ylabel)
        ax.legend()
        ax.set_title(ylabel + " per aircraft")
        fig.tight_layout()
        fig.savefig(folder / fname, dpi=120)
        plt.close(fig)

    ix, iy = TRAJECTORY_FIELDS.index("x"), TRAJECTORY_FIELDS.index("y")
    sc = tracks["baseline"].scenario
    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 2.6), sharey=True)
    for ax, k, label in zip(np.atleast_1d(axes), keys, labels, strict=True):
        traj = tracks[k].trajectories
        for e in range(min(20, traj.shape[0])):
            for i, color in ((0, "tab:blue"), (1, "tab:orange")):
                ax.plot(traj[e, :, i, ix], traj[e, :, i, iy], color=color, lw=0.6, alpha=0.6)
        for ac in sc.aircraft:
            if ac.goal is not None:
                ax.add_patch(
                    plt.Circle((ac.goal.x, ac.goal.y), ac.goal.radius, fill=False, color="g")
                )
        ax.set_xlim(0, sc.airspace.width)
        ax.set_ylim(0, sc.airspace.height)
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=9)
    fig.suptitle("first 20 encounters (blue: ownship_0, orange: ownship_1)", fontsize=9)
    fig.tight_layout()
    fig.savefig(folder / "tracks.png", dpi=120)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """``python experiments/cooperative_study.py --a RUN --b RUN --c RUN``: the study of
    docs/cooperative.md."""
    import torch

    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(
        prog="python experiments/cooperative_study.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    for k, label in REGIMES.items():
        parser.add_argument(
            f"--{k}", type=Path, default=None, metavar="RUN_DIR", help=f"training run of {label}"
        )
    parser.add_argument(
        "--scenario",
        default="cooperative_pair",
        help="scenario the encounters come from (default: cooperative_pair); it is flown with "
        "the dt, t_episode and observation settings the runs were trained with",
    )
    parser.add_argument("--episodes", type=int, default=2000, help="encounters (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    parser.add_argument(
        "--model",
        default="best_model.zip",
        help="model file in each run directory (default best_model.zip)",
    )
    parser.add_argument("--out", type=Path, default=None, help="results JSON")
    parser.add_argument("--figures", type=Path, default=None, help="folder for the PNGs")
    args = parser.parse_args(argv)
    runs = {k: getattr(args, k) for k in REGIMES if getattr(args, k) is not None}

    try:
        res = study(
            runs, args.scenario, args.episodes, args.seed, args.out, args.figures, args.model
        )
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"scenario {res['scenario']}, dt {res['dt']} s, heading encoding "
          f"{res['heading_encoding']}, {res['episodes']} encounters\n")
    print(markdown_tables(res))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
