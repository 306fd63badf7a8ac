"""VO's boundary search (acas_marl.sim.avoiders.vo) against the plain one it replaced: every
real boundary sorted by the full cost, tie term included, with ``np.argmin``. The search now
orders by the goal part alone where the tie term cannot change the order and computes the
current heading's cosine and sine only otherwise; both must pick the same heading, to the
bit, including where two boundaries are mirror images (a tie that only the term breaks)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acas_marl.evaluation import run_batched
from acas_marl.evaluation.engine import encounters, scripted_controllers
from acas_marl.seeding import eval_seeds
from acas_marl.sim.avoiders.vo import _CE, _SE, VO, _boundaries, _cost, miss, vo_target
from acas_marl.sim.scenario_io import resolve_scenario

V, T_LA, R = 40.0, 3.0, 38.4


def _reference(psi: float, phi: float, rx: np.ndarray, ry: np.ndarray, vjx: np.ndarray,
               vjy: np.ndarray, rad: np.ndarray) -> tuple[float, bool] | None:
    """The free heading of the plain search, or None where nothing is free (the grid fallback,
    unchanged, is not re-derived here)."""
    n = rx.size

    def worst(ux: float, uy: float) -> float:
        return min(miss(rx[k], ry[k], V * ux - vjx[k], V * uy - vjy[k], T_LA) - rad[k]
                   for k in range(n))

    gx, gy = math.cos(phi), math.sin(phi)
    if worst(gx, gy) >= 0.0:
        return phi, True
    hx, hy = math.cos(psi), math.sin(psi)
    cand = []
    for k in range(n):
        xs, ys, real = _boundaries(rx[k], ry[k], vjx[k], vjy[k], V, rad[k], T_LA)
        cand += [(xs[i], ys[i]) for i in range(6) if real[i]]
    cost = np.array([_cost(ux, uy, gx, gy, hx, hy) for ux, uy in cand])
    for _ in cand:
        c = int(np.argmin(cost))
        ca, sa = cand[c]
        s = 1.0 if ca * gy - sa * gx > 0.0 else -1.0
        for side in (s, -s):
            ux = ca * _CE - side * sa * _SE
            uy = sa * _CE + side * ca * _SE
            if worst(ux, uy) >= 0.0:
                return math.atan2(uy, ux), True
        cost[c] = math.inf
    return None


def _states(rng: np.random.Generator, cases: int) -> list[tuple]:
    """Random encounters of 1-3 intruders within reach, and mirror-symmetric ones: one intruder
    on the goal line, coming head-on or flying along it, where the two cone edges (and the two
    disc boundaries) are equally far from the goal."""
    out = []
    for case in range(cases):
        psi = float(rng.uniform(-0.3, 0.3))
        if case % 4 == 0:
            d = float(rng.uniform(60.0, 200.0))
            h = math.pi if case % 8 == 0 else 0.0
            vj = float(rng.choice([20.0, 40.0]))
            out.append((psi, 0.0, np.array([d]), np.array([0.0]),
                        np.array([vj * math.cos(h)]), np.array([vj * math.sin(h)]),
                        np.array([R])))
            continue
        n = 1 + case % 3
        d = rng.uniform(40.0, 200.0, n)
        b = rng.uniform(-np.pi, np.pi, n)
        h = rng.uniform(-np.pi, np.pi, n)
        vj = rng.choice([20.0, 40.0], n)
        phi = float(rng.uniform(-np.pi, np.pi))
        out.append((psi, phi, d * np.cos(b), d * np.sin(b), vj * np.cos(h), vj * np.sin(h),
                    np.full(n, R)))
    return out


def test_the_search_picks_the_heading_of_sorting_by_the_full_cost() -> None:
    rng = np.random.default_rng(12)
    compared = mirrored = 0
    for psi, phi, rx, ry, vjx, vjy, rad in _states(rng, 2000):
        target, ok = vo_target(psi, phi, V, rx, ry, vjx, vjy, rad, rx.size, T_LA)
        ref = _reference(psi, phi, rx, ry, vjx, vjy, rad)
        if ref is None:
            assert not ok
            continue
        compared += 1
        assert ok and target == ref[0], (psi, phi, rx, ry, vjx, vjy)
        if rx.size == 1 and ry[0] == 0.0 and phi == 0.0 and target != phi:
            # a mirror-image pair: the side is the current heading's (the tie term's) choice
            mirrored += 1
            assert math.copysign(1.0, target) == math.copysign(1.0, psi)
    assert compared > 1500 and mirrored > 200


@pytest.mark.parametrize("scenario", ["crossing", "two_intruders"])
def test_whole_batch_tail_and_memo_give_the_episodes_of_a_fresh_vo(scenario: str) -> None:
    """The engine passes VO its last batch whole (``whole_batch``) and VO keeps the cosines of
    the intruders' headings per slot: the episodes are those of VOs that keep nothing, one
    encounter at a time."""
    sc = resolve_scenario(scenario)
    seeds = eval_seeds(3, 24)
    init = encounters(sc, seeds)
    batched = run_batched(sc, seeds, scripted_controllers(sc, "vo"), batch=16,
                          initial_states=init)
    for e in range(0, 24, 5):
        one = run_batched(sc, seeds[e:e + 1], scripted_controllers(sc, "vo"), batch=1,
                          initial_states=init[e:e + 1])
        assert one.outcome[0].tolist() == batched.outcome[e].tolist()
        assert one.steps[0] == batched.steps[e]
        np.testing.assert_array_equal(one.acc[0], batched.acc[e])
    assert VO.whole_batch
