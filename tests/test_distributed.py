"""``acas-marl evaluate --ray``: the seed range in Ray tasks gives the local run's results."""

from __future__ import annotations

import itertools
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from acas_marl.cli import main
from acas_marl.errors import UserError
from acas_marl.evaluation import distributed
from acas_marl.evaluation.distributed import ControllerRecipe, merge, shards
from acas_marl.evaluation.engine import run_batched
from acas_marl.evaluation.summary import summarize
from acas_marl.seeding import eval_seeds
from acas_marl.sim.scenario_io import resolve_scenario

#: Summary entries that are timings or say how the run was spread, not what it found.
TIMING_KEYS = {"wall_s", "episodes_per_s", "ray", "workers"}


def _strip(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items() if k not in TIMING_KEYS}
    if isinstance(d, list):
        return [_strip(x) for x in d]
    return d


def test_shards_cover_the_range_once_and_record_the_first_episodes() -> None:
    plan = shards(1003, 8, record=300)
    assert plan[0].lo == 0 and plan[-1].hi == 1003
    assert all(a.hi == b.lo for a, b in itertools.pairwise(plan))
    assert all(s.hi > s.lo for s in plan)
    assert sum(s.record for s in plan) == 300
    assert shards(3, 8, record=10)[-1].hi == 3 and len(shards(3, 8, record=10)) == 3
    with pytest.raises(ValueError, match="n >= 1"):
        shards(0, 2, 0)


def test_merged_shards_are_the_whole_run() -> None:
    """The merge logic without Ray: shards flown one by one, merged, equal the one run."""
    sc = resolve_scenario("paper", {})
    seeds = eval_seeds(3, 900)
    recipe = ControllerRecipe("scripted", name="mvp")
    whole = run_batched(sc, seeds, recipe.build(sc), batch=128, record=50, record_stride=5)
    parts = [distributed.fly_shard(sc, seeds[s.lo:s.hi], recipe, 128, s.record, 5)
             for s in shards(900, 7, record=50)]
    merged = merge(sc, seeds, parts, 5, wall_s=1.0)
    for name in ("outcome", "steps", "acc"):
        np.testing.assert_array_equal(getattr(merged, name), getattr(whole, name))
    np.testing.assert_array_equal(merged.trajectories, whole.trajectories)
    assert _strip(summarize(merged)) == _strip(summarize(whole))


def test_missing_ray_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(UserError, match=r"acas_marl\[ray\]"):
        distributed.import_ray()


# --- on a local Ray instance (slow: Ray starts in ~15 s, each worker compiles the core) ------
@pytest.fixture(scope="module")
def ray_local() -> Any:
    pytest.importorskip("ray", reason="needs acas_marl[ray]")
    with distributed.connected(distributed.LOCAL, 2) as ray:
        yield ray


def _evaluate(out: Path, *extra: str) -> dict[str, Any]:
    assert main(["evaluate", "--no-progress", "--out", str(out), *extra]) == 0
    return json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_ray_summary_is_the_local_one_on_20000_encounters(ray_local: Any, tmp_path: Path) -> None:
    args = ("--policy", "baseline", "--episodes", "20000", "--seed", "4", "--batch", "4096")
    local = _evaluate(tmp_path / "local", *args)
    on_ray = _evaluate(tmp_path / "ray", *args, "--ray", "local", "--workers", "2")
    # 4 shards: 8 (4 per worker) would hold less than one 4096 batch each (the scripted
    # runs' default batch, 2048, would give 8)
    assert on_ray["ray"]["shards"] == 4 and len(on_ray["ray"]["worker_pids"]) == 2
    assert on_ray["workers"] == 2
    assert local["policy"]["nmac"] > 100  # the baseline collides often: counts are compared
    assert _strip(on_ray) == _strip(local)
    assert on_ray["policy"]["worst"] == local["policy"]["worst"]
    for f in ("episodes.csv",):
        assert (tmp_path / "ray" / f).read_bytes() == (tmp_path / "local" / f).read_bytes()


@pytest.mark.slow
def test_ray_summary_of_a_learned_policy(ray_local: Any, tmp_path: Path) -> None:
    """The pretrained zip travels to the workers as bytes and loads there the same way; the
    network runs on full batches in every shard (each holds at least one), so its float32
    actions, and everything after them, are the local run's."""
    args = ("--policy", "pretrained", "--episodes", "3000", "--batch", "512")
    local = _evaluate(tmp_path / "local", *args)
    on_ray = _evaluate(tmp_path / "ray", *args, "--ray", "local", "--workers", "2")
    assert on_ray["ray"]["shards"] == 5
    assert _strip(on_ray) == _strip(local)


def crash_once(marker: str, *args: Any) -> dict[str, Any]:
    """A shard task whose first run kills its worker process (as a lost node would)."""
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL))  # atomic: one shard crashes, once
    except FileExistsError:
        return distributed.fly_shard(*args)
    os._exit(1)


@pytest.mark.slow
def test_a_failed_shard_is_retried(ray_local: Any, tmp_path: Path) -> None:
    ray_local.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    sc = resolve_scenario("paper", {})
    seeds = eval_seeds(0, 400)
    recipe = ControllerRecipe("baseline")
    marker = str(tmp_path / "marker")

    def task(*args: Any) -> dict[str, Any]:
        return crash_once(marker, *args)

    res = distributed.run_sharded(sc, seeds, recipe, workers=2, batch=64, task=task)
    assert res.extra["retried"] == 1
    whole = run_batched(sc, seeds, recipe.build(sc), batch=64)
    np.testing.assert_array_equal(res.outcome, whole.outcome)
    np.testing.assert_array_equal(res.acc, whole.acc)

    def always(*args: Any) -> dict[str, Any]:
        raise RuntimeError("broken shard")

    with pytest.raises(UserError, match="failed 2 times"):
        distributed.run_sharded(sc, seeds[:50], recipe, workers=1, retries=1, task=always)
