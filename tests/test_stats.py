"""Exact intervals and tests of acas_marl.evaluation.stats: textbook values and exact sums."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from acas_marl.evaluation.stats import clopper_pearson, mcnemar_exact, rate_ratio_interval


def _binom_cdf(k: int, n: int, p: float) -> float:
    """P(X <= k) for X ~ Binomial(n, p), summed term by term with ``math.comb`` (small n)."""
    if k < 0:
        return 0.0
    return math.fsum(math.comb(n, j) * p**j * (1.0 - p) ** (n - j) for j in range(min(k, n) + 1))


def _mcnemar_p(m1: int, m2: int) -> float:
    """Exact two-sided McNemar p-value, min(1, 2 P(X <= min(m1, m2))), X ~ Bin(m1 + m2, 1/2).

    Computed in exact rational arithmetic from ``math.comb`` (no floating-point tail sums), as
    an independent reference for :func:`mcnemar_exact`.
    """
    nd = m1 + m2
    tail = Fraction(sum(math.comb(nd, j) for j in range(min(m1, m2) + 1)), 2**nd)
    return float(min(Fraction(1), 2 * tail))


def _paired(m1: int, m2: int, both: int = 0, neither: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Paired outcomes with the given cell counts of the 2x2 table."""
    first = np.array([True] * both + [True] * m1 + [False] * m2 + [False] * neither)
    second = np.array([True] * both + [False] * m1 + [True] * m2 + [False] * neither)
    return first, second


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [
        # R's binom.test(k, n)$conf.int
        (0, 1000, 0.0, 0.003682084),  # 0 NMAC in 1000 episodes: P(NMAC) < 0.37 %
        (5, 100, 0.01643188, 0.11283491),
        (50, 100, 0.3983211, 0.6016789),
        (1, 10, 0.002528579, 0.4450161),
        (10, 10, 0.6915029, 1.0),
    ],
)
def test_clopper_pearson_textbook_values(k: int, n: int, lo: float, hi: float) -> None:
    got_lo, got_hi = clopper_pearson(k, n)
    assert got_lo == pytest.approx(lo, abs=1e-7)
    assert got_hi == pytest.approx(hi, abs=1e-7)


@pytest.mark.parametrize(("k", "n"), [(1, 7), (3, 40), (17, 60), (59, 60), (2, 300)])
@pytest.mark.parametrize("alpha", [0.05, 0.01])
def test_clopper_pearson_bounds_have_tail_alpha_over_2(k: int, n: int, alpha: float) -> None:
    lo, hi = clopper_pearson(k, n, alpha)
    # P(X >= k | lo) = alpha/2 and P(X <= k | hi) = alpha/2, by definition of the interval
    assert 1.0 - _binom_cdf(k - 1, n, lo) == pytest.approx(alpha / 2, rel=1e-8)
    assert _binom_cdf(k, n, hi) == pytest.approx(alpha / 2, rel=1e-8)


def test_clopper_pearson_zero_events_closed_form_and_edge_cases() -> None:
    for n in (1, 10, 10_000, 1_000_000):
        # k = 0: upper = 1 - (alpha/2)^(1/n), written with expm1 to avoid cancellation at large n
        upper = -math.expm1(math.log(0.025) / n)
        assert clopper_pearson(0, n) == (0.0, pytest.approx(upper, rel=1e-13))
        # k = n: lower = (alpha/2)^(1/n)
        assert clopper_pearson(n, n) == (pytest.approx(0.025 ** (1 / n), rel=1e-13), 1.0)
    assert clopper_pearson(0, 1000, alpha=0.01)[1] == pytest.approx(
        -math.expm1(math.log(0.005) / 1000), rel=1e-13
    )
    assert clopper_pearson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        clopper_pearson(5, 4)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        clopper_pearson(-1, 4)
    for bad in (1.5, 0.0, 1.0):
        with pytest.raises(ValueError, match="alpha"):
            clopper_pearson(1, 4, alpha=bad)


def test_rate_ratio_interval() -> None:
    # no policy NMAC against 150 baseline NMACs: CRR = 0, upper bound from k = 0 of 150
    crr, lo, hi = rate_ratio_interval(0, 1000, 150, 1000)
    p_hi = 1 - 0.025 ** (1 / 150)
    assert (crr, lo) == (0.0, 0.0)
    assert hi == pytest.approx(p_hi / (1 - p_hi), rel=1e-12)
    # equal counts: CRR 1, interval symmetric in log scale
    crr, lo, hi = rate_ratio_interval(40, 5000, 40, 5000)
    assert crr == 1.0
    assert lo * hi == pytest.approx(1.0, rel=1e-9)
    assert lo < 1.0 < hi
    # unequal exposures scale the ratio
    crr, lo, hi = rate_ratio_interval(10, 1000, 10, 2000)
    assert crr == pytest.approx(2.0)
    assert lo < 2.0 < hi
    # no events at all: undefined ratio, unbounded interval
    crr, lo, hi = rate_ratio_interval(0, 100, 0, 100)
    assert math.isnan(crr)
    assert (lo, hi) == (0.0, math.inf)
    # no baseline events: ratio undefined, upper bound infinite; the lower bound maps the closed
    # form pi_lo = (alpha/2)^(1/3) of k1 = 3 events in 3, scaled by n2 / n1 = 2
    crr, lo, hi = rate_ratio_interval(3, 100, 0, 200)
    pi_lo = 0.025 ** (1 / 3)
    assert math.isnan(crr)
    assert hi == math.inf
    assert lo == pytest.approx(pi_lo / (1 - pi_lo) * 2.0, rel=1e-12)
    # the map from the Clopper-Pearson interval of k1 given k1 + k2 (R's binom.test(5, 100))
    crr, lo, hi = rate_ratio_interval(5, 1000, 95, 1000)
    assert crr == pytest.approx(5 / 95)
    assert lo == pytest.approx(0.01643188 / (1 - 0.01643188), rel=1e-6)
    assert hi == pytest.approx(0.11283491 / (1 - 0.11283491), rel=1e-6)
    with pytest.raises(ValueError, match="n1 > 0 and n2 > 0"):
        rate_ratio_interval(0, 0, 1, 10)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        rate_ratio_interval(1, 10, 11, 10)
    with pytest.raises(ValueError, match="alpha"):
        rate_ratio_interval(1, 10, 1, 10, alpha=2.0)


def test_rate_ratio_interval_covers_in_simulation() -> None:
    """Coverage >= 95 % for rare independent binomial events (the method's regime)."""
    rng = np.random.default_rng(1)
    n, p1, p2 = 20_000, 0.0005, 0.002
    true = p1 / p2
    hits = 0
    trials = 400
    for _ in range(trials):
        k1 = int(rng.binomial(n, p1))
        k2 = int(rng.binomial(n, p2))
        _, lo, hi = rate_ratio_interval(k1, n, k2, n)
        hits += lo <= true <= hi
    assert hits / trials >= 0.93  # nominal 95 %, exact methods are conservative


def test_mcnemar_exact() -> None:
    a = np.array([1, 1, 0, 0, 1, 0, 0, 0], dtype=bool)
    b = np.array([1, 0, 1, 1, 1, 1, 1, 0], dtype=bool)
    m = mcnemar_exact(a, b)
    assert (m.both, m.only_first, m.only_second) == (2, 1, 4)
    # two-sided exact: 2 * P(X <= 1), X ~ Bin(5, 1/2) = 2 * 6/32
    assert m.p_value == pytest.approx(12 / 32)
    assert mcnemar_exact(a, a).p_value == 1.0
    assert mcnemar_exact(a.tolist(), b.tolist()) == m  # plain sequences are accepted
    with pytest.raises(ValueError, match="equal shapes"):
        mcnemar_exact(a, b[:3])


def test_mcnemar_exact_published_example() -> None:
    """Fagerland, Lydersen & Laake (2013), BMC Med. Res. Methodol. 13:91, Table 1.

    Airway hyper-responsiveness before/after stem cell transplantation in 21 children
    (Bentur et al.): 1 both, 1 before only, 7 after only, 12 neither. Their exact conditional
    p-value, 2 * binomcdf(1, 8, 0.5) = 18/256, is reported as 0.070.
    """
    m = mcnemar_exact(*_paired(1, 7, both=1, neither=12))
    assert (m.both, m.only_first, m.only_second) == (1, 1, 7)
    assert m.p_value == pytest.approx(18 / 256, rel=1e-12)
    assert round(m.p_value, 3) == 0.070


@pytest.mark.parametrize(
    ("m1", "m2"),
    [(0, 1), (0, 30), (3, 3), (4, 5), (9, 2), (150, 86), (1000, 1100), (40, 400)],
)
def test_mcnemar_exact_against_exact_rational_tail(m1: int, m2: int) -> None:
    m = mcnemar_exact(*_paired(m1, m2, both=2, neither=5))
    assert (m.both, m.only_first, m.only_second) == (2, m1, m2)
    assert m.p_value == pytest.approx(_mcnemar_p(m1, m2), rel=1e-10, abs=1e-300)
