"""Evaluation of every aircraft, and the study of who should manoeuvre (docs/cooperative.md).

:func:`per_aircraft_summary` turns two runs of :func:`acas_marl.evaluation.run_batched` on the
same encounters (a policy and the both-straight baseline) into the multi-agent report:

* per encounter: P(NMAC) (some pair of aircraft closer than the sum of their collision radii)
  with its Clopper-Pearson interval, the collision risk ratio against both-straight with its
  conditional-binomial interval, the share of encounters in which every aircraft with a goal
  reached it, and the minimum separation (over the aircraft and the episode);
* per aircraft: outcomes, P(goal) with its interval, extra path length and extra time over the
  straight line to the goal circle (aircraft that reached their goal), and how much it
  manoeuvred: the total heading change and the mean lateral acceleration ``|a_lat|``, from the
  recorded tracks (``record`` episodes at ``record_stride``), as ``V * |dpsi| / t_flight``.

:func:`study` runs the three regimes of docs/cooperative.md on the same encounters and writes
the tables and figures: ``python -m acas_marl.marl_eval --help``. The encounters are flown with
the ``dt``, ``t_episode`` and observation settings the runs were trained with (a run trained
with ``--hyperparams replication`` decides every 0.1 s with sin/cos headings), the
both-straight baseline included (:func:`evaluation_scenario`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.core import COLLISION, GOAL, TIMEOUT
from acas_marl.scenario import G0, Scenario, resolve_scenario

#: How the three regimes of the study are named in its table and figures.
REGIMES = {
    "a": "(a) ownship_0 learns, ownship_1 straight",
    "b": "(b) both learn, independent rewards",
    "c": "(c) both learn, shared reward",
}


def straight_distance(scenario: Scenario, init: np.ndarray) -> np.ndarray:
    """Distance (m) from each start to the edge of its goal circle, shape (n, N); NaN for an
    aircraft without a goal. ``init`` is (n, N, 3) as :func:`acas_marl.evaluation.encounters`
    returns it."""
    out = np.full(init.shape[:2], np.nan)
    for i, ac in enumerate(scenario.aircraft):
        if ac.goal is not None:
            d = np.hypot(init[:, i, 0] - ac.goal.x, init[:, i, 1] - ac.goal.y)
            out[:, i] = np.maximum(d - ac.goal.radius, 0.0)
    return out


def heading_change(res: Any) -> np.ndarray:
    """Total heading change (deg) of each recorded episode and aircraft, shape (K, N), from
    ``res.trajectories`` (NaN where nothing was recorded)."""
    from acas_marl.evaluation import TRAJECTORY_FIELDS

    traj = res.trajectories
    if traj is None:
        return np.zeros((0, len(res.scenario.aircraft)))
    psi = traj[:, :, :, TRAJECTORY_FIELDS.index("psi")].astype(np.float64)
    d = (np.diff(psi, axis=1) + 180.0) % 360.0 - 180.0
    return np.nansum(np.abs(d), axis=1)


def max_offset(res: Any) -> np.ndarray:
    """Largest distance (m) of each recorded episode's aircraft from the straight line along its
    initial heading (where it would have flown without manoeuvring), shape (K, N)."""
    from acas_marl.evaluation import TRAJECTORY_FIELDS

    traj = res.trajectories
    if traj is None:
        return np.zeros((0, len(res.scenario.aircraft)))
    f = TRAJECTORY_FIELDS
    x = traj[:, :, :, f.index("x")].astype(np.float64)
    y = traj[:, :, :, f.index("y")].astype(np.float64)
    psi0 = np.radians(traj[:, :1, :, f.index("psi")].astype(np.float64))
    off = -(x - x[:, :1]) * np.sin(psi0) + (y - y[:, :1]) * np.cos(psi0)
    return np.nanmax(np.abs(off), axis=1)


def _mean(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None


def _ci(k: int, n: int) -> list[float] | None:
    from acas_marl.stats import clopper_pearson

    return list(clopper_pearson(k, n)) if n > 0 else None


def per_aircraft_summary(policy: Any, baseline: Any) -> dict[str, Any]:
    """The multi-agent report of a policy run against the both-straight baseline run.

    Args:
        policy, baseline: :class:`acas_marl.evaluation.EpisodeResults` of the same seeds.

    Returns:
        A JSON-serialisable mapping (see the module docstring).
    """
    from acas_marl.evaluation import encounters
    from acas_marl.stats import rate_ratio_interval

    sc: Scenario = policy.scenario
    if not np.array_equal(policy.seeds, baseline.seeds):
        raise ValueError("the policy and baseline runs must use the same seeds")
    n = policy.n
    init = encounters(sc, policy.seeds)
    straight = straight_distance(sc, init)
    nmac = int(policy.nmac.sum())
    nmac_b = int(baseline.nmac.sum())
    crr, lo, hi = rate_ratio_interval(nmac, n, nmac_b, n)
    with_goal = [i for i, ac in enumerate(sc.aircraft) if ac.goal is not None]
    all_goal = np.all(policy.outcome[:, with_goal] == GOAL, axis=1)
    min_sep = policy.acc[:, :, _acc("min_d_sep")].min(axis=1)
    extra = np.full((n, len(sc.aircraft)), np.nan)
    dpsi = heading_change(policy)
    offset = max_offset(policy)
    K = dpsi.shape[0]
    speeds = np.array([ac.speed for ac in sc.aircraft], dtype=np.float64)
    aircraft: dict[str, Any] = {}
    for i, ac in enumerate(sc.aircraft):
        goal = policy.outcome[:, i] == GOAL
        path = policy.metric("path_length", i)
        t_end = policy.metric("t_end", i)
        extra[:, i] = np.where(goal, path - straight[:, i], np.nan)
        counts = {
            name: int((policy.outcome[:, i] == code).sum())
            for code, name in ((GOAL, "goal"), (COLLISION, "collision"), (TIMEOUT, "timeout"))
        }
        a_lat = np.radians(dpsi[:, i]) * ac.speed / np.maximum(t_end[:K], sc.dt) / G0
        aircraft[ac.name] = {
            "control": ac.control,
            "outcomes": counts,
            "p_goal": counts["goal"] / n,
            "p_goal_ci95": _ci(counts["goal"], n),
            "extra_path_m": _mean(extra[:, i]),
            "extra_time_s": _mean(extra[:, i] / ac.speed),
            "min_d_sep_m": _mean(policy.metric("min_d_sep", i)),
            "heading_change_deg": _mean(dpsi[:, i]),
            "max_offset_m": _mean(offset[:, i]),
            "mean_abs_a_lat_g": _mean(a_lat),
            "manoeuvre_episodes": K,
        }
    total = np.nansum(extra[all_goal][:, with_goal], axis=1) if with_goal else np.zeros(0)
    total_t = (
        np.nansum(extra[all_goal][:, with_goal] / speeds[with_goal], axis=1)
        if with_goal
        else np.zeros(0)
    )
    return {
        "episodes": n,
        "dt": sc.dt,
        "steps_mean": float(policy.steps.mean()),
        "steps_max": int(policy.steps.max()),
        "p_nmac": nmac / n,
        "p_nmac_ci95": _ci(nmac, n),
        "nmac": nmac,
        "baseline_nmac": nmac_b,
        "baseline_p_nmac": nmac_b / n,
        "baseline_p_nmac_ci95": _ci(nmac_b, n),
        "crr": None if math.isnan(crr) else crr,
        "crr_ci95": [None if math.isinf(lo) else lo, None if math.isinf(hi) else hi],
        "p_all_goal": float(all_goal.mean()),
        "p_all_goal_ci95": _ci(int(all_goal.sum()), n),
        "total_extra_path_m": _mean(total),
        "total_extra_time_s": _mean(total_t),
        "min_d_sep_m": {
            "mean": float(min_sep.mean()),
            "median": float(np.median(min_sep)),
            "p05": float(np.quantile(min_sep, 0.05)),
        },
        "aircraft": aircraft,
    }


def _acc(name: str) -> int:
    from acas_marl.core import ACCUMULATOR_FIELDS

    return ACCUMULATOR_FIELDS.index(name)


def _num(x: float | None, fmt: str = ".1f") -> str:
    return "-" if x is None else format(x, fmt)


def _pct_ci(p: float, ci: Sequence[float] | None) -> str:
    if ci is None:
        return "-"
    return f"{100 * p:.1f} % [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def format_per_aircraft(s: Mapping[str, Any]) -> str:
    """A plain-text table of :func:`per_aircraft_summary`."""
    hi = s["crr_ci95"][1]
    lines = [
        "",
        f"every aircraft ({s['episodes']} encounters)",
        f"  P(NMAC) per encounter        {_pct_ci(s['p_nmac'], s['p_nmac_ci95'])}"
        f"   (both straight: {_pct_ci(s['baseline_p_nmac'], s['baseline_p_nmac_ci95'])})",
        f"  CRR vs both straight         {_num(s['crr'], '.3f')} "
        f"[{_num(s['crr_ci95'][0], '.3f')}, {'inf' if hi is None else format(hi, '.3f')}]",
        f"  every aircraft at its goal   {_pct_ci(s['p_all_goal'], s['p_all_goal_ci95'])}",
        f"  total extra path (all goal)  {_num(s['total_extra_path_m'])} m",
        f"  min separation mean / p05    {s['min_d_sep_m']['mean']:.1f} / "
        f"{s['min_d_sep_m']['p05']:.1f} m",
        f"  {'aircraft':<12}{'goal':>8}{'coll.':>7}{'timeout':>8}{'extra path':>12}"
        f"{'extra time':>11}{'offset':>9}{'dpsi':>9}{'|a_lat|':>9}",
    ]
    for name, a in s["aircraft"].items():
        o = a["outcomes"]
        lines.append(
            f"  {name:<12}{o['goal']:>8}{o['collision']:>7}{o['timeout']:>8}"
            f"{_num(a['extra_path_m']):>10} m{_num(a['extra_time_s'], '.2f'):>9} s"
            f"{_num(a['max_offset_m']):>7} m"
            f"{_num(a['heading_change_deg']):>7} °{_num(a['mean_abs_a_lat_g'], '.2f'):>7} g"
        )
    return "\n".join(lines)


# --- the study -----------------------------------------------------------------------------------
def study_controllers(scenario: Scenario, regime: str, model_path: Path) -> dict[int, Any]:
    """Controllers of a regime on ``scenario`` (two aircraft): (a) the policy flies aircraft 0
    and aircraft 1 flies straight; (b), (c) the shared policy flies both."""
    from acas_marl.evaluation import load_policy
    from acas_marl.policies import StraightFlight

    ctrl = load_policy(model_path, scenario)
    if regime == "a":
        straight = StraightFlight()
        straight.bind(scenario.aircraft[1], scenario)
        return {0: ctrl, 1: straight}
    return {0: ctrl, 1: ctrl}


def run_scenario(run_dir: Path) -> Scenario:
    """The exact scenario a training run directory was trained on (its ``scenario.yaml``, or
    rebuilt from ``config.json``), with the settings a hyperparameter file's ``env_kwargs``
    changed (``dt``, the observation's heading encoding, ...)."""
    from acas_marl.errors import UserError
    from acas_marl.training import _run_scenario

    cfg = Path(run_dir) / "config.json"
    if not cfg.is_file():
        raise UserError(f"{str(run_dir)!r} is not a training run directory (no config.json)")
    return _run_scenario(Path(run_dir), json.loads(cfg.read_text()))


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
    from acas_marl.errors import UserError
    from acas_marl.evaluation import encounters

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
    from acas_marl.evaluation import baseline_controllers, run_batched
    from acas_marl.seeding import eval_seeds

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
            f"| {label} | {_pct_ci(s['p_nmac'], s['p_nmac_ci95'])} | "
            f"{_num(s['crr'], '.3f')} [{_num(s['crr_ci95'][0], '.3f')}, "
            f"{'inf' if hi is None else format(hi, '.3f')}] | "
            f"{100 * a0['p_goal']:.1f} % / {100 * a1['p_goal']:.1f} % | "
            f"{_pct_ci(s['p_all_goal'], s['p_all_goal_ci95'])} | "
            f"{_num(a0['extra_path_m'])} / {_num(a1['extra_path_m'])} / "
            f"{_num(s['total_extra_path_m'])} | "
            f"{_num(a0['extra_time_s'], '.2f')} / {_num(a1['extra_time_s'], '.2f')} / "
            f"{_num(s.get('total_extra_time_s'), '.2f')} | "
            f"{s['min_d_sep_m']['mean']:.1f} | "
            f"{_num(s.get('steps_mean'))} / {s.get('steps_max', '-')} |"
        )
        o0, o1 = a0["outcomes"], a1["outcomes"]
        who.append(
            f"| {label} | {o0['goal']} / {o0['collision']} / {o0['timeout']} | "
            f"{o1['goal']} / {o1['collision']} / {o1['timeout']} | "
            f"{_num(a0['max_offset_m'])} / {_num(a1['max_offset_m'])} | "
            f"{_num(a0['heading_change_deg'])} / {_num(a1['heading_change_deg'])} | "
            f"{_num(a0['mean_abs_a_lat_g'], '.2f')} / {_num(a1['mean_abs_a_lat_g'], '.2f')} |"
        )
    return "\n".join(safety) + "\n\n" + "\n".join(who)


def study_figures(results: Mapping[str, Any], tracks: Mapping[str, Any], folder: Path) -> None:
    """PNG figures of the study: safety, efficiency, who manoeuvres, example tracks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from acas_marl.evaluation import TRAJECTORY_FIELDS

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
    """``python -m acas_marl.marl_eval --a RUN --b RUN --c RUN``: the study of
    docs/cooperative.md."""
    import torch

    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(prog="python -m acas_marl.marl_eval", description=__doc__)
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
    from acas_marl.errors import UserError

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
