"""Exact intervals for rare-event rates: P(NMAC), loss of separation, and the collision risk ratio.

Everything here is plain Python (``math`` only, no SciPy): the beta quantiles behind the
Clopper-Pearson interval come from the regularized incomplete beta function, evaluated by its
continued fraction and inverted by bisection.

Methods:
    * :func:`clopper_pearson`: the exact ("conservative") binomial interval
      ``[B(α/2; k, n-k+1), B(1-α/2; k+1, n-k)]``; for k = 0 the upper bound is
      ``1 - (α/2)^(1/n)`` (0 NMAC in 1000 episodes: P(NMAC) < 0.37 % at 95 %).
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
      under one and not the other) and the exact two-sided McNemar test on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz's method)."""
    tiny = 1e-300
    qab = a + b
    qap = a + 1.0
    qam = a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    if abs(d) < tiny:
        d = tiny
    d = 1.0 / d
    h = d
    for m in range(1, 10_000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        if abs(d) < tiny:
            d = tiny
        c = 1.0 + aa / c
        if abs(c) < tiny:
            c = tiny
        d = 1.0 / d
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        if abs(d) < tiny:
            d = tiny
        c = 1.0 + aa / c
        if abs(c) < tiny:
            c = tiny
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            return h
    return h  # pragma: no cover - converges in far fewer iterations for a, b < 1e7


def betainc(a: float, b: float, x: float) -> float:
    """The regularized incomplete beta function I_x(a, b), for a, b > 0 and 0 <= x <= 1."""
    if a <= 0 or b <= 0:
        raise ValueError(f"betainc needs a > 0 and b > 0, got a={a}, b={b}")
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"betainc needs 0 <= x <= 1, got x={x}")
    if x == 0.0 or x == 1.0:
        return x
    log_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
        + a * math.log(x) + b * math.log1p(-x)
    )
    front = math.exp(log_front)
    # the continued fraction converges fast for x < (a + 1) / (a + b + 2); use symmetry beyond
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def beta_ppf(q: float, a: float, b: float) -> float:
    """The q-quantile of the Beta(a, b) distribution (bisection on :func:`betainc`)."""
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"beta_ppf needs 0 <= q <= 1, got q={q}")
    if q == 0.0:
        return 0.0
    if q == 1.0:
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if betainc(a, b, mid) < q:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15 * max(mid, 1e-300) or hi - lo < 1e-300:
            break
    return 0.5 * (lo + hi)


def _check_counts(k: int, n: int) -> None:
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")


def clopper_pearson(k: int, n: int, alpha: float = 0.05) -> tuple[float, float]:
    """Exact (Clopper-Pearson) 1 - alpha interval for a binomial proportion, k events in n.

    Returns (0, 1) for n = 0.
    """
    _check_counts(k, n)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if n == 0:
        return 0.0, 1.0
    a2 = alpha / 2.0
    if k == 0:
        lower = 0.0
        upper = 1.0 - a2 ** (1.0 / n)
    elif k == n:
        lower = a2 ** (1.0 / n)
        upper = 1.0
    else:
        lower = beta_ppf(a2, k, n - k + 1)
        upper = beta_ppf(1.0 - a2, k + 1, n - k)
    return lower, upper


def rate_ratio_interval(
    k1: int, n1: int, k2: int, n2: int, alpha: float = 0.05
) -> tuple[float, float, float]:
    """Ratio of rates (k1/n1) / (k2/n2) and its conditional-binomial 1 - alpha interval.

    Returns ``(ratio, lower, upper)``; the ratio is NaN and the interval (0, inf) when
    k2 = 0 (no baseline events: the ratio is undefined), and the upper bound is inf whenever
    k2 = 0. See the module docstring for the method and its assumptions.
    """
    _check_counts(k1, n1)
    _check_counts(k2, n2)
    if n1 == 0 or n2 == 0:
        raise ValueError("rate_ratio_interval needs n1 > 0 and n2 > 0")
    ratio = (k1 / n1) / (k2 / n2) if k2 > 0 else math.nan
    k = k1 + k2
    if k == 0:
        return ratio, 0.0, math.inf
    lo_pi, hi_pi = clopper_pearson(k1, k, alpha)
    scale = n2 / n1
    lower = lo_pi / (1.0 - lo_pi) * scale if lo_pi < 1.0 else math.inf
    upper = hi_pi / (1.0 - hi_pi) * scale if hi_pi < 1.0 else math.inf
    return ratio, lower, upper


def binom_cdf(k: int, n: int, p: float) -> float:
    """P(X <= k) for X ~ Binomial(n, p) (exact sum; for tests and small n)."""
    if k < 0:
        return 0.0
    if k >= n:
        return 1.0
    return sum(math.comb(n, j) * p**j * (1.0 - p) ** (n - j) for j in range(k + 1))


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

    Accepts any equal-length sequences (or numpy arrays) of booleans.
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
        m = min(only_a, only_b)
        # two-sided: twice the smaller tail of Binomial(nd, 1/2), in log space for large nd
        log_terms = [
            math.lgamma(nd + 1) - math.lgamma(j + 1) - math.lgamma(nd - j + 1) - nd * math.log(2)
            for j in range(m + 1)
        ]
        top = max(log_terms)
        tail = math.exp(top) * sum(math.exp(t - top) for t in log_terms)
        p = min(1.0, 2.0 * tail)
    return McNemar(both=both, only_first=only_a, only_second=only_b, p_value=p)
