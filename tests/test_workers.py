"""Evaluation split across forked workers gives run_batched's results (evaluation.workers)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest

import acas_marl
from acas_marl.evaluation.engine import (
    baseline_controllers,
    encounters,
    in_order,
    policy_controllers,
    run_batched,
    scripted_controllers,
)
from acas_marl.evaluation.workers import (
    _can_fork,
    _forked,
    _shards,
    _shared,
    _shared_blocks,
    run_parallel,
)
from acas_marl.sim.scenario_io import resolve_scenario

pytestmark = pytest.mark.skipif(not _can_fork(), reason="workers fork on Linux only")


def _same(a: object, b: object) -> None:
    for field in ("outcome", "steps", "acc"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    ta, tb = a.trajectories, b.trajectories  # type: ignore[attr-defined]
    assert (ta is None) == (tb is None)
    if ta is not None:
        np.testing.assert_array_equal(ta, tb)  # NaN == NaN here


def test_shards_cover_the_seeds_in_order() -> None:
    assert _shards(10, 3) == [(0, 3), (3, 7), (7, 10)]
    assert _shards(2, 4) == [(0, 1), (1, 2)]


def test_blocks_in_order_cover_the_episodes_once() -> None:
    take = in_order(10, 4)
    assert [take(), take(), take(), take()] == [(0, 4), (4, 8), (8, 10), None]


def test_shared_blocks_go_to_exactly_one_worker_each() -> None:
    n, size = 1000, 7
    owner = _shared((n,), np.int64, -1)
    take = _shared_blocks(n, size)

    def work(k: int, lo: int, hi: int) -> None:
        while (block := take()) is not None:
            assert (owner[block[0] : block[1]] == -1).all()
            owner[block[0] : block[1]] = k

    _forked(work, [(0, n)] * 3, "blocks")
    assert (owner >= 0).all()  # every episode handed out, none twice (asserted above)
    assert take() is None  # and the counter is spent for this process too


@pytest.mark.parametrize("policy", [
    pytest.param("baseline", marks=pytest.mark.slow),
    pytest.param("mvp", marks=pytest.mark.slow),
    "pretrained",
])
def test_two_workers_give_the_one_process_results(policy: str) -> None:
    sc = resolve_scenario("random_encounters" if policy == "mvp" else "paper")
    ctrls: Mapping[int, object]
    if policy == "baseline":
        ctrls = baseline_controllers(sc)
    elif policy == "mvp":
        ctrls = scripted_controllers(sc, "mvp")
    else:
        from acas_marl import pretrained
        from acas_marl.evaluation.controllers import load_policy
        from acas_marl.run_record import resolve_policy

        sc = resolve_policy("pretrained").scenario
        assert sc is not None
        ctrls = policy_controllers(sc, load_policy(pretrained.path("paper"), sc))
    seeds = np.arange(10**9, 10**9 + 700)
    init = encounters(sc, seeds)
    one = run_batched(sc, seeds, ctrls, batch=128, record=500, record_stride=3,  # type: ignore[arg-type]
                      initial_states=init)
    seen: list[int] = []
    two = run_parallel(sc, seeds, ctrls, workers=2, batch=128, record=500,  # type: ignore[arg-type]
                       record_stride=3, progress=seen.append, initial_states=init)
    _same(one, two)
    assert sum(seen) == len(seeds)
    # without the drawn encounters: the workers' own draw is the same
    _same(one, run_parallel(sc, seeds, ctrls, workers=2, batch=128, record=500,  # type: ignore[arg-type]
                            record_stride=3))


class _Broken:
    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        raise ZeroDivisionError("no actions here")


def test_a_failing_worker_raises_with_its_error() -> None:
    sc = acas_marl.paper()
    with pytest.raises(RuntimeError, match="ZeroDivisionError: no actions here"):
        run_parallel(sc, np.arange(600), {0: _Broken()}, workers=2, batch=100)


def test_small_runs_and_one_worker_stay_in_process() -> None:
    sc = acas_marl.paper()
    ctrls = baseline_controllers(sc)
    seeds = np.arange(50)
    _same(run_batched(sc, seeds, ctrls, batch=64), run_parallel(sc, seeds, ctrls, batch=64))
    with pytest.raises(ValueError, match="workers must be >= 1"):
        run_parallel(sc, seeds, ctrls, workers=0)


@pytest.mark.parametrize("name", ["paper", "random_encounters", "two_intruders"])
def test_encounters_drawn_by_two_workers_are_the_one_process_draw(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from acas_marl.evaluation import workers

    monkeypatch.setattr(workers, "MIN_DRAW_SHARD", 100)  # fork for a small draw
    sc = resolve_scenario(name)
    seeds = np.arange(10**9, 10**9 + 1001)
    np.testing.assert_array_equal(workers.encounters_parallel(sc, seeds, 2),
                                  encounters(sc, seeds))
    np.testing.assert_array_equal(workers.encounters_parallel(sc, seeds[:150], 2),
                                  encounters(sc, seeds[:150]))  # one shard: in process
    with pytest.raises(ValueError, match="workers must be >= 1"):
        workers.encounters_parallel(sc, seeds, 0)
