"""The avoidability oracle: could any manoeuvre within the aircraft's limits have avoided NMAC?

For an encounter whose other aircraft are scripted (so deterministic), the oracle searches a
family of *turn-hold-return* manoeuvres of the evaluated aircraft: from the start, turn at
full rate (``a_lat = +-a_lat_max``) for ``t_turn`` s, fly straight for ``t_hold`` s, then turn
back at full rate onto the goal bearing and track it (the dead-beat
:class:`acas_marl.sim.policies.FlyToGoal`); the first candidate is flying to the goal at once.
An encounter is **avoidable** when some candidate ends with the aircraft at its goal and no
NMAC anywhere in the encounter (the engine's :attr:`EpisodeResults.nmac`). Every candidate is
flown in the simulation core itself, the other aircraft by their scenario policies, so a
manoeuvre found is one the simulation really allows at the scenario's ``dt``.

The search is batched: all pending encounters times a chunk of candidates (cheapest first,
by ``t_turn + t_hold``) are stepped together in one :class:`acas_marl.sim.core.Core`, and an
encounter leaves the search at its first success (``exhaustive=True`` flies every candidate:
the brute force the tests compare with). P(NMAC | avoidable) (:func:`conditional_nmac`) is
the NMAC rate over the avoidable encounters only: what a perfect avoider would score 0 on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from acas_marl.errors import UserError
from acas_marl.evaluation.engine import EpisodeResults, primary_aircraft
from acas_marl.evaluation.report import pct
from acas_marl.evaluation.stats import clopper_pearson
from acas_marl.sim.core import ACTIVE, COLLISION, GOAL, Core
from acas_marl.sim.policies import scenario_policies
from acas_marl.sim.scenario import Scenario

#: Full-rate turn times (s) of the default search.
T_TURN = (*[round(0.1 * k, 1) for k in range(1, 21)], 2.25, 2.5, 3.0)
#: Straight-hold times (s) of the default search.
T_HOLD = (0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)


@dataclass(frozen=True)
class ManoeuvreGrid:
    """The candidate manoeuvres: each turn time x each hold time x left and right, after
    "fly to the goal at once"."""

    t_turn: tuple[float, ...] = T_TURN
    t_hold: tuple[float, ...] = T_HOLD

    @classmethod
    def uniform(cls, turn_step: float, turn_max: float, hold_step: float,
                hold_max: float) -> ManoeuvreGrid:
        """A regular grid (the brute force's)."""
        nt = round(turn_max / turn_step)
        nh = round(hold_max / hold_step)
        return cls(tuple(turn_step * k for k in range(1, nt + 1)),
                   tuple(hold_step * k for k in range(nh + 1)))

    def candidates(self) -> np.ndarray:
        """Rows (direction, t_turn, t_hold), direction +1 left / -1 right / 0 for the first
        (fly to the goal at once), cheapest first."""
        rows = [(s, a, b) for a in self.t_turn for b in self.t_hold for s in (1.0, -1.0)]
        rows.sort(key=lambda r: (r[1] + r[2], r[1]))
        return np.array([(0.0, 0.0, 0.0), *rows])


@dataclass
class OracleResult:
    """Per encounter: ``avoidable`` (bool), ``manoeuvre`` (the index in ``candidates`` of the
    first success found, -1 if none) and the ``candidates`` searched; ``rows`` counts the
    candidate encounters flown."""

    avoidable: np.ndarray
    manoeuvre: np.ndarray
    candidates: np.ndarray
    rows: int = 0

    @property
    def n_unavoidable(self) -> int:
        return int(np.count_nonzero(~self.avoidable))


@njit(cache=True, error_model="numpy")
def _schedule(
    t: np.ndarray, psi_deg: np.ndarray, phi_deg: np.ndarray, cand: np.ndarray,
    which: np.ndarray, v: float, a_max: float, dt: float, out: np.ndarray,
) -> None:
    """Actions of the turn-hold-return candidate ``cand[which[b]]`` at time ``t[b]``."""
    for b in range(t.shape[0]):
        s, t1, t2 = cand[which[b], 0], cand[which[b], 1], cand[which[b], 2]
        if t[b] < t1 - 1e-9:
            out[b] = s
        elif t[b] < t1 + t2 - 1e-9:
            out[b] = 0.0
        else:
            err = math.radians((phi_deg[b] - psi_deg[b] + 180.0) % 360.0 - 180.0)
            a = v * err / dt / a_max
            out[b] = min(1.0, max(-1.0, a))


def _fly(scenario: Scenario, init: np.ndarray, cand: np.ndarray, which: np.ndarray,
         own: int) -> np.ndarray:
    """Fly candidate ``which[k]`` from ``init[k]``; whether each row ended well."""
    core = Core(scenario, init.shape[0])
    core.reset(init)
    names = {ac.name: i for i, ac in enumerate(scenario.aircraft)}
    others = {names[n]: p for n, p in scenario_policies(scenario).items() if names[n] != own}
    infos = {i: core.policy_input(i) for i in range(len(scenario.aircraft))}
    ac = scenario.aircraft[own]
    actions = np.zeros((init.shape[0], len(scenario.aircraft)))
    act = np.empty(init.shape[0])
    info = infos[own]
    which = np.ascontiguousarray(which, dtype=np.int64)
    for _ in range(scenario.max_steps):
        if not np.any(core.status == ACTIVE):
            break
        _schedule(np.ascontiguousarray(info["t"]), np.ascontiguousarray(info["psi"]),
                  np.ascontiguousarray(info["phi_goal"]), cand, which, ac.speed_fixed,
                  ac.a_lat_max, scenario.dt, act)
        actions[:, own] = act
        for i, pol in others.items():
            actions[:, i] = pol.act(core.obs[:, i], infos[i])
        core.step(actions)
    return (core.status[:, own] == GOAL) & ~np.any(core.status == COLLISION, axis=1)


def check_oracle_scenario(scenario: Scenario, aircraft: int) -> None:
    """Refuse scenarios the oracle cannot judge: another learning aircraft (not
    deterministic), or an evaluated aircraft without a goal.

    Raises:
        UserError: what is wrong.
    """
    learners = [ac.name for i, ac in enumerate(scenario.aircraft)
                if i != aircraft and ac.control == "learn"]
    if learners:
        raise UserError(
            f"the avoidability oracle needs every other aircraft scripted (deterministic); "
            f"{learners} of scenario {scenario.name!r} learn"
        )
    if scenario.aircraft[aircraft].goal is None:
        raise UserError(f"the oracle's aircraft {scenario.aircraft[aircraft].name!r} has no goal")


def avoidable(
    scenario: Scenario,
    initial_states: np.ndarray,
    grid: ManoeuvreGrid | None = None,
    aircraft: int | None = None,
    exhaustive: bool = False,
    chunk: int = 32,
    max_rows: int = 1 << 16,
    progress: Callable[[int], None] | None = None,
) -> OracleResult:
    """Whether each encounter (``initial_states``, shape (n, N, 3), e.g.
    :func:`acas_marl.evaluation.engine.encounters`) is avoidable (module docstring).

    Args:
        scenario: the scenario, flown at its own ``dt``.
        initial_states: the encounters.
        grid: the manoeuvres searched (default :class:`ManoeuvreGrid`).
        aircraft: the evaluated aircraft (default: the primary one, the first learning aircraft
            with a goal); every other aircraft flies its scenario policy.
        exhaustive: fly every candidate of every encounter (no early stop).
        chunk: candidates tried together per pending encounter after the first.
        max_rows: the most candidate encounters in one core.
        progress: called with the number of encounters decided by each chunk.
    """
    i0 = primary_aircraft(scenario) if aircraft is None else aircraft
    check_oracle_scenario(scenario, i0)
    init = np.asarray(initial_states, dtype=np.float64)
    n = init.shape[0]
    cand = (grid or ManoeuvreGrid()).candidates()
    K = cand.shape[0]
    found = np.full(n, -1, dtype=np.int64)
    rows = 0
    start = 0
    while start < K:
        stop = K if exhaustive else (1 if start == 0 else min(K, start + chunk))
        pending = np.flatnonzero(found < 0) if not exhaustive else np.arange(n)
        if pending.size == 0:
            break
        ks = np.arange(start, stop)
        pairs_e = np.repeat(pending, ks.size)
        pairs_c = np.tile(ks, pending.size)
        before = int(np.count_nonzero(found >= 0))
        for lo in range(0, pairs_e.size, max_rows):
            e = pairs_e[lo : lo + max_rows]
            c = pairs_c[lo : lo + max_rows]
            ok = _fly(scenario, init[e], cand, c, i0)
            rows += int(e.size)
            for k, cc in zip(e[ok].tolist(), c[ok].tolist(), strict=True):
                if found[k] < 0 or cc < found[k]:
                    found[k] = cc
        if progress is not None:
            progress(int(np.count_nonzero(found >= 0)) - before)
        start = stop
    return OracleResult(found >= 0, found, cand, rows)


def conditional_nmac(results: EpisodeResults, avoidable_mask: np.ndarray,
                     confidence: float = 0.95) -> dict[str, Any]:
    """P(NMAC | avoidable) of ``results`` over the encounters ``avoidable_mask`` marks, with
    its exact (Clopper-Pearson) interval, and the count of unavoidable encounters."""
    mask = np.asarray(avoidable_mask, dtype=bool)
    if mask.shape != (results.n,):
        raise ValueError(f"avoidable_mask must have shape ({results.n},), got {mask.shape}")
    n = int(mask.sum())
    k = int(np.count_nonzero(results.nmac & mask))
    lo, hi = clopper_pearson(k, n, 1.0 - confidence) if n else (math.nan, math.nan)
    return {"avoidable": n, "unavoidable": int(results.n - n), "nmac_avoidable": k,
            "p_nmac_avoidable": k / n if n else math.nan, "ci": [lo, hi],
            "nmac_unavoidable": int(np.count_nonzero(results.nmac & ~mask))}


def format_oracle(report: Mapping[str, Mapping[str, Any]], names: Sequence[str]) -> str:
    """The lines ``acas-marl evaluate --oracle`` prints: the unavoidable count, then
    P(NMAC | avoidable) of each run in the columns of the evaluation report."""
    first = report[names[0]]
    n = first["avoidable"] + first["unavoidable"]
    lines = [f"\navoidability oracle: {first['unavoidable']} of {n} encounters unavoidable (no "
             "turn-hold-return manoeuvre reaches the goal without NMAC)"]

    def row(label: str, cell: Callable[[Mapping[str, Any]], str]) -> None:
        lines.append(f"{label:<34}" + "".join(f"{cell(report[k]):>26}" for k in names))

    row("P(NMAC | avoidable)", lambda r: f"{pct(r['nmac_avoidable'], r['avoidable'])} "
        f"({r['nmac_avoidable']}/{r['avoidable']})")
    row("  95 % Clopper-Pearson",
        lambda r: "-" if r["avoidable"] == 0 else f"[{100 * r['ci'][0]:.3g} %, "
        f"{100 * r['ci'][1]:.3g} %]")
    row("NMAC, unavoidable encounters", lambda r: str(r["nmac_unavoidable"]))
    return "\n".join(lines)
