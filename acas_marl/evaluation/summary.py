"""The numbers of a run: outcome counts, P(NMAC), loss of separation with exact intervals, the
distributions of separation and mission metrics, the worst encounters, and the comparison of a
policy with the baseline on the same encounters (CRR, paired NMACs)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acas_marl.evaluation.engine import EpisodeResults, d_safe, primary_aircraft
from acas_marl.evaluation.stats import clopper_pearson, mcnemar_exact, rate_ratio_interval
from acas_marl.sim.core import (
    GOAL,
)
from acas_marl.sim.outcome import FINAL, Outcome


def _finite(x: float) -> float | None:
    """JSON has no NaN or infinity: they are written as null."""
    return float(x) if math.isfinite(x) else None


def smallest(values: np.ndarray, k: int) -> np.ndarray:
    """The indices of the ``k`` smallest values, smallest first, ties in index order: the
    first ``k`` of ``np.argsort(values, kind="stable")`` (NaN last), without sorting all."""
    v = np.asarray(values)
    n = int(v.shape[0])
    k = max(0, min(int(k), n))
    if k == 0 or k == n:
        return np.argsort(v, kind="stable")[:k]
    kth = np.partition(v, k - 1)[k - 1]
    if np.isnan(kth):  # fewer than k numbers: NaNs make up the rest, in index order
        return np.argsort(v, kind="stable")[:k]
    cand = np.flatnonzero(v <= kth)  # every value up to the k-th, ties included, in order
    return cand[np.argsort(v[cand], kind="stable")[:k]]


def _describe(values: np.ndarray) -> dict[str, float | int | None]:
    # one contiguous copy: a metric is a strided column of the accumulators, on which each
    # reduction below runs several times slower (the same numbers either way)
    v = np.ascontiguousarray(values, dtype=np.float64)
    finite = np.isfinite(v)
    if not finite.all():
        v = v[finite]
    if v.size == 0:
        return {"n": 0, "mean": None, "std": None, "min": None, "p05": None, "median": None,
                "p95": None, "max": None}
    q = np.quantile(v, [0.05, 0.5, 0.95])
    return {
        "n": int(v.size), "mean": float(v.mean()), "std": float(v.std()),
        "min": float(v.min()), "p05": float(q[0]), "median": float(q[1]), "p95": float(q[2]),
        "max": float(v.max()),
    }


def summarize(res: EpisodeResults, worst: int = 10, alpha: float = 0.05) -> dict[str, Any]:
    """The numbers of one run (one policy): outcomes, P(NMAC), loss of separation, metrics.

    Outcomes, loss of separation and the metrics are those of the primary aircraft (the first
    learning aircraft with a goal, :func:`acas_marl.evaluation.engine.primary_aircraft`).
    ``nmac`` counts the encounters with an NMAC between any pair of aircraft; ``nmac_primary``
    those in which the primary aircraft was in one (its COLLISION outcome). With two aircraft
    the two are the same.
    """

    sc = res.scenario
    i = primary_aircraft(sc)
    n = res.n
    out = res.outcome[:, i]
    counts = {o.label: int(np.count_nonzero(out == o)) for o in FINAL}
    k_nmac = int(np.count_nonzero(res.nmac))
    k_own = counts[Outcome.COLLISION.label]  # the primary aircraft's NMACs
    min_sep = np.ascontiguousarray(res.metric("min_d_sep", i))
    ds = d_safe(sc, i)
    k_los = int(np.count_nonzero(min_sep < ds))
    goal = out == GOAL
    order = smallest(min_sep, worst)
    worst_rows = [
        {
            "episode": int(e), "seed": int(res.seeds[e]), "outcome": Outcome(int(out[e])).label,
            "min_d_sep": _finite(float(min_sep[e])),
            "min_abs_d_cpa": _finite(float(res.metric("min_abs_d_cpa", i)[e])),
            "steps": int(res.steps[e]),
        }
        for e in order
    ]
    lo, hi = clopper_pearson(k_nmac, n, alpha) if n else (0.0, 1.0)
    olo, ohi = clopper_pearson(k_own, n, alpha) if n else (0.0, 1.0)
    llo, lhi = clopper_pearson(k_los, n, alpha) if n else (0.0, 1.0)
    return {
        "outcomes": counts,
        "outcomes_pct": {k: (100.0 * v / n if n else None) for k, v in counts.items()},
        "nmac": k_nmac,
        "p_nmac": k_nmac / n if n else None,
        "p_nmac_ci95": [lo, hi],
        "nmac_primary": k_own,
        "p_nmac_primary": k_own / n if n else None,
        "p_nmac_primary_ci95": [olo, ohi],
        "los": k_los,
        "los_rate": k_los / n if n else None,
        "los_rate_ci95": [llo, lhi],
        "min_d_sep": _describe(min_sep),
        "min_abs_d_cpa": _describe(res.metric("min_abs_d_cpa", i)),
        "time_threat": _describe(res.metric("time_threat", i)),
        "goal_path_length": _describe(res.metric("path_length", i)[goal]),
        "goal_time": _describe(res.metric("t_end", i)[goal]),
        "return": _describe(res.metric("return", i)),
        "steps": _describe(res.steps),
        "worst": worst_rows,
        "wall_s": res.wall_s,
        "episodes_per_s": n / res.wall_s if res.wall_s > 0 else None,
    }


def compare(
    policy: EpisodeResults, baseline: EpisodeResults, alpha: float = 0.05
) -> dict[str, Any]:
    """CRR = P(NMAC | policy) / P(NMAC | baseline) with its interval, and the paired counts."""

    if not np.array_equal(policy.seeds, baseline.seeds):
        raise ValueError("policy and baseline must be evaluated on the same seeds")
    n = policy.n
    nmac1, nmac2 = policy.nmac, baseline.nmac
    k1 = int(np.count_nonzero(nmac1))
    k2 = int(np.count_nonzero(nmac2))
    crr, lo, hi = rate_ratio_interval(k1, n, k2, n, alpha) if n else (math.nan, 0.0, math.inf)
    mc = mcnemar_exact(nmac1, nmac2)
    return {
        "crr": _finite(crr),
        "crr_ci95": [_finite(lo), _finite(hi)],
        "crr_method": (
            "conditional binomial (exact Clopper-Pearson interval of k_policy given "
            "k_policy + k_baseline, mapped to the rate ratio); the two runs are treated as "
            "independent samples, which is conservative under the positive correlation of "
            "common random numbers; null = undefined (0 baseline NMACs) or unbounded"
        ),
        "paired_nmac": {
            "both": mc.both, "policy_only": mc.only_first, "baseline_only": mc.only_second,
            "mcnemar_exact_p": mc.p_value,
        },
    }


