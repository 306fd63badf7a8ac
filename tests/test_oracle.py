"""The avoidability oracle (acas_marl.evaluation.oracle) against a brute force written again
here, and P(NMAC | avoidable)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from acas_marl.errors import UserError
from acas_marl.evaluation import run_batched
from acas_marl.evaluation.engine import EpisodeResults, encounters
from acas_marl.evaluation.oracle import (
    ManoeuvreGrid,
    avoidable,
    check_oracle_scenario,
    conditional_nmac,
    format_oracle,
)
from acas_marl.seeding import eval_seeds
from acas_marl.sim.core import ACTIVE, COLLISION, GOAL, Core
from acas_marl.sim.policies import policy_class, scenario_policies
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import resolve_scenario

#: The first 2,000 encounters of random_encounters (seed 0) hold 8 that the oracle calls
#: unavoidable; these are their indices (checked below).
UNAVOIDABLE = [554, 626, 846, 881, 997, 1100, 1423, 1618]


def _brute_force(sc: Scenario, init: np.ndarray, turn_step: float, hold_step: float,
                 chunk: int = 64) -> np.ndarray:
    """Every turn-hold-return manoeuvre on a finer grid (full-rate turn for k turn_step s up
    to 3.2 s, hold for k hold_step s up to 6 s, either side, or none), until one reaches the
    goal without NMAC: written without the oracle's code, numpy only, through the core."""
    turns = np.arange(1, round(3.2 / turn_step) + 1) * turn_step
    holds = np.arange(0, round(6.0 / hold_step) + 1) * hold_step
    cand = np.array([(0.0, 0.0, 0.0)] + [(s, a, b) for a in turns for b in holds
                                         for s in (1.0, -1.0)])
    ok = np.zeros(init.shape[0], dtype=bool)
    own = sc.aircraft[0]
    for lo in range(0, cand.shape[0], chunk):
        todo = np.flatnonzero(~ok)
        if todo.size == 0:
            break
        c = cand[lo : lo + chunk]
        e = np.repeat(todo, c.shape[0])
        s, t1, t2 = (np.tile(c[:, k], todo.size) for k in range(3))
        core = Core(sc, e.size)
        core.reset(init[e])
        others = {sc.index(n): p for n, p in scenario_policies(sc).items()}
        infos = {i: core.policy_input(i) for i in range(len(sc.aircraft))}
        act = np.zeros((e.size, len(sc.aircraft)))
        while np.any(core.status == ACTIVE):
            t = infos[0]["t"]
            err = np.radians((infos[0]["phi_goal"] - infos[0]["psi"] + 180.0) % 360.0 - 180.0)
            back = np.clip(own.speed * err / sc.dt / own.a_lat_max, -1.0, 1.0)
            act[:, 0] = np.where(t < t1 - 1e-9, s, np.where(t < t1 + t2 - 1e-9, 0.0, back))
            for i, p in others.items():
                act[:, i] = p.act(core.obs[:, i], infos[i])
            core.step(act)
        good = (core.status[:, 0] == GOAL) & ~np.any(core.status == COLLISION, axis=1)
        ok[np.unique(e[good])] = True
    return ok


def _pool(n_avoidable: int) -> tuple[Scenario, np.ndarray, np.ndarray]:
    sc = resolve_scenario("random_encounters")
    seeds = eval_seeds(0, 2000)
    idx = np.array(sorted([*UNAVOIDABLE, *range(n_avoidable)]))
    return sc, seeds[idx], encounters(sc, seeds[idx])


def test_oracle_agrees_with_brute_force_fast() -> None:
    sc, _, init = _pool(32)
    oracle = avoidable(sc, init)
    brute = _brute_force(sc, init, 0.1, 0.5)
    np.testing.assert_array_equal(oracle.avoidable, brute)
    assert oracle.n_unavoidable == len(UNAVOIDABLE)
    # a manoeuvre found replays: flying it again ends at the goal without NMAC
    k = int(np.flatnonzero(oracle.manoeuvre > 0)[0])
    one = avoidable(sc, init[k : k + 1], exhaustive=True)
    assert one.avoidable[0]


@pytest.mark.slow
def test_oracle_agrees_with_brute_force_on_200_encounters() -> None:
    """200 encounters of random_encounters, the 8 unavoidable ones of the first 2,000 among
    them; the brute force's grid is twice as fine in turn time and 0.25 s in hold time."""
    sc, _, init = _pool(192)
    oracle = avoidable(sc, init)
    brute = _brute_force(sc, init, 0.05, 0.25)
    np.testing.assert_array_equal(oracle.avoidable, brute)
    assert oracle.n_unavoidable == len(UNAVOIDABLE)


@pytest.mark.slow  # ~5 s: the oracle on 2,000 encounters
def test_unavoidable_list_is_the_oracles() -> None:
    sc = resolve_scenario("random_encounters")
    init = encounters(sc, eval_seeds(0, 2000))
    res = avoidable(sc, init)
    assert np.flatnonzero(~res.avoidable).tolist() == UNAVOIDABLE
    assert res.candidates.shape[0] == len(ManoeuvreGrid().candidates())
    assert res.candidates[0].tolist() == [0.0, 0.0, 0.0]
    # an unavoidable encounter defeats even flying straight, by NMAC
    k = UNAVOIDABLE[0]
    straight = run_batched(sc, [0], {0: policy_class("straight")()},
                           initial_states=init[k : k + 1])
    assert straight.nmac[0]


def test_conditional_nmac_and_report() -> None:
    sc = resolve_scenario("head_on")
    n = 6
    outcome = np.full((n, 2), GOAL, dtype=np.int8)
    outcome[[1, 4], :] = COLLISION
    r = EpisodeResults(sc, np.arange(n), outcome, np.zeros(n, np.int64), np.zeros((n, 2, 7)))
    mask = np.array([True, True, True, True, False, True])
    c = conditional_nmac(r, mask)
    assert c["avoidable"] == 5 and c["unavoidable"] == 1
    assert c["nmac_avoidable"] == 1 and c["nmac_unavoidable"] == 1
    assert c["p_nmac_avoidable"] == pytest.approx(0.2)
    assert c["ci"][0] < 0.2 < c["ci"][1]
    text = format_oracle({"policy": c, "baseline": c}, ("policy", "baseline"))
    assert "1 of 6 encounters unavoidable" in text and "20.00 % (1/5)" in text
    with pytest.raises(ValueError, match="shape"):
        conditional_nmac(r, mask[:3])


def test_oracle_refuses_what_it_cannot_judge() -> None:
    with pytest.raises(UserError, match="scripted"):
        check_oracle_scenario(resolve_scenario("cooperative_pair"), 0)
    sc = resolve_scenario("paper")
    no_goal = dataclasses.replace(sc.aircraft[0], goal=None, start=dataclasses.replace(
        sc.aircraft[0].start, psi_relative_to_goal=False))
    with pytest.raises(UserError, match="no goal"):
        check_oracle_scenario(dataclasses.replace(sc, aircraft=(no_goal, sc.aircraft[1])), 0)
