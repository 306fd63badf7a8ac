"""Both cores: :func:`run_batched`'s episodes shared between forked worker processes.

The simulation core and the policy's forward pass each run on one thread; on a machine with
``W`` cores, :func:`run_parallel` forks ``W`` workers (POSIX ``fork``: the compiled kernels,
the loaded policy and the drawn encounters are inherited, nothing is pickled or compiled
again). The workers take the episodes in blocks from one counter in shared memory, each as it
has room in its batch, so that a worker on a busier core flies fewer of them and both finish
together, and each writes its episodes straight into output arrays in shared memory. An
episode's result does not depend on which other encounters share its batch
(tests/test_evaluation.py), so the merged results are the ones :func:`run_batched` gives in
one process, array for array (tests/test_workers.py).

Workers are used on Linux only (``fork`` is missing on Windows and unsafe with macOS's system
frameworks); elsewhere, or where the run is too small to gain (fewer than two full batches), it
runs in this process. Seeds, progress and the merged arrays are the same either way.
"""

from __future__ import annotations

import itertools
import mmap
import multiprocessing as mp
import os
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from acas_marl.evaluation.controllers import Controller
from acas_marl.evaluation.engine import (
    BLOCK,
    BlockSource,
    EpisodeArrays,
    EpisodeResults,
    all_controllers,
    check_run_args,
    encounters,
    fly,
    run_batched,
)
from acas_marl.sim.scenario import Scenario

__all__ = ["default_workers", "encounters_parallel", "run_parallel"]


def default_workers() -> int:
    """The cores this process may use (``os.sched_getaffinity`` where it exists)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


def _can_fork() -> bool:
    return sys.platform.startswith("linux") and "fork" in mp.get_all_start_methods()


def _shared(shape: tuple[int, ...], dtype: Any, fill: float | int = 0) -> np.ndarray:
    """A zero-copy array in anonymous shared memory (inherited by forked children)."""
    n = int(np.prod(shape)) * np.dtype(dtype).itemsize
    buf = mmap.mmap(-1, max(n, 1))
    arr = np.frombuffer(buf, dtype=dtype, count=int(np.prod(shape))).reshape(shape)
    arr[...] = fill
    return arr


def _forked(work: Callable[[int, int, int], None], shards: list[tuple[int, int]], what: str,
            poll: Callable[[], None] | None = None) -> None:
    """``work(k, lo, hi)`` for each shard ``k`` in its own forked process, ``poll()`` every
    50 ms while they run; the first failure's traceback in a RuntimeError."""
    ctx = mp.get_context("fork")
    errors = ctx.SimpleQueue()

    def target(k: int, lo: int, hi: int) -> None:
        try:
            work(k, lo, hi)
        except BaseException:
            errors.put(f"worker {k} (episodes {lo}-{hi - 1}): {traceback.format_exc()}")
            os._exit(1)
        os._exit(0)

    procs = [ctx.Process(target=target, args=(k, lo, hi), daemon=True)
             for k, (lo, hi) in enumerate(shards)]
    try:
        for p in procs:
            p.start()
        while any(p.is_alive() for p in procs):
            time.sleep(0.05 if poll is not None else 0.005)
            if poll is not None:
                poll()
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join()
    failed = [p for p in procs if p.exitcode != 0]
    if failed:
        msg = errors.get() if not errors.empty() else (
            f"a worker exited with code {failed[0].exitcode}")
        raise RuntimeError(f"{what} failed: {msg}")


#: Fewer encounters than this per worker are drawn in this process (a fork costs more).
MIN_DRAW_SHARD = 50_000


def encounters_parallel(scenario: Scenario, seeds: np.ndarray | Sequence[int],
                        workers: int | None = None) -> np.ndarray:
    """:func:`acas_marl.evaluation.engine.encounters` drawn by ``workers`` forked processes,
    each a contiguous shard of the seeds: the same array (each row comes from its own seed).

    Runs in this process where fork is missing or the draw is small (fewer than
    :data:`MIN_DRAW_SHARD` seeds a worker).
    """
    seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
    n = int(seeds.shape[0])
    w = default_workers() if workers is None else int(workers)
    if w < 1:
        raise ValueError(f"workers must be >= 1, got {w}")
    w = min(w, n // MIN_DRAW_SHARD)
    if w <= 1 or not _can_fork():
        return encounters(scenario, seeds)
    first = encounters(scenario, seeds[:1])  # its shape and dtype, and any error, here
    out = _shared((n, *first.shape[1:]), first.dtype)

    def work(k: int, lo: int, hi: int) -> None:
        out[lo:hi] = encounters(scenario, seeds[lo:hi])

    _forked(work, _shards(n, w), "drawing the encounters")
    return out


def _shards(n: int, workers: int) -> list[tuple[int, int]]:
    edges = np.linspace(0, n, workers + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(edges.tolist()) if b > a]


def run_parallel(
    scenario: Scenario,
    seeds: np.ndarray | Sequence[int],
    controllers: Mapping[int, Controller],
    workers: int | None = None,
    batch: int | None = None,
    record: int = 0,
    record_stride: int = 1,
    progress: Callable[[int], None] | None = None,
    initial_states: np.ndarray | None = None,
    rewards: bool = False,
) -> EpisodeResults:
    """:func:`run_batched` on ``workers`` processes; the same arguments and the same results.

    The workers take the episodes in blocks of :data:`acas_marl.evaluation.engine.BLOCK`
    from one shared counter, each as soon as it has room in its batch, so that a worker on a
    faster (or less busy) core flies more of them and both finish together; each draws the
    encounters of its blocks unless ``initial_states`` are given.

    Args:
        workers: processes (default: :func:`default_workers`); 1 runs in this process.
        (the rest): as :func:`acas_marl.evaluation.engine.run_batched`.

    Raises:
        RuntimeError: a worker failed (its error and traceback are in the message).
    """
    seeds = np.asarray(seeds, dtype=np.int64)
    n = int(seeds.shape[0])
    w = default_workers() if workers is None else int(workers)
    if w < 1:
        raise ValueError(f"workers must be >= 1, got {w}")
    ctrl = all_controllers(scenario, controllers)
    batch = check_run_args(scenario, n, ctrl, batch, record_stride, initial_states)
    w = min(w, max(1, n // max(batch, 1)))  # each worker at least one full batch
    if w == 1 or not _can_fork():
        return run_batched(scenario, seeds, controllers, batch=batch, record=record,
                           record_stride=record_stride, progress=progress,
                           initial_states=initial_states, rewards=rewards)
    t0 = time.perf_counter()
    out = EpisodeArrays.empty(scenario, n, record, record_stride, alloc=_shared)
    done = _shared((w,), np.int64)
    next_block = _shared_blocks(n, min(batch, BLOCK))

    def work(k: int, lo: int, hi: int) -> None:
        def count(m: int) -> None:
            done[k] += m

        fly(scenario, seeds, ctrl, batch, next_block, out, record_stride, count,
            initial_states, rewards)

    reported = 0

    def poll() -> None:
        nonlocal reported
        reported = _report(done, reported, progress)

    _forked(work, [(0, n)] * w, "parallel evaluation", poll)
    poll()
    return EpisodeResults(
        scenario, seeds, np.array(out.outcome), np.array(out.steps), np.array(out.acc),
        None if out.traj is None else np.array(out.traj), record_stride,
        wall_s=time.perf_counter() - t0, extra={"batch": batch},
    )


def _shared_blocks(n: int, size: int) -> BlockSource:
    """Blocks of ``size`` of the episodes ``0 .. n - 1`` from a counter in shared memory that
    forked processes take from under one lock: each block goes to exactly one of them."""
    pos = _shared((1,), np.int64)
    lock = mp.get_context("fork").Lock()

    def take() -> tuple[int, int] | None:
        with lock:
            lo = int(pos[0])
            if lo >= n:
                return None
            hi = min(n, lo + size)
            pos[0] = hi
        return lo, hi

    return take


def _report(done: np.ndarray, reported: int, progress: Callable[[int], None] | None) -> int:
    now = int(done.sum())
    if progress is not None and now > reported:
        progress(now - reported)
    return now
