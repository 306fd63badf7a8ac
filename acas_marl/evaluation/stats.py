"""Exact intervals for rare-event rates: P(NMAC), loss of separation, and the collision risk ratio.

The numerics are SciPy's (:mod:`scipy.stats`): beta quantiles for the Clopper-Pearson bounds and
the exact binomial test for McNemar's test. :mod:`scipy.stats` is imported inside the functions
that use it: it takes 0.5-1 s to import, and this module is loaded with the
:mod:`acas_marl.evaluation` package, which code that never computes a bound also imports.

Methods:
    * :func:`clopper_pearson`: the exact ("conservative") binomial interval
      ``[B(α/2; k, n-k+1), B(1-α/2; k+1, n-k)]``, with ``B(q; a, b)`` the q-quantile of the
      Beta(a, b) distribution (:data:`scipy.stats.beta`); the lower bound is 0 for k = 0 and the
      upper bound 1 for k = n. For k = 0 the upper bound is ``1 - (α/2)^(1/n)`` (0 NMAC in 1000
      episodes: P(NMAC) < 0.37 % at 95 %).
    * :func:`rate_ratio_interval`: the collision risk ratio CRR = p1 / p2 by the conditional
      binomial method for a ratio of rare-event (Poisson) rates: given k = k1 + k2 events,
      k1 ~ Binomial(k, π) with π = n1 λ1 / (n1 λ1 + n2 λ2); the Clopper-Pearson interval of π
      maps to ``R = π / (1 - π) · n2 / n1``. Binomial counts vary less than Poisson ones
      (n p (1 - p) < n p), so for rates that are not small the interval is conservative (too wide),
      never too narrow.
    * Pairing on common random numbers: the policy and the baseline fly the same encounters, so
      their NMAC indicators are paired and (typically) positively correlated. The ratio
      interval treats the two samples as independent, which ignores that correlation; positive
      correlation shrinks the true variance of the comparison, so ignoring it is conservative.
      The pairing itself is reported by :func:`mcnemar_exact`: the discordant encounters (NMAC
      under one and not the other) and the exact two-sided McNemar test on them
      (:func:`scipy.stats.binomtest` of the discordant pairs at p = 1/2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


def _check_counts(k: int, n: int) -> None:
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")


def clopper_pearson(k: int, n: int, alpha: float = 0.05) -> tuple[float, float]:
    """Exact (Clopper-Pearson) 1 - alpha interval for a binomial proportion, k events in n.

    Args:
        k: number of events, ``0 <= k <= n``.
        n: number of trials (episodes).
        alpha: one minus the confidence level, in (0, 1).

    Returns:
        ``(lower, upper)``: the lower bound is 0 for k = 0, the upper bound 1 for k = n, and the
        interval is (0, 1) for n = 0 (no data).

    Raises:
        ValueError: if the counts are not ``0 <= k <= n`` or alpha is not in (0, 1).
    """
    _check_counts(k, n)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if n == 0:
        return 0.0, 1.0
    from scipy import stats

    a2 = alpha / 2.0
    # the upper quantile through the survival function: no rounding of 1 - alpha/2, and for k = 0
    # it is the closed form 1 - (alpha/2)^(1/n) to machine precision (no cancellation at large n)
    lower = float(stats.beta.ppf(a2, k, n - k + 1)) if k > 0 else 0.0
    upper = float(stats.beta.isf(a2, k + 1, n - k)) if k < n else 1.0
    return lower, upper


def rate_ratio_interval(
    k1: int, n1: int, k2: int, n2: int, alpha: float = 0.05
) -> tuple[float, float, float]:
    """Ratio of rates (k1/n1) / (k2/n2) and its conditional-binomial 1 - alpha interval.

    See the module docstring for the method and its assumptions.

    Args:
        k1: events of the first run (the policy), ``0 <= k1 <= n1``.
        n1: episodes of the first run, > 0.
        k2: events of the second run (the baseline), ``0 <= k2 <= n2``.
        n2: episodes of the second run, > 0.
        alpha: one minus the confidence level, in (0, 1).

    Returns:
        ``(ratio, lower, upper)``; the ratio is NaN when k2 = 0 (no baseline events: the ratio is
        undefined), the upper bound is inf whenever k2 = 0, and the interval is (0, inf) when
        there are no events at all.

    Raises:
        ValueError: if a count is out of range, n1 or n2 is 0, or alpha is not in (0, 1).
    """
    _check_counts(k1, n1)
    _check_counts(k2, n2)
    if n1 == 0 or n2 == 0:
        raise ValueError("rate_ratio_interval needs n1 > 0 and n2 > 0")
    ratio = (k1 / n1) / (k2 / n2) if k2 > 0 else math.nan
    k = k1 + k2
    if k == 0:
        if not 0.0 < alpha < 1.0:
            raise ValueError(f"alpha must be in (0, 1), got {alpha}")
        return ratio, 0.0, math.inf
    lo_pi, hi_pi = clopper_pearson(k1, k, alpha)
    scale = n2 / n1
    lower = lo_pi / (1.0 - lo_pi) * scale if lo_pi < 1.0 else math.inf
    upper = hi_pi / (1.0 - hi_pi) * scale if hi_pi < 1.0 else math.inf
    return ratio, lower, upper


@dataclass(frozen=True)
class McNemar:
    """Paired comparison of two binary outcomes on the same encounters.

    Attributes:
        both: encounters with the event under both runs.
        only_first: event under the first run only (policy NMAC, baseline none).
        only_second: event under the second run only.
        p_value: exact two-sided McNemar p-value (binomial test of the discordant pairs at 1/2).
    """

    both: int
    only_first: int
    only_second: int
    p_value: float


def mcnemar_exact(first: ArrayLike, second: ArrayLike) -> McNemar:
    """Exact McNemar test of paired binary outcomes ``first[i]``, ``second[i]``.

    The p-value is that of the two-sided exact binomial test of the discordant pairs at
    p = 1/2 (:func:`scipy.stats.binomtest`): ``min(1, 2 P(X <= m))`` for
    X ~ Binomial(only_first + only_second, 1/2) and m the smaller discordant count; it is 1 when
    there are no discordant pairs.

    Args:
        first: outcomes under the first run; any sequence (or numpy array) of booleans.
        second: outcomes under the second run, the same shape as ``first``.

    Returns:
        The :class:`McNemar` counts and p-value.

    Raises:
        ValueError: if the two outcome arrays differ in shape.
    """
    a = np.asarray(first, dtype=bool)
    b = np.asarray(second, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes need equal shapes, got {a.shape} and {b.shape}")
    both = int(np.sum(a & b))
    only_a = int(np.sum(a & ~b))
    only_b = int(np.sum(~a & b))
    nd = only_a + only_b
    if nd == 0:
        p = 1.0
    else:
        from scipy import stats

        p = float(stats.binomtest(only_a, nd, 0.5).pvalue)
    return McNemar(both=both, only_first=only_a, only_second=only_b, p_value=p)
