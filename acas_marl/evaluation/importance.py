"""Stratified cross-entropy importance sampling: one CE search per combination of choices.

The default estimator of ``acas-marl estimate`` (docs/rare_events.md). A single proposal over
the whole encounter space (:func:`acas_marl.evaluation.rare_events.estimate`) adapts the
choice probabilities towards the stratum where failures are easiest to find and then meets the
failures of the other strata only through the defensive component, with large weights: its
estimate is then mostly low with rare large jumps. Here the space is split into strata, one per
combination ``k`` of the scenario's start choices (nominal probability ``p_k``); each stratum is
the scenario with those options fixed, searched by its own cross-entropy run (its own
truncated-normal proposal) and estimated from its own final sample:
``P(NMAC) = sum_k p_k P(NMAC | k)``, standard error ``sqrt(sum_k p_k^2 se_k^2)``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy import stats

from acas_marl.evaluation.rare_events import (
    EncounterSpace,
    Estimate,
    ImportanceRun,
    Sample,
    Simulator,
    estimate,
)
from acas_marl.sim.scenario import Scenario, StartChoice

#: Most strata (combinations of choices) the estimator splits the space into.
MAX_STRATA = 64


@dataclass
class Stratum:
    """One combination ``k`` of the choices, its nominal probability and its space."""

    k: tuple[int, ...]
    prob: float
    space: EncounterSpace

    def label(self, space: EncounterSpace) -> str:
        return ", ".join(f"{c.label}={v}" for c, v in zip(space.choices, self.k,
                                                          strict=True)) or "all"


def strata(space: EncounterSpace) -> list[Stratum]:
    """Every combination of choices with positive probability (one stratum without choices)."""
    sc = space.scenario
    combos = list(itertools.product(*(range(len(c.probs)) for c in space.choices)))
    if len(combos) > MAX_STRATA:
        raise ValueError(f"{len(combos)} combinations of start choices; the stratified "
                         f"estimator handles at most {MAX_STRATA}")
    out = []
    for combo in combos:
        p = math.prod(c.probs[v] for c, v in zip(space.choices, combo, strict=True))
        if p <= 0:
            continue
        aircraft = list(sc.aircraft)
        for c, v in zip(space.choices, combo, strict=True):
            ac = aircraft[c.aircraft]
            assert isinstance(ac.start, StartChoice)
            aircraft[c.aircraft] = replace(ac, start=ac.start.options[v])
        fixed: Scenario = replace(sc, aircraft=tuple(aircraft))
        out.append(Stratum(tuple(combo), p, EncounterSpace(fixed)))
    return out


@dataclass
class StratifiedRun:
    """What :func:`stratified_estimate` did: one :class:`ImportanceRun` per stratum."""

    strata: list[Stratum]
    runs: list[ImportanceRun]
    estimate: Estimate
    threshold: float

    @property
    def episodes_ce(self) -> int:
        return sum(int(r.ce.samples.stage.shape[0]) for r in self.runs)

    @property
    def episodes(self) -> int:
        return self.episodes_ce + sum(int(r.final.stage.shape[0]) for r in self.runs)

    @property
    def reached(self) -> bool:
        return all(r.ce.reached for r in self.runs)

    def samples(self) -> tuple[Sample, np.ndarray]:
        """Every episode (CE stages, then final samples) and each row's stratum index."""
        parts, idx = [], []
        for j, r in enumerate(self.runs):
            for s in (r.ce.samples, r.final):
                parts.append(s)
                idx.append(np.full(s.stage.shape[0], j))
        return Sample.concat(parts), np.concatenate(idx)

    def describe(self, space: EncounterSpace) -> list[dict[str, Any]]:
        return [{"stratum": st.label(space), "p_nominal": st.prob,
                 "ce_stages": r.ce.history, "ce_reached_nmac": r.ce.reached,
                 "ce_stage_size": r.ce.history[0]["episodes"] if r.ce.history else 0,
                 "ce_refinement_stages": r.ce.refined, "refine_room": r.refine_room,
                 "estimate_given_stratum": r.estimate.to_dict(),
                 "proposal": r.ce.proposal.describe()}
                for st, r in zip(self.strata, self.runs, strict=True)]


def combine(strata_: list[Stratum], runs: list[ImportanceRun], alpha: float = 0.05) -> Estimate:
    """``sum_k p_k P_k`` with the stratified standard error; ESS over ``p_k w / n_k``."""
    p = sum(st.prob * r.estimate.p for st, r in zip(strata_, runs, strict=True))
    se = math.sqrt(sum((st.prob * r.estimate.se) ** 2 for st, r in zip(strata_, runs,
                                                                       strict=True)))
    ws = [st.prob * r.final.weight / r.final.stage.shape[0] for st, r in zip(strata_, runs,
                                                                            strict=True)]
    ys = [w * r.final.nmac for w, r in zip(ws, runs, strict=True)]
    w_all, y_all = np.concatenate(ws), np.concatenate(ys)
    ysum = float(y_all.sum())
    z = float(stats.norm.ppf(1 - alpha / 2))
    return Estimate(
        p=p, se=se, cv=se / p if p > 0 else None, ci95=(max(0.0, p - z * se), p + z * se),
        n=int(w_all.shape[0]), failures=sum(r.estimate.failures for r in runs),
        ess=float(w_all.sum() ** 2 / np.sum(w_all**2)),
        ess_failures=float(ysum**2 / np.sum(y_all**2)) if ysum > 0 else 0.0,
        max_weight_share=float(y_all.max() / ysum) if ysum > 0 else 0.0,
        mean_weight=float(w_all.sum()),
    )


def stratified_estimate(space: EncounterSpace, sim: Simulator, threshold: float, budget: int,
                        rng: np.random.Generator, **kwargs: Any) -> StratifiedRun:
    """:func:`acas_marl.evaluation.rare_events.estimate` in every stratum with an equal share
    of ``budget`` (``kwargs`` passed on), combined by :func:`combine`."""
    sts = strata(space)
    share = budget // len(sts)
    if share < 100:
        raise ValueError(f"budget {budget} gives {share} episodes to each of {len(sts)} "
                         "strata; at least 100 each are needed")
    runs = [estimate(st.space, sim, threshold, share, rng, **kwargs) for st in sts]
    return StratifiedRun(sts, runs, combine(sts, runs), threshold)


@dataclass
class ReplicatedRun:
    """What :func:`replicated_estimate` did: ``B`` independent stratified runs and their mean.

    ``estimate.se`` is the sd of the replicates' estimates / sqrt(B) and ``estimate.ci95`` the
    t interval with B - 1 degrees of freedom; ``normal_ci95`` is the normal interval of the
    same mean from the replicates' own standard errors, for comparison."""

    runs: list[StratifiedRun]
    estimate: Estimate
    normal_ci95: tuple[float, float]
    threshold: float
    seeds: list[int]

    @property
    def reached(self) -> bool:
        return all(r.reached for r in self.runs)


def replicated_estimate(space: EncounterSpace, sim: Simulator, threshold: float, budget: int,
                        seed: int, replicates: int, alpha: float = 0.05,
                        **kwargs: Any) -> ReplicatedRun:
    """``replicates`` independent :func:`stratified_estimate` runs of ``budget // replicates``
    episodes each, replicate j drawing from ``default_rng(seed * replicates + j)`` (so the
    replicates of seed s are the single runs of seeds s B .. s B + B - 1).

    One run's standard error comes from its final sample only: it cannot see the variance of
    the proposal that its cross-entropy search chose, which is where a missed failure region
    shows (docs/rare_events.md#validation). The spread of independent replicates includes it:
    the estimate is their mean, its interval ``mean -+ t_{B-1} sd / sqrt(B)``."""
    if replicates < 2:
        raise ValueError(f"replicates must be >= 2, got {replicates}")
    seeds = [seed * replicates + j for j in range(replicates)]
    runs = [stratified_estimate(space, sim, threshold, budget // replicates,
                                np.random.default_rng(s), **kwargs) for s in seeds]
    ps = np.array([r.estimate.p for r in runs])
    p = float(ps.mean())
    se = float(ps.std(ddof=1) / math.sqrt(replicates))
    t = float(stats.t.ppf(1 - alpha / 2, replicates - 1))
    se_within = math.sqrt(sum(r.estimate.se ** 2 for r in runs)) / replicates
    z = float(stats.norm.ppf(1 - alpha / 2))
    ys = [r.estimate.max_weight_share * r.estimate.p for r in runs]
    est = Estimate(
        p=p, se=se, cv=se / p if p > 0 else None, ci95=(max(0.0, p - t * se), p + t * se),
        n=sum(r.estimate.n for r in runs), failures=sum(r.estimate.failures for r in runs),
        ess=sum(r.estimate.ess for r in runs),
        ess_failures=sum(r.estimate.ess_failures for r in runs),
        max_weight_share=max(ys) / (replicates * p) if p > 0 else 0.0,
        mean_weight=float(np.mean([r.estimate.mean_weight for r in runs])),
    )
    return ReplicatedRun(runs, est, (max(0.0, p - z * se_within), p + z * se_within),
                         threshold, seeds)
