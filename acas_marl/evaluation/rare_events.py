"""Rare-event estimation of P(NMAC): the cross-entropy method with importance sampling.

An encounter of a scenario is a deterministic function of a parameter vector ``(u, k)``
(:class:`~acas_marl.evaluation.space.EncounterSpace`: every uniform value of a start, every
drawn turn rate of a manoeuvre, every choice); under the nominal distribution the ``u_j`` are
independent U(0, 1) and ``k_c`` has the scenario's weights, which with the acceptance of
relative starts (:meth:`EncounterSpace.log_target`) is exactly the distribution
:meth:`Scenario.sample_encounter` draws from (not the same draws: a different generator use).

:func:`cross_entropy` adapts a proposal (:class:`Proposal`: one truncated normal per continuous
coordinate, one categorical per choice, mixed with the nominal distribution as a defensive
component) towards NMAC, with the minimum separation as the score and levels quantile-adapted as in
Rubinstein's CE for rare events; :func:`estimate` then draws a fresh sample from the final
proposal and returns the importance-weighted P(NMAC) with its standard error, coefficient of
variation, effective sample sizes and a 95 % interval (:class:`Estimate`). docs/rare_events.md
says how it works and when to trust it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from acas_marl.evaluation.controllers import Controller
from acas_marl.evaluation.engine import primary_aircraft
from acas_marl.evaluation.space import Choice, Coordinate, EncounterSpace, Proposal, fit
from acas_marl.evaluation.workers import run_parallel
from acas_marl.sim.core import COLLISION
from acas_marl.sim.scenario import Scenario

__all__ = ["CEResult", "Choice", "Coordinate", "EncounterSpace", "Estimate", "ImportanceRun",
           "Proposal", "Sample", "Simulator", "cross_entropy", "draw", "estimate",
           "mixture_weights", "r_nmac", "simulator"]


# --- simulation -----------------------------------------------------------------------------
Simulator = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def simulator(scenario: Scenario, controllers: Mapping[int, Controller],
              batch: int = 4096, workers: int | None = None) -> Simulator:
    """A function from initial states (n, N, 3) to (NMAC of the primary aircraft (n,) bool,
    its minimum separation (n,) m), flown by :func:`acas_marl.evaluation.workers.run_parallel`
    (``workers`` processes, default every core; the results do not depend on it)."""
    i0 = primary_aircraft(scenario)

    def sim(init: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = init.shape[0]
        res = run_parallel(scenario, np.arange(n), controllers, workers=workers, batch=batch,
                           initial_states=init)
        return res.outcome[:, i0] == COLLISION, res.metric("min_d_sep", i0).copy()

    return sim


def r_nmac(scenario: Scenario) -> float:
    """The NMAC distance of the primary aircraft (m): the smallest sum of collision radii."""
    i0 = primary_aircraft(scenario)
    r = scenario.aircraft[i0].r_collision
    return min(r + ac.r_collision for j, ac in enumerate(scenario.aircraft) if j != i0)


@dataclass
class Sample:
    """Episodes drawn from a proposal: coordinates, log densities, outcome and score."""

    stage: np.ndarray
    u: np.ndarray
    k: np.ndarray
    log_p: np.ndarray
    log_q: np.ndarray
    nmac: np.ndarray
    score: np.ndarray
    init: np.ndarray

    @property
    def weight(self) -> np.ndarray:
        return np.exp(self.log_p - self.log_q)

    @staticmethod
    def concat(parts: list[Sample]) -> Sample:
        return Sample(*(np.concatenate([getattr(p, f) for p in parts])
                        for f in ("stage", "u", "k", "log_p", "log_q", "nmac", "score", "init")))


def draw(space: EncounterSpace, prop: Proposal, sim: Simulator, rng: np.random.Generator,
         n: int, stage: int) -> Sample:
    """``n`` draws from ``prop``; the encounters the scenario accepts are flown by ``sim``
    (a relative start it would redraw has weight 0: no NMAC, score +inf, not flown)."""
    u, k = prop.sample(rng, n)
    init, accepted = space.place(u, k)
    nmac, score = np.zeros(n, dtype=bool), np.full(n, np.inf)
    if accepted.all():
        nmac, score = sim(init)
    elif accepted.any():
        nmac[accepted], score[accepted] = sim(init[accepted])
    return Sample(np.full(n, stage), u, k, space.log_target(u, k, init, accepted),
                  prop.log_density(u, k), nmac, score, init)


@dataclass
class CEResult:
    """The cross-entropy stages: the final proposal, the levels and every episode flown.

    ``proposals[t]`` is the proposal stage t drew from (stage 0: the nominal distribution);
    ``refined`` counts the stages drawn after the NMAC level was reached."""

    proposal: Proposal
    levels: list[float]
    samples: Sample
    reached: bool
    history: list[dict[str, Any]] = field(default_factory=list)
    proposals: list[Proposal] = field(default_factory=list)
    refined: int = 0


def mixture_weights(samples: Sample, proposals: list[Proposal]) -> np.ndarray:
    """Balance-heuristic (deterministic-mixture) weights ``p / sum_t (n_t / n) q_t`` of every
    episode of ``samples``, stage t having drawn ``n_t`` of them from ``proposals[t]``: one
    consistent weighting of all stages together, whichever stage drew an episode. The stages
    are numbered 0 .. len(proposals) - 1 (``Sample.stage``; the final sample's -1 is not one)."""
    counts = np.bincount(samples.stage, minlength=len(proposals)).astype(float)
    keep = counts > 0
    lq = np.stack([q.log_density(samples.u, samples.k)
                   for q, kept in zip(proposals, keep, strict=True) if kept])
    log_mix = np.logaddexp.reduce(lq + np.log(counts[keep] / counts.sum())[:, None], axis=0)
    return np.exp(samples.log_p - log_mix)


def cross_entropy(space: EncounterSpace, sim: Simulator, threshold: float,
                  rng: np.random.Generator, n_stage: int = 1000, rho: float = 0.1,
                  max_stages: int = 20, smoothing: float = 0.9,
                  defensive: float = 0.1, refine: int = 0, spread: float = 1.0) -> CEResult:
    """Adapt the proposal towards ``score <= threshold`` (Rubinstein's multilevel CE).

    Stage t draws ``n_stage`` episodes from the current proposal; the level is the
    ``rho``-quantile of their scores, ``gamma_t``; the elite (score <= gamma_t) with
    likelihood-ratio weights p / q refits the proposal (smoothed: ``smoothing`` of the new fit,
    the rest of the old). Once a stage has at least ``max(10, rho n_stage / 2)`` NMACs the
    level is ``threshold`` itself, the elite is the failures, and that fit ends the search
    (``reached``); otherwise it ends after ``max_stages``.

    With ``refine > 0`` the level also counts as reached once the stages together have found
    that many failures, and ``refine`` stages more (beyond ``max_stages`` if need be) follow:
    each draws from the current fit with its standard deviations widened by ``spread``; after
    it (and at the stage that reaches the level) the proposal is refit, unsmoothed, on every
    failure found so far, all stages together, with :func:`mixture_weights` (a coordinate no
    failure uses keeps the fit before it). The fit at the stage that first reaches the level
    only sees the part of the failure set its proposal sampled, which is where the multilevel
    path arrived (on ``paper_psi4`` the narrow tip of a wedge-shaped band whose mass lies
    elsewhere); the refinement lets it walk to the rest of the set (docs/rare_events.md).
    """
    prop = space.nominal()
    parts: list[Sample] = []
    proposals: list[Proposal] = []
    levels: list[float] = []
    history: list[dict[str, Any]] = []
    reached = False
    refined = 0
    enough = max(10, int(rho * n_stage / 2))
    n_found = 0  # failures of every stage so far
    for t in itertools.count():
        source = prop  # what this stage draws from: the fit, widened when it refines
        if reached:
            if refined >= refine:
                break
            source = prop.widened(spread)
            refined += 1
        elif t >= max_stages:
            break
        s = draw(space, source, sim, rng, n_stage, t)
        parts.append(s)
        proposals.append(source)
        n_fail = int(s.nmac.sum())
        n_found += n_fail
        if reached or (refine > 0 and n_found >= enough):
            # the level is reached (by this stage or with the earlier ones): refit on every
            # failure so far, each stage's weighted as drawn from the mixture of all stages
            reached = True
            pooled = Sample.concat(parts)
            levels.append(threshold)
            history.append({"stage": t, "episodes": n_stage, "level_m": threshold,
                            "nmac": n_fail, "elite": n_found, "refine": refined > 0})
            w = mixture_weights(pooled, proposals)
            prop = fit(prop, pooled.u[pooled.nmac], pooled.k[pooled.nmac],
                       w[pooled.nmac], 1.0)
            prop.defensive = defensive
            continue
        if n_fail >= enough:
            gamma, elite = threshold, s.nmac
        else:
            finite = np.where(np.isfinite(s.score), s.score, 1e300)  # not flown: +inf
            gamma = max(threshold, float(np.quantile(finite, rho)))
            elite = (s.score <= gamma) | s.nmac
        levels.append(gamma)
        history.append({"stage": t, "episodes": n_stage, "level_m": gamma,
                        "nmac": n_fail, "elite": int(elite.sum())})
        if not elite.any():
            break
        prop = fit(prop, s.u[elite], s.k[elite], s.weight[elite], smoothing)
        prop.defensive = defensive
        if n_fail >= enough:
            reached = True
    return CEResult(prop, levels, Sample.concat(parts), reached, history, proposals, refined)


# --- the estimate ---------------------------------------------------------------------------
@dataclass
class Estimate:
    """Importance-sampling estimate of P(NMAC) from ``n`` episodes of one proposal.

    Attributes:
        p: the estimate, mean of w I.
        se: its standard error, sd(w I) / sqrt(n).
        cv: se / p (relative error; None when p = 0).
        ci95: p -+ 1.96 se, the lower end clipped at 0.
        ess: effective sample size of all weights, (sum w)^2 / sum w^2.
        ess_failures: of the failures' weights, (sum w I)^2 / sum (w I)^2.
        failures: episodes with an NMAC.
        max_weight_share: the largest single share of sum w I (1: one episode decides it).
    """

    p: float
    se: float
    cv: float | None
    ci95: tuple[float, float]
    n: int
    failures: int
    ess: float
    ess_failures: float
    max_weight_share: float
    mean_weight: float

    @staticmethod
    def of(sample: Sample, alpha: float = 0.05) -> Estimate:
        w = sample.weight
        y = w * sample.nmac
        n = int(y.shape[0])
        p = float(y.mean())
        se = float(y.std(ddof=1) / math.sqrt(n)) if n > 1 else math.inf
        z = float(stats.norm.ppf(1 - alpha / 2))
        ys = float(y.sum())
        return Estimate(
            p=p, se=se, cv=se / p if p > 0 else None,
            ci95=(max(0.0, p - z * se), p + z * se), n=n, failures=int(sample.nmac.sum()),
            ess=float(w.sum() ** 2 / np.sum(w**2)),
            ess_failures=float(ys**2 / np.sum(y**2)) if ys > 0 else 0.0,
            max_weight_share=float(y.max() / ys) if ys > 0 else 0.0,
            mean_weight=float(w.mean()),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "p_nmac": self.p, "se": self.se, "cv": self.cv,
            "relative_half_width": None if self.cv is None else 1.959963984540054 * self.cv,
            "p_nmac_ci95": list(self.ci95), "episodes": self.n, "failures": self.failures,
            "ess": self.ess, "ess_failures": self.ess_failures,
            "max_weight_share": self.max_weight_share, "mean_weight": self.mean_weight,
        }

    def crude_equivalent(self) -> float | None:
        """Crude Monte-Carlo episodes for the same relative error: (1 - p) / (p cv^2)."""
        if not self.cv or self.p <= 0:
            return None
        return (1 - self.p) / (self.p * self.cv**2)


@dataclass
class ImportanceRun:
    """What :func:`estimate` did: the CE stages, the final sample and its estimate;
    ``refine_room``: the refinement stages the budget left room for (at most those asked)."""

    ce: CEResult
    final: Sample
    estimate: Estimate
    threshold: float
    refine_room: int = 0


def estimate(space: EncounterSpace, sim: Simulator, threshold: float, budget: int,
             rng: np.random.Generator, stage_fraction: float = 0.5, n_stage: int | None = None,
             rho: float = 0.1, defensive: float = 0.1, max_stages: int = 20,
             spread: float = 1.5, refine: int = 2,
             refine_spread: float = 3.0) -> ImportanceRun:
    """CE adaptation with at most ``stage_fraction`` of ``budget`` episodes (stages of
    ``n_stage``, by default that share / 15, 200 to 2000), then importance sampling with the
    rest from the final proposal (a fresh sample: the estimate does not reuse the episodes
    that chose the proposal, so it is unbiased whatever they were). ``refine`` stages more
    follow a reached NMAC level, out of the final sample's share (:func:`cross_entropy`), each
    drawn with the standard deviations widened by ``refine_spread``. ``spread`` widens the
    final proposal's, so it also covers the tails of a failure region that the elite's moments
    describe too narrowly (a curved band)."""
    if budget < 100:
        raise ValueError(f"budget must be >= 100 episodes, got {budget}")
    if n_stage is None:  # at most the CE share itself (a small budget: one stage of it)
        n_stage = min(max(200, min(2000, int(stage_fraction * budget / 15))),
                      max(10, int(stage_fraction * budget)))
    stages = max(1, min(max_stages, int(stage_fraction * budget) // n_stage))
    if budget - n_stage < 1:
        raise ValueError(f"budget {budget} leaves no final sample after a CE stage of "
                         f"{n_stage} episodes")
    # the refinement stages come out of the final sample's share, which keeps >= one stage; a
    # share with no room for them searches as without refinement (and says so: refine_room)
    refine = max(0, min(refine, (budget - stages * n_stage) // n_stage - 1))
    ce = cross_entropy(space, sim, threshold, rng, n_stage=n_stage, rho=rho,
                       max_stages=stages, defensive=defensive, refine=refine,
                       spread=refine_spread)
    n_final = budget - ce.samples.stage.shape[0]
    ce.proposal = ce.proposal.widened(spread)
    final = draw(space, ce.proposal, sim, rng, n_final, -1)
    return ImportanceRun(ce, final, Estimate.of(final), threshold, refine)
