"""Subset simulation (Au and Beck 2001) of P(NMAC): a second rare-event method.

Within each stratum of :mod:`acas_marl.evaluation.importance` (a combination of start
choices), the continuous coordinates are mapped to standard-normal space, ``z = Phi^-1(u)``.
Level 0 draws ``n`` nominal encounters; each next level is the ``p0``-quantile of the minimum
separation among the current ones, and its ``p0 n`` seeds start Markov chains that stay in
``{score <= level}``: a Gaussian step ``z' = z + lam sd xi``
(random-walk Metropolis for N(0, I), step ``lam sd_seeds`` per coordinate, ``lam`` adapted
towards 44 % acceptance) accepted when ``z'`` is still below the level. The chains
advance together, one batched simulation per step. Once the NMAC distance is reached,
``P(NMAC | k) = p0^(m) * (fraction of NMACs at the last level)``. The coefficient of variation is
the independent-levels approximation ``sqrt(sum_i (1 - p_i) / (p_i n))``, which ignores the
correlation within chains and so understates the error (Au and Beck's gamma factor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from acas_marl.evaluation.importance import Stratum, strata
from acas_marl.evaluation.rare_events import EncounterSpace, Simulator


@dataclass
class SubsetRun:
    """One stratum's subset simulation."""

    stratum: Stratum
    p: float
    cv: float | None
    levels: list[float]
    episodes: int
    reached: bool
    history: list[dict[str, Any]] = field(default_factory=list)


def _states(space: EncounterSpace, z: np.ndarray) -> np.ndarray:
    u = stats.norm.cdf(z)
    return space.states(u, np.zeros((z.shape[0], space.c), dtype=np.int64))


def subset_stratum(space: EncounterSpace, st: Stratum, sim: Simulator, threshold: float,
                   rng: np.random.Generator, n: int = 1000, p0: float = 0.1,
                   max_levels: int = 12) -> SubsetRun:
    """Subset simulation of ``P(score <= threshold)`` in one stratum (``st.space``)."""
    sp = st.space
    d = sp.d
    z = rng.standard_normal((n, d))
    nmac, score = sim(_states(sp, z))
    episodes = n
    p = 1.0
    terms: list[float] = []
    levels: list[float] = []
    history: list[dict[str, Any]] = []
    n_seed = max(1, int(p0 * n))
    for _ in range(max_levels):
        frac = float(np.mean(nmac))
        if frac >= p0 or d == 0:
            p *= frac
            terms.append(frac)
            levels.append(threshold)
            history.append({"level_m": threshold, "fraction": frac})
            break
        order = np.argsort(score, kind="stable")
        level = float(score[order[n_seed - 1]])
        level = max(level, threshold)
        levels.append(level)
        history.append({"level_m": level, "fraction": p0})
        p *= p0
        terms.append(p0)
        zs, ss, fs = z[order[:n_seed]], score[order[:n_seed]], nmac[order[:n_seed]]
        steps = math.ceil(n / n_seed)
        chains_z, chains_s, chains_f = [zs], [ss], [fs]
        cz, cs, cf = zs.copy(), ss.copy(), fs.copy()
        scale = np.maximum(zs.std(axis=0), 1e-4) if n_seed > 1 else np.ones(d)
        lam = 1.0
        for _ in range(steps - 1):
            prop = cz + lam * scale * rng.standard_normal(cz.shape)
            log_a = np.sum(stats.norm.logpdf(prop) - stats.norm.logpdf(cz), axis=1)
            pf, ps = sim(_states(sp, prop))
            episodes += prop.shape[0]
            ok = (ps <= level) & (np.log(rng.random(prop.shape[0])) < log_a)
            cz[ok], cs[ok], cf[ok] = prop[ok], ps[ok], pf[ok]
            lam *= math.exp(float(np.mean(ok)) - 0.44)  # towards 44 % acceptance
            chains_z.append(cz.copy())
            chains_s.append(cs.copy())
            chains_f.append(cf.copy())
        z = np.concatenate(chains_z)[:n]
        score = np.concatenate(chains_s)[:n]
        nmac = np.concatenate(chains_f)[:n]
    else:
        return SubsetRun(st, 0.0, None, levels, episodes, False, history)
    cv = math.sqrt(sum((1 - t) / (t * n) for t in terms)) if p > 0 else None
    return SubsetRun(st, p, cv, levels, episodes, True, history)


def subset_simulation(space: EncounterSpace, sim: Simulator, threshold: float,
                      rng: np.random.Generator, n: int = 1000, p0: float = 0.1,
                      max_levels: int = 12) -> tuple[float, float | None, list[SubsetRun]]:
    """``sum_k p_k P(NMAC | k)`` by subset simulation in every stratum; returns
    (estimate, approximate cv, per-stratum runs)."""
    runs = [subset_stratum(space, st, sim, threshold, rng, n, p0, max_levels=max_levels)
            for st in strata(space)]
    p = sum(r.stratum.prob * r.p for r in runs)
    var = sum((r.stratum.prob * r.p * r.cv) ** 2 for r in runs if r.cv is not None)
    return p, (math.sqrt(var) / p if p > 0 else None), runs
