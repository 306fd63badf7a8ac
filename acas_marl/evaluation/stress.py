"""Stress testing: search the encounter parameters for the most likely NMAC encounters.

:func:`find_failures` spends a budget of episodes on the cross-entropy search of
:mod:`acas_marl.evaluation.rare_events` (the proposal adapted towards NMAC), then keeps drawing
from the adapted proposal; every NMAC found is ranked by its nominal log density (the most
likely first; in a scenario of uniform draws all encounters of one choice are equally likely,
and ties go to the deepest intrusion, the smallest minimum separation, which also replays with
the most margin). The parameters searched are the scenario's start draws and, for traffic that
flies a ``turns`` manoeuvre, its turn rates. :func:`replay_scenario` turns a failure into a
scenario with fixed start states (and fixed turn rates), which ``acas-marl render --scenario
FILE`` replays.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from acas_marl.evaluation.rare_events import (
    EncounterSpace,
    Sample,
    Simulator,
    cross_entropy,
    draw,
)
from acas_marl.sim.scenario import Scenario, StartState


@dataclass
class Failure:
    """One NMAC encounter found by the search."""

    u: np.ndarray
    k: np.ndarray
    init: np.ndarray
    log_p: float
    min_d_sep: float
    stage: int

    def to_dict(self, space: EncounterSpace) -> dict[str, Any]:
        sc = space.scenario
        return {
            "log_nominal_density": self.log_p,
            "min_d_sep": self.min_d_sep,
            "stage": self.stage,
            "coordinates": {c.label: float(self.u[j]) for j, c in enumerate(space.coords)
                            if space.used(self.k[None])[0, j]}
            | {c.label: int(self.k[j]) for j, c in enumerate(space.choices)},
            "initial_states": {ac.name: {"x": float(self.init[i, 0]), "y": float(self.init[i, 1]),
                                         "psi": float(self.init[i, 2])}
                               | ({} if ac.turns is None else {"turn_rates": [
                                   float(r) for r in self.init[i, 5 : 5 + ac.turns.segments(
                                       sc.t_episode)]]})
                               for i, ac in enumerate(sc.aircraft)},
        }


@dataclass
class StressResult:
    """The search: failures (most likely first), the episodes flown and the CE stages."""

    failures: list[Failure]
    samples: Sample
    history: list[dict[str, Any]]
    reached: bool


def find_failures(space: EncounterSpace, sim: Simulator, threshold: float, budget: int,
                  rng: np.random.Generator, top: int = 5, n_stage: int | None = None,
                  rho: float = 0.1, min_distance: float = 0.01) -> StressResult:
    """Up to ``top`` distinct NMAC encounters from ``budget`` episodes, most likely first.

    Two failures are distinct when their used continuous coordinates differ by more than
    ``min_distance`` (in [0, 1] units, max norm) or their choices differ.
    """
    if budget < 100:
        raise ValueError(f"budget must be >= 100 episodes, got {budget}")
    n_stage = n_stage or max(100, min(5000, budget // 10))
    stages = max(1, budget // n_stage)
    ce = cross_entropy(space, sim, threshold, rng, n_stage=n_stage, rho=rho,
                       max_stages=stages, defensive=0.05)
    parts = [ce.samples]
    left = budget - ce.samples.stage.shape[0]
    if left > 0 and ce.reached:
        parts.append(draw(space, ce.proposal, sim, rng, left, -1))
    samples = Sample.concat(parts)
    fail = np.flatnonzero(samples.nmac)
    order = fail[np.lexsort((samples.score[fail], -samples.log_p[fail]))]
    chosen: list[Failure] = []
    used = space.used(samples.k)
    for e in order:
        if len(chosen) >= top:
            break
        distinct = True
        for f in chosen:
            if np.any(f.k != samples.k[e]):
                continue
            m = used[e]
            if not m.any() or np.max(np.abs(f.u[m] - samples.u[e, m])) <= min_distance:
                distinct = False
                break
        if distinct:
            chosen.append(Failure(samples.u[e].copy(), samples.k[e].copy(),
                                  samples.init[e].copy(), float(samples.log_p[e]),
                                  float(samples.score[e]), int(samples.stage[e])))
    return StressResult(chosen, samples, ce.history, ce.reached)


def replay_scenario(scenario: Scenario, init: np.ndarray, name: str,
                    description: str = "") -> Scenario:
    """``scenario`` with every aircraft starting at ``init`` (N, C) exactly: fixed x, y, psi
    (absolute headings), and a manoeuvre's turn rates fixed (``turns.rates``, columns 5 on),
    so every seed replays the same encounter."""
    aircraft = tuple(
        replace(ac, start=StartState(x=float(init[i, 0]), y=float(init[i, 1]),
                                     psi=float(init[i, 2])),
                turns=None if ac.turns is None else replace(
                    ac.turns, rates=tuple(float(r) for r in init[i, 5 : 5 + ac.turns.segments(
                        scenario.t_episode)])))
        for i, ac in enumerate(scenario.aircraft)
    )
    return replace(scenario, name=name, aircraft=aircraft,
                   description=description or f"an NMAC encounter of {scenario.name!r}")
