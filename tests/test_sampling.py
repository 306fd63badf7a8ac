"""The compiled encounter sampler draws exactly what ``reset(seed=s)`` draws (acas_marl.sim.rng,
acas_marl.sim.sampling)."""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest
from gymnasium.utils import seeding

from acas_marl.sim import rng as R  # noqa: N812
from acas_marl.sim import sampling
from acas_marl.sim.scenario import RelativeStart, StartChoice, Uniform
from acas_marl.sim.scenario_io import list_scenarios, resolve_scenario

EDGE_SEEDS = [0, 1, 2, 12345, 2**32 - 1, 2**32, 2**40 + 7, 2**63 - 1]


def _numpy_generator(seed: int) -> np.random.Generator:
    return seeding.np_random(int(seed))[0]


@pytest.mark.parametrize("seed", EDGE_SEEDS)
def test_seed_states_are_numpys(seed: int) -> None:
    row = R.seed_states(np.array([seed]))[0]
    want = np.random.PCG64(np.random.SeedSequence(seed)).state
    assert (int(row[0]) << 64 | int(row[1])) == want["state"]["state"]
    assert (int(row[2]) << 64 | int(row[3])) == want["state"]["inc"]
    assert row[4] == want["has_uint32"] and row[5] == want["uinteger"]


@numba.njit(cache=True)
def _mixed_draws(states: np.ndarray, n: int, reps: int) -> np.ndarray:
    out = np.empty((states.shape[0], 3 * reps))
    for k in range(states.shape[0]):
        for j in range(reps):
            out[k, 3 * j] = R.integers(states[k], n)
            out[k, 3 * j + 1] = R.uniform(states[k], -3.0, 7.5)
            out[k, 3 * j + 2] = R.next_double(states[k])
    return out


@pytest.mark.parametrize("n", [1, 2, 3, 7, 1000, 2**31 + 5, 2**32])
def test_draws_are_numpys(n: int) -> None:
    seeds = np.random.default_rng(n).integers(0, 2**62, 300)
    got = _mixed_draws(R.seed_states(seeds), n, 3)
    want = []
    for s in seeds:
        g = _numpy_generator(int(s))
        want.append([v for _ in range(3)
                     for v in (g.integers(n), g.uniform(-3.0, 7.5), g.random())])
    np.testing.assert_array_equal(got, np.array(want, dtype=float))


def test_negative_seed_is_refused() -> None:
    with pytest.raises(ValueError, match="non-negative"):
        R.seed_states(np.array([3, -1]))


@pytest.mark.parametrize("name", list_scenarios())
def test_every_shipped_scenario_is_compiled_and_exact(name: str) -> None:
    sc = resolve_scenario(name)
    # a traffic count or a drawn speed (general_train) is drawn by the specification itself
    assert sampling.compiled(sc) == (sc.encounter_columns == 3)
    seeds = np.concatenate([EDGE_SEEDS, np.random.default_rng(0).integers(0, 2**40, 1000)])
    got = sampling.sample_encounters(sc, seeds)
    for k, s in enumerate(seeds.tolist()):
        np.testing.assert_array_equal(got[k], sc.sample_encounter(_numpy_generator(s)),
                                      err_msg=f"{name}, seed {s}")


def test_weighted_choice_is_exact() -> None:
    sc = resolve_scenario("paper")
    traffic = sc.aircraft[1]
    assert isinstance(traffic.start, StartChoice)
    start = dataclasses.replace(traffic.start, weights=(0.2, 0.7))
    sc = dataclasses.replace(sc, aircraft=(sc.aircraft[0],
                                           dataclasses.replace(traffic, start=start)))
    seeds = np.arange(2000)
    got = sampling.sample_encounters(sc, seeds)
    want = np.array([sc.sample_encounter(_numpy_generator(s)) for s in seeds])
    np.testing.assert_array_equal(got, want)
    # the weights are used: about 22 % North-East (y = 190.4)
    assert 0.17 < float(np.mean(got[:, 1, 1] > 100.0)) < 0.27


def test_a_start_that_cannot_be_placed_raises_the_specifications_error() -> None:
    sc = resolve_scenario("random_encounters")
    intruder = sc.aircraft[1]
    assert isinstance(intruder.start, RelativeStart)
    far = dataclasses.replace(intruder.start, t_cpa=Uniform(500.0, 600.0))  # always outside
    sc = dataclasses.replace(sc, aircraft=(sc.aircraft[0],
                                           dataclasses.replace(intruder, start=far)))
    with pytest.raises(ValueError, match="no start relative to"):
        sampling.sample_encounters(sc, np.arange(5))
