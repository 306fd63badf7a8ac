"""Rare-event estimation of P(NMAC): the cross-entropy method with importance sampling.

An encounter of a scenario is a deterministic function of a parameter vector: every
:class:`~acas_marl.sim.scenario.Uniform` value of a start (and of every option of a
:class:`~acas_marl.sim.scenario.StartChoice`) is one coordinate ``u_j`` in [0, 1] (value =
``low + u_j (high - low)``), and every choice is one categorical coordinate ``k_c``
(:class:`EncounterSpace`). Under the nominal distribution the ``u_j`` are independent
U(0, 1) and ``k_c`` has the scenario's weights, which is exactly the distribution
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

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from acas_marl.evaluation.controllers import Controller
from acas_marl.evaluation.engine import primary_aircraft
from acas_marl.evaluation.workers import run_parallel
from acas_marl.sim.core import COLLISION
from acas_marl.sim.scenario import RelativeStart, Scenario, StartChoice, StartState, Uniform

_FIELDS = ("x", "y", "psi")


# --- the parameter space --------------------------------------------------------------------
@dataclass(frozen=True)
class Coordinate:
    """One continuous coordinate: ``field`` of ``aircraft``'s start (option ``option`` of its
    choice, or -1 without a choice), ``low + u (high - low)``."""

    aircraft: int
    option: int
    field: str
    low: float
    high: float

    @property
    def label(self) -> str:
        opt = "" if self.option < 0 else f"[{self.option}]"
        return f"a{self.aircraft}{opt}.{self.field}"


@dataclass(frozen=True)
class Choice:
    """One categorical coordinate: which option of ``aircraft``'s start choice, with the
    nominal probabilities ``probs``."""

    aircraft: int
    probs: tuple[float, ...]

    @property
    def label(self) -> str:
        return f"a{self.aircraft}.choice"


class EncounterSpace:
    """The encounters of ``scenario`` as a function of ``(u, k)``: ``u`` (n, d) in [0, 1],
    ``k`` (n, c) integer choices.

    Args:
        scenario: a scenario whose starts are :class:`StartState` or choices of them.

    Raises:
        ValueError: a :class:`RelativeStart` (its rejection of starts outside the airspace
            makes the nominal density unnormalised; not supported yet).
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        coords: list[Coordinate] = []
        choices: list[Choice] = []
        self._options: list[tuple[StartState, ...]] = []
        self._choice_of: list[int] = []  # aircraft -> choice column, or -1
        for i, ac in enumerate(scenario.aircraft):
            start = ac.start
            opts = start.options if isinstance(start, StartChoice) else (start,)
            for o in opts:
                if isinstance(o, RelativeStart):
                    raise ValueError(
                        f"aircraft {ac.name!r}: a relative start (relative_to) is not supported "
                        "by the rare-event estimator yet; use starts with x, y, psi"
                    )
            states = tuple(o for o in opts if isinstance(o, StartState))
            self._options.append(states)
            if isinstance(start, StartChoice):
                n = len(states)
                w = np.ones(n) if start.weights is None else np.asarray(start.weights, float)
                self._choice_of.append(len(choices))
                choices.append(Choice(i, tuple(float(p) for p in w / w.sum())))
            else:
                self._choice_of.append(-1)
            for k, s in enumerate(states):
                for f in _FIELDS:
                    v = getattr(s, f)
                    if isinstance(v, Uniform):
                        opt = k if isinstance(start, StartChoice) else -1
                        coords.append(Coordinate(i, opt, f, float(v.low), float(v.high)))
        self.coords = tuple(coords)
        self.choices = tuple(choices)

    @property
    def d(self) -> int:
        """Continuous coordinates."""
        return len(self.coords)

    @property
    def c(self) -> int:
        """Categorical coordinates."""
        return len(self.choices)

    def labels(self) -> list[str]:
        return [c.label for c in self.coords] + [c.label for c in self.choices]

    def option_of(self, k: np.ndarray, aircraft: int) -> np.ndarray:
        """The option each row flies for ``aircraft`` (0 without a choice), shape (n,)."""
        col = self._choice_of[aircraft]
        return np.zeros(k.shape[0], dtype=np.int64) if col < 0 else k[:, col].astype(np.int64)

    def used(self, k: np.ndarray) -> np.ndarray:
        """Which continuous coordinates each row's encounter depends on, shape (n, d) bool
        (a coordinate of an option not chosen is drawn but unused)."""
        out = np.ones((k.shape[0], self.d), dtype=bool)
        for j, co in enumerate(self.coords):
            if co.option >= 0:
                out[:, j] = self.option_of(k, co.aircraft) == co.option
        return out

    def states(self, u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Initial states (n, N, 3): x, y (m), psi (deg in [0, 360)), as
        :meth:`Scenario.sample_encounter` builds them."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        k = np.asarray(k, dtype=np.int64).reshape(u.shape[0], self.c)
        n = u.shape[0]
        sc = self.scenario
        out = np.empty((n, len(sc.aircraft), 3))
        col = {(co.aircraft, co.option, co.field): j for j, co in enumerate(self.coords)}
        for i, ac in enumerate(sc.aircraft):
            opt = self.option_of(k, i)
            choice = self._choice_of[i] >= 0
            for o, s in enumerate(self._options[i]):
                rows = opt == o
                if not rows.any():
                    continue
                vals = []
                for f in _FIELDS:
                    v = getattr(s, f)
                    if isinstance(v, Uniform):
                        j = col[(i, o if choice else -1, f)]
                        vals.append(v.low + u[rows, j] * (v.high - v.low))
                    else:
                        vals.append(np.full(int(rows.sum()), float(v)))
                x, y, psi = vals
                if s.psi_relative_to_goal:
                    if ac.goal is None:
                        raise ValueError(f"aircraft {ac.name!r}: psi_relative_to_goal needs a goal")
                    psi = psi + np.degrees(np.arctan2(ac.goal.y - y, ac.goal.x - x))
                out[rows, i] = np.stack([x, y, psi % 360.0], axis=1)
        return out

    def nominal(self) -> Proposal:
        """The nominal distribution as a proposal (U(0, 1) and the scenario's weights)."""
        return Proposal(np.full(self.d, _U_MEAN), np.full(self.d, np.inf),
                        [np.asarray(c.probs) for c in self.choices], defensive=0.0, space=self)

    def log_nominal(self, u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Log nominal density of each row in (u, k) coordinates (u uniform: the choices only)."""
        out = np.zeros(np.asarray(u).shape[0])
        for c, ch in enumerate(self.choices):
            out += np.log(np.asarray(ch.probs))[k[:, c]]
        return out


# --- the proposal ---------------------------------------------------------------------------
#: Mean and standard deviation of U(0, 1): where a uniform coordinate's fit starts from.
_U_MEAN, _U_SD = 0.5, math.sqrt(1.0 / 12.0)


@dataclass
class Proposal:
    """Independent truncated normals on [0, 1] (mean ``mu_j``, scale ``sigma_j``; ``sigma_j =
    inf`` is U(0, 1)) per continuous coordinate and categorical ``probs[c]`` per choice, mixed
    with the nominal distribution: q = defensive p + (1 - defensive) q_adapted.

    A truncated normal keeps its density where a failure region meets the edge of a range (a
    Beta with a shape above 1 vanishes there, which starves the edge of samples and biases the
    estimate low). The defensive component bounds every importance weight by 1 / defensive.
    """

    mu: np.ndarray
    sigma: np.ndarray
    probs: list[np.ndarray]
    defensive: float
    space: EncounterSpace

    def _bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        fin = np.isfinite(self.sigma)
        sig = np.where(fin, self.sigma, 1.0)
        return fin, (0.0 - self.mu) / sig, (1.0 - self.mu) / sig

    def sample(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` draws: u (n, d), k (n, c)."""
        sp = self.space
        nominal = rng.random(n) < self.defensive
        u = rng.random((n, sp.d))
        fin, lo, hi = self._bounds()
        for j in np.flatnonzero(fin):
            u[:, j] = stats.truncnorm.rvs(lo[j], hi[j], loc=self.mu[j], scale=self.sigma[j],
                                          size=n, random_state=rng)
        u[nominal] = rng.random((int(nominal.sum()), sp.d))
        k = np.empty((n, sp.c), dtype=np.int64)
        for c, ch in enumerate(sp.choices):
            k[:, c] = rng.choice(len(ch.probs), size=n, p=self.probs[c])
            k[nominal, c] = rng.choice(len(ch.probs), size=int(nominal.sum()), p=ch.probs)
        return np.clip(u, 0.0, 1.0), k

    def log_adapted(self, u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Log density of the adapted component over the coordinates each row uses."""
        used = self.space.used(k)
        lp = np.zeros_like(u)
        fin, lo, hi = self._bounds()
        for j in np.flatnonzero(fin):
            lp[:, j] = stats.truncnorm.logpdf(u[:, j], lo[j], hi[j], loc=self.mu[j],
                                              scale=self.sigma[j])
        out = np.where(used, lp, 0.0).sum(axis=1)
        for c in range(self.space.c):
            out += np.log(self.probs[c])[k[:, c]]
        return np.asarray(out)

    def log_density(self, u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Log density of the mixture (the coordinates not used integrate out of both parts)."""
        la = self.log_adapted(u, k)
        ln = self.space.log_nominal(u, k)
        if self.defensive <= 0.0:
            return la
        return np.logaddexp(math.log(self.defensive) + ln, math.log1p(-self.defensive) + la)

    def describe(self) -> dict[str, Any]:
        sp = self.space
        return {
            "family": "truncated normal on [0, 1] per coordinate, categorical per choice",
            "defensive": self.defensive,
            "continuous": [
                {"coordinate": co.label, "mu": float(self.mu[j]),
                 "sigma": float(self.sigma[j]) if np.isfinite(self.sigma[j]) else None,
                 "mu_value": co.low + float(self.mu[j]) * (co.high - co.low),
                 "sigma_value": float(self.sigma[j]) * (co.high - co.low)
                 if np.isfinite(self.sigma[j]) else None}
                for j, co in enumerate(sp.coords)
            ],
            "choices": [{"coordinate": ch.label, "probs": [float(p) for p in self.probs[c]]}
                        for c, ch in enumerate(sp.choices)],
        }


def _fit(prop: Proposal, u: np.ndarray, k: np.ndarray, w: np.ndarray,
         smoothing: float) -> Proposal:
    """Weighted mean and standard deviation of the elite rows (each coordinate over the rows
    that use it), smoothed with the previous ones; weighted choice frequencies likewise."""
    sp = prop.space
    used = sp.used(k)
    mu, sigma = prop.mu.copy(), prop.sigma.copy()
    for j in range(sp.d):
        ww = w * used[:, j]
        if ww.sum() <= 0:
            continue
        ww = ww / ww.sum()
        m = float(np.sum(ww * u[:, j]))
        sd = math.sqrt(float(np.sum(ww * (u[:, j] - m) ** 2)))
        m0, sd0 = (mu[j], sigma[j]) if np.isfinite(sigma[j]) else (_U_MEAN, _U_SD)
        mu[j] = smoothing * m + (1 - smoothing) * m0
        sigma[j] = max(smoothing * sd + (1 - smoothing) * sd0, 1e-7)
    probs = []
    for c, ch in enumerate(sp.choices):
        f = np.bincount(k[:, c], weights=w, minlength=len(ch.probs))
        f = f / f.sum() if f.sum() > 0 else prop.probs[c]
        p = smoothing * f + (1 - smoothing) * prop.probs[c]
        p = 0.98 * p + 0.02 * np.asarray(ch.probs)  # every option keeps some mass
        probs.append(p / p.sum())
    return Proposal(mu, sigma, probs, prop.defensive, sp)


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
    """``n`` episodes from ``prop``, flown by ``sim``."""
    u, k = prop.sample(rng, n)
    init = space.states(u, k)
    nmac, score = sim(init)
    return Sample(np.full(n, stage), u, k, space.log_nominal(u, k), prop.log_density(u, k),
                  nmac, score, init)


@dataclass
class CEResult:
    """The cross-entropy stages: the final proposal, the levels and every episode flown."""

    proposal: Proposal
    levels: list[float]
    samples: Sample
    reached: bool
    history: list[dict[str, Any]] = field(default_factory=list)


def cross_entropy(space: EncounterSpace, sim: Simulator, threshold: float,
                  rng: np.random.Generator, n_stage: int = 1000, rho: float = 0.1,
                  max_stages: int = 20, smoothing: float = 0.9,
                  defensive: float = 0.1) -> CEResult:
    """Adapt the proposal towards ``score <= threshold`` (Rubinstein's multilevel CE).

    Stage t draws ``n_stage`` episodes from the current proposal; the level is the
    ``rho``-quantile of their scores, ``gamma_t``; the elite (score <= gamma_t) with
    likelihood-ratio weights p / q refits the proposal (smoothed: ``smoothing`` of the new fit,
    the rest of the old). Once a stage has at least ``max(10, rho n_stage / 2)`` NMACs the
    level is ``threshold`` itself, the elite is the failures, and that fit ends the search
    (``reached``); otherwise it ends after ``max_stages``.
    """
    prop = space.nominal()
    parts: list[Sample] = []
    levels: list[float] = []
    history: list[dict[str, Any]] = []
    reached = False
    enough = max(10, int(rho * n_stage / 2))
    for t in range(max_stages):
        s = draw(space, prop, sim, rng, n_stage, t)
        parts.append(s)
        n_fail = int(s.nmac.sum())
        if n_fail >= enough:
            gamma, elite = threshold, s.nmac
        else:
            gamma = max(threshold, float(np.quantile(s.score, rho)))
            elite = (s.score <= gamma) | s.nmac
        levels.append(gamma)
        history.append({"stage": t, "episodes": n_stage, "level_m": gamma,
                        "nmac": n_fail, "elite": int(elite.sum())})
        if not elite.any():
            break
        prop = _fit(prop, s.u[elite], s.k[elite], s.weight[elite], smoothing)
        prop.defensive = defensive
        if n_fail >= enough:
            reached = True
            break
    return CEResult(prop, levels, Sample.concat(parts), reached, history)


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
    """What :func:`estimate` did: the CE stages, the final sample and its estimate."""

    ce: CEResult
    final: Sample
    estimate: Estimate
    threshold: float


def estimate(space: EncounterSpace, sim: Simulator, threshold: float, budget: int,
             rng: np.random.Generator, stage_fraction: float = 0.5, n_stage: int | None = None,
             rho: float = 0.1, defensive: float = 0.1, max_stages: int = 20,
             spread: float = 2.0) -> ImportanceRun:
    """CE adaptation with at most ``stage_fraction`` of ``budget`` episodes (stages of
    ``n_stage``, by default that share / 15, 200 to 2000), then importance sampling with the
    rest from the final proposal (a fresh sample: the estimate does not reuse the episodes
    that chose the proposal, so it is unbiased whatever they were). ``spread`` widens the
    final proposal's standard deviations, so it also covers the tails of a failure region that
    the elite's moments describe too narrowly (a curved band)."""
    if budget < 100:
        raise ValueError(f"budget must be >= 100 episodes, got {budget}")
    if n_stage is None:
        n_stage = max(200, min(2000, int(stage_fraction * budget / 15)))
    stages = max(1, min(max_stages, int(stage_fraction * budget) // n_stage))
    ce = cross_entropy(space, sim, threshold, rng, n_stage=n_stage, rho=rho,
                       max_stages=stages, defensive=defensive)
    n_final = budget - ce.samples.stage.shape[0]
    if spread != 1.0:
        ce.proposal.sigma = ce.proposal.sigma * spread
    final = draw(space, ce.proposal, sim, rng, n_final, -1)
    return ImportanceRun(ce, final, Estimate.of(final), threshold)
