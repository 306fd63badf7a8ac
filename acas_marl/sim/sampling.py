"""Many encounters at once: :meth:`Scenario.sample_encounter` for a bank of reset seeds, compiled.

:func:`sample_encounters` returns, for each seed ``s``, exactly the initial state
``scenario.sample_encounter(gymnasium.utils.seeding.np_random(s)[0])`` (what
``AcasParallelEnv.reset(seed=s)`` flies), about fifty times faster: the seeds' NumPy streams come
from :mod:`acas_marl.sim.rng` and the start specification of the scenario is compiled into arrays
that one numba kernel interprets with the same draws, in the same order, with the same
arithmetic (the C library's trigonometry, as Python's ``math`` uses). tests/test_sampling.py
checks equality, bit for bit, on every shipped scenario.

A scenario using anything the kernel does not know (a start kind added later, a goal-relative
heading without a goal, a relative start that cannot be placed) is sampled seed by seed with
:meth:`Scenario.sample_encounter`, which is the specification and raises its errors.

:meth:`Scenario.sample_encounter` is the one place the draw order is defined; a change there
must be mirrored in :func:`_compile` and :func:`_sample_kernel` (the equality test fails until
it is).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from acas_marl.sim import rng as _rng
from acas_marl.sim.physics import norm
from acas_marl.sim.scenario import RelativeStart, Scenario, StartChoice, StartState, Uniform

__all__ = ["compiled", "sample_encounters"]

Arr = np.ndarray

# value slots of one start option: x, y, psi (StartState) or t_cpa, d_cpa, approach (relative)
_KIND_STATE = 0
_KIND_RELATIVE = 1


def _value(v: float | Uniform) -> tuple[float, float, float]:
    """(is_uniform, low, high) of a fixed value or a :class:`Uniform`."""
    if isinstance(v, Uniform):
        return 1.0, float(v.low), float(v.high)
    return 0.0, float(v), float(v)


class _Program:
    """The start specification of a scenario as arrays (see :func:`_sample_kernel`)."""

    def __init__(self, sc: Scenario) -> None:
        if sc.encounter_columns != 3:  # a traffic count or a drawn speed: the specification
            raise _UnsupportedError
        for ac in sc.aircraft:  # drawn values the kernel does not know (e.g. a speed range)
            if not all(isinstance(getattr(ac, f), float | int) for f in ("speed", "r_collision")):
                raise _UnsupportedError
        N = len(sc.aircraft)
        starts = [ac.start.options if isinstance(ac.start, StartChoice) else (ac.start,)
                  for ac in sc.aircraft]
        K = max(len(s) for s in starts)
        self.n_opt = np.zeros(N, np.int64)  # 0: no choice is drawn
        self.weighted = np.zeros(N, np.bool_)
        self.cdf = np.ones((N, K))
        self.kind = np.zeros((N, K), np.int64)
        self.vals = np.zeros((N, K, 3, 3))
        self.rel_goal = np.zeros((N, K), np.bool_)
        self.ref = np.zeros((N, K), np.int64)
        self.goal = np.zeros((N, 2))
        self.speed = np.array([ac.speed_max for ac in sc.aircraft])  # fixed: checked above
        self.r_col = np.array([float(ac.r_collision) for ac in sc.aircraft])
        for i, ac in enumerate(sc.aircraft):
            if ac.goal is not None:
                self.goal[i] = (ac.goal.x, ac.goal.y)
            if isinstance(ac.start, StartChoice):
                self.n_opt[i] = len(ac.start.options)
                if ac.start.weights is not None:
                    self.weighted[i] = True
                    w = np.asarray(ac.start.weights, dtype=float)
                    p = w / w.sum()
                    cdf = p.cumsum()  # as Generator.choice(n, p=p) builds it
                    cdf /= cdf[-1]
                    self.cdf[i, : len(cdf)] = cdf
            for o, opt in enumerate(starts[i]):
                if isinstance(opt, StartState):
                    if opt.psi_relative_to_goal and ac.goal is None:
                        raise _UnsupportedError
                    self.kind[i, o] = _KIND_STATE
                    self.rel_goal[i, o] = opt.psi_relative_to_goal
                    slots = (opt.x, opt.y, opt.psi)
                elif isinstance(opt, RelativeStart):
                    j = sc.index(opt.reference)
                    if j >= i:
                        raise _UnsupportedError
                    self.kind[i, o] = _KIND_RELATIVE
                    self.ref[i, o] = j
                    slots = (opt.t_cpa, opt.d_cpa, opt.approach_angle)
                else:
                    raise _UnsupportedError
                for s, v in enumerate(slots):
                    if not isinstance(v, Uniform | float | int):
                        raise _UnsupportedError
                    self.vals[i, o, s] = _value(v)
        self.width = float(sc.airspace.width)
        self.height = float(sc.airspace.height)
        self.tries = int(RelativeStart.MAX_TRIES)


class _UnsupportedError(Exception):
    """The scenario's starts use something the compiled sampler does not know."""


@numba.njit(cache=True, inline="always")
def _draw(st: np.ndarray, v: np.ndarray) -> float:
    if v[0] != 0.0:
        return _rng.uniform(st, v[1], v[2])
    return v[1]


@numba.njit(cache=True)
def _sample_kernel(states: Arr, n_opt: Arr, weighted: Arr, cdf: Arr, kind: Arr, vals: Arr,
                   rel_goal: Arr, ref: Arr, goal: Arr, speed: Arr, r_col: Arr, width: float,
                   height: float, tries: int, out: Arr, fail: Arr) -> None:
    """Encounter e's starts into out[e] from states[e], as Scenario.sample_encounter draws them
    (aircraft in order: the choice, then the start's values; relative starts redrawn until
    placed); fail[e] = 1 where a relative start found no place in ``tries`` draws."""
    n, N = out.shape[0], out.shape[1]
    for e in range(n):
        st = states[e]
        for i in range(N):
            o = np.int64(0)
            if n_opt[i] > 0:
                if weighted[i]:
                    u = _rng.next_double(st)
                    for q in range(n_opt[i]):  # searchsorted(cdf, u, side="right")
                        if cdf[i, q] <= u:
                            o = np.int64(q + 1)
                else:
                    o = _rng.integers(st, n_opt[i])
            v = vals[i, o]
            if kind[i, o] == 0:
                x = _draw(st, v[0])
                y = _draw(st, v[1])
                psi = _draw(st, v[2])
                if rel_goal[i, o]:
                    psi += math.degrees(math.atan2(goal[i, 1] - y, goal[i, 0] - x))
                out[e, i, 0] = x
                out[e, i, 1] = y
                out[e, i, 2] = psi % 360.0
                continue
            j = ref[i, o]
            xr, yr, psir = out[e, j, 0], out[e, j, 1], out[e, j, 2]
            vr = speed[j]
            vrx = vr * math.cos(math.radians(psir))
            vry = vr * math.sin(math.radians(psir))
            placed = False
            for _ in range(tries):
                t_cpa = _draw(st, v[0])
                d_cpa = _draw(st, v[1])
                psi = (psir + _draw(st, v[2])) % 360.0
                vx = speed[i] * math.cos(math.radians(psi))
                vy = speed[i] * math.sin(math.radians(psi))
                ux, uy = vrx - vx, vry - vy
                v_rel = norm(ux, uy)
                if v_rel < 1e-9:
                    continue
                ux, uy = ux / v_rel, uy / v_rel
                x = xr + d_cpa * -uy + (vrx - vx) * t_cpa
                y = yr + d_cpa * ux + (vry - vy) * t_cpa
                if not (0.0 <= x <= width and 0.0 <= y <= height):
                    continue
                clear = True
                for k in range(i):
                    if norm(x - out[e, k, 0], y - out[e, k, 1]) < r_col[i] + r_col[k]:
                        clear = False
                        break
                if not clear:
                    continue
                out[e, i, 0] = x
                out[e, i, 1] = y
                out[e, i, 2] = psi
                placed = True
                break
            if not placed:
                fail[e] = 1
                break


def compiled(scenario: Scenario) -> bool:
    """Whether :func:`sample_encounters` uses the compiled kernel for ``scenario``."""
    try:
        _Program(scenario)
    except _UnsupportedError:
        return False
    return True


def sample_encounters(scenario: Scenario, seeds: np.ndarray | Sequence[int]) -> np.ndarray:
    """Initial states of the encounters reset with ``seeds``: shape (len(seeds), N, C), C the
    scenario's ``encounter_columns`` (3, or 5 where a speed is drawn or the traffic count
    varies: those scenarios are drawn by the specification, one seed at a time).

    Row k equals ``scenario.sample_encounter(gymnasium.utils.seeding.np_random(seeds[k])[0])``.

    Raises:
        ValueError: as :meth:`Scenario.sample_encounter` (a relative start that cannot be
            placed, a goal-relative heading without a goal), or a negative seed.
    """
    seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
    N = len(scenario.aircraft)
    out = np.empty((seeds.shape[0], N, scenario.encounter_columns))
    try:
        prog = _Program(scenario)
    except _UnsupportedError:
        return _per_seed(scenario, seeds, out)
    states = _rng.seed_states(seeds)
    fail = np.zeros(seeds.shape[0], np.int8)
    _sample_kernel(states, prog.n_opt, prog.weighted, prog.cdf, prog.kind, prog.vals,
                   prog.rel_goal, prog.ref, prog.goal, prog.speed, prog.r_col, prog.width,
                   prog.height, prog.tries, out, fail)
    if fail.any():  # the specification raises the error, with its message
        k = int(np.flatnonzero(fail)[0])
        _per_seed(scenario, seeds[k : k + 1], out[k : k + 1])
    return out


def _per_seed(scenario: Scenario, seeds: np.ndarray, out: np.ndarray) -> np.ndarray:
    from gymnasium.utils import seeding

    for k, s in enumerate(seeds.tolist()):
        out[k] = scenario.sample_encounter(seeding.np_random(int(s))[0])
    return out
