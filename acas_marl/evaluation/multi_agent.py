"""Evaluation of every aircraft of a multi-aircraft scenario.

:func:`per_aircraft_summary` turns two runs of :func:`acas_marl.evaluation.run_batched` on the
same encounters (a policy and the both-straight baseline) into the multi-agent report:

* per encounter: P(NMAC) (some pair of aircraft closer than the sum of their collision radii)
  with its Clopper-Pearson interval, the collision risk ratio against both-straight with its
  conditional-binomial interval, loss of separation of any pair (some aircraft closer to
  another than its D_safe) with its interval, the share of encounters in which every aircraft
  with a goal reached it, and the minimum separation (over the aircraft and the episode);
* per aircraft: outcomes, P(goal) with its interval, extra path length and extra time over the
  straight line to the goal circle (aircraft that reached their goal), and how much it
  manoeuvred: the total heading change and the mean lateral acceleration ``|a_lat|``, from the
  recorded tracks (``record`` episodes at ``record_stride``), as ``V * |dpsi| / t_flight``.

The study of who should manoeuvre (docs/cooperative.md) that uses it is a script outside the
package: ``experiments/cooperative_study.py``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from acas_marl.evaluation.engine import TRAJECTORY_FIELDS, d_safe, encounters
from acas_marl.evaluation.stats import clopper_pearson, rate_ratio_interval
from acas_marl.sim.core import ACCUMULATOR_FIELDS, COLLISION, GOAL, TIMEOUT
from acas_marl.sim.scenario import G0, Scenario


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

    traj = res.trajectories
    if traj is None:
        return np.zeros((0, len(res.scenario.aircraft)))
    psi = traj[:, :, :, TRAJECTORY_FIELDS.index("psi")].astype(np.float64)
    d = (np.diff(psi, axis=1) + 180.0) % 360.0 - 180.0
    return np.nansum(np.abs(d), axis=1)


def max_offset(res: Any) -> np.ndarray:
    """Largest distance (m) of each recorded episode's aircraft from the straight line along its
    initial heading (where it would have flown without manoeuvring), shape (K, N)."""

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

    return list(clopper_pearson(k, n)) if n > 0 else None


def per_aircraft_summary(policy: Any, baseline: Any) -> dict[str, Any]:
    """The multi-agent report of a policy run against the both-straight baseline run.

    Args:
        policy, baseline: :class:`acas_marl.evaluation.EpisodeResults` of the same seeds.

    Returns:
        A JSON-serialisable mapping (see the module docstring).
    """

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
    # loss of separation of any pair: some aircraft closer to another than its D_safe
    los = np.zeros(n, dtype=bool)
    for i in range(len(sc.aircraft)):
        los |= policy.metric("min_d_sep", i) < d_safe(sc, i)
    k_los = int(los.sum())
    extra = np.full((n, len(sc.aircraft)), np.nan)
    dpsi = heading_change(policy)
    offset = max_offset(policy)
    K = dpsi.shape[0]
    speeds = np.array([ac.speed_fixed for ac in sc.aircraft], dtype=np.float64)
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
        a_lat = np.radians(dpsi[:, i]) * ac.speed_fixed / np.maximum(t_end[:K], sc.dt) / G0
        aircraft[ac.name] = {
            "control": ac.control,
            "outcomes": counts,
            "p_goal": counts["goal"] / n,
            "p_goal_ci95": _ci(counts["goal"], n),
            "extra_path_m": _mean(extra[:, i]),
            "extra_time_s": _mean(extra[:, i] / ac.speed_fixed),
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
        "los": k_los,
        "p_los": k_los / n,
        "p_los_ci95": _ci(k_los, n),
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

    return ACCUMULATOR_FIELDS.index(name)


def num(x: float | None, fmt: str = ".1f") -> str:
    return "-" if x is None else format(x, fmt)


def pct_ci(p: float, ci: Sequence[float] | None) -> str:
    if ci is None:
        return "-"
    return f"{100 * p:.1f} % [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def format_per_aircraft(s: Mapping[str, Any]) -> str:
    """A plain-text table of :func:`per_aircraft_summary`."""
    hi = s["crr_ci95"][1]
    lines = [
        "",
        f"every aircraft ({s['episodes']} encounters)",
        f"  P(NMAC) per encounter        {pct_ci(s['p_nmac'], s['p_nmac_ci95'])}"
        f"   (both straight: {pct_ci(s['baseline_p_nmac'], s['baseline_p_nmac_ci95'])})",
        f"  CRR vs both straight         {num(s['crr'], '.3f')} "
        f"[{num(s['crr_ci95'][0], '.3f')}, {'inf' if hi is None else format(hi, '.3f')}]",
        f"  loss of separation, any pair {pct_ci(s['p_los'], s['p_los_ci95'])}",
        f"  every aircraft at its goal   {pct_ci(s['p_all_goal'], s['p_all_goal_ci95'])}",
        f"  total extra path (all goal)  {num(s['total_extra_path_m'])} m",
        f"  min separation mean / p05    {s['min_d_sep_m']['mean']:.1f} / "
        f"{s['min_d_sep_m']['p05']:.1f} m",
        f"  {'aircraft':<12}{'goal':>8}{'coll.':>7}{'timeout':>8}{'extra path':>12}"
        f"{'extra time':>11}{'offset':>9}{'dpsi':>9}{'|a_lat|':>9}",
    ]
    for name, a in s["aircraft"].items():
        o = a["outcomes"]
        lines.append(
            f"  {name:<12}{o['goal']:>8}{o['collision']:>7}{o['timeout']:>8}"
            f"{num(a['extra_path_m']):>10} m{num(a['extra_time_s'], '.2f'):>9} s"
            f"{num(a['max_offset_m']):>7} m"
            f"{num(a['heading_change_deg']):>7} °{num(a['mean_abs_a_lat_g'], '.2f'):>7} g"
        )
    return "\n".join(lines)
