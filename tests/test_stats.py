"""Exact intervals of acas_marl.evaluation.stats against textbook values and their defining properties."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acas_marl.evaluation.stats import (
    beta_ppf,
    betainc,
    binom_cdf,
    clopper_pearson,
    mcnemar_exact,
    rate_ratio_interval,
)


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
    assert 1.0 - binom_cdf(k - 1, n, lo) == pytest.approx(alpha / 2, rel=1e-8)
    assert binom_cdf(k, n, hi) == pytest.approx(alpha / 2, rel=1e-8)


def test_clopper_pearson_zero_events_closed_form_and_edge_cases() -> None:
    for n in (1, 10, 10_000, 1_000_000):
        assert clopper_pearson(0, n)[1] == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-12)
    assert clopper_pearson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        clopper_pearson(5, 4)
    with pytest.raises(ValueError, match="alpha"):
        clopper_pearson(1, 4, alpha=1.5)


def test_betainc_symmetry_and_known_values() -> None:
    assert betainc(1.0, 1.0, 0.3) == pytest.approx(0.3, abs=1e-14)  # Beta(1,1) is uniform
    assert betainc(2.0, 1.0, 0.5) == pytest.approx(0.25, abs=1e-14)  # x^2
    for a, b, x in [(2.5, 7.0, 0.2), (30.0, 3.0, 0.9), (0.5, 0.5, 0.01)]:
        assert betainc(a, b, x) == pytest.approx(1.0 - betainc(b, a, 1.0 - x), abs=1e-12)
        assert betainc(a, b, beta_ppf(betainc(a, b, x), a, b)) == pytest.approx(
            betainc(a, b, x), abs=1e-12
        )
    # arcsine distribution: I_x(1/2, 1/2) = 2/pi asin(sqrt(x))
    assert betainc(0.5, 0.5, 0.01) == pytest.approx(2 / math.pi * math.asin(0.1), abs=1e-12)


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
    # no baseline events: ratio undefined, upper bound infinite
    crr, lo, hi = rate_ratio_interval(3, 100, 0, 100)
    assert math.isnan(crr)
    assert hi == math.inf
    assert lo > 0.0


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
    with pytest.raises(ValueError, match="equal shapes"):
        mcnemar_exact(a, b[:3])
