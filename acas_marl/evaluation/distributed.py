"""Monte-Carlo evaluation fanned out over a Ray cluster (``acas-marl evaluate --ray``).

The seed range is cut into contiguous shards; each shard is one Ray task that flies its seeds
with the batched engine (:func:`acas_marl.evaluation.engine.run_batched`), and the shards'
per-episode arrays are put back together in seed order. Every encounter is a pure function of
its reset seed and the engine's episodes do not depend on which other episodes share its batch
(tests/test_evaluation.py checks the engine against the one-episode reference), so the merged
:class:`EpisodeResults` are those of the local run: the summary made from them (counts,
intervals, the worst encounters, the paired comparison) is the same, only the wall time differs
(tests/test_distributed.py checks it on 20,000 encounters).

What a task needs travels with it: the scenario (a dataclass), a :class:`ControllerRecipe`
(the name of a scripted avoider, or the bytes of a policy zip, loaded in the worker by the same
safe loader), the batch size and the recording settings. A cluster's nodes therefore need
acas_marl installed (the same version) but no shared file system. A shard whose task fails
(an exception, or its worker process dying) is submitted again, up to ``retries`` times.

Ray is imported here, inside the functions, so the core install does not need it: ``pip
install acas_marl[ray]``.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.errors import UserError
from acas_marl.evaluation.controllers import Controller, load_policy
from acas_marl.evaluation.engine import (
    EpisodeResults,
    baseline_controllers,
    default_batch,
    policy_controllers,
    run_batched,
    scripted_controllers,
)
from acas_marl.sim.scenario import Scenario

#: ``--ray local``: start a Ray instance on this machine for the run, stopped at its end.
LOCAL = "local"


@dataclass(frozen=True)
class ControllerRecipe:
    """How a worker builds the controllers of one run: picklable, small, no file paths.

    Attributes:
        kind: ``"baseline"`` (straight flight), ``"scripted"`` (the avoider ``name``) or
            ``"policy"`` (the SB3 zip in ``policy_zip``, shared by every learning aircraft).
        name: the scripted avoider (``mvp``, ``vo``, ``mdp``, ``fly_to_goal``, ...).
        policy_zip: the policy file's bytes.
        params: the scripted policy's constructor arguments (e.g. an avoider's ``period``).
        trust: load the zip with SB3's own (unpickling) loader; see ``--trust-policy``.
    """

    kind: str
    name: str | None = None
    policy_zip: bytes | None = None
    trust: bool = False
    params: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_file(cls, path: str | Path, trust: bool = False) -> ControllerRecipe:
        """The recipe of the SB3 zip at ``path`` (the ``.zip`` suffix may be left out)."""
        p = Path(path)
        if not p.is_file() and p.with_suffix(".zip").is_file():
            path = p.with_suffix(".zip")
        return cls("policy", name=str(path), policy_zip=Path(path).read_bytes(), trust=trust)

    def build(self, scenario: Scenario) -> dict[int, Controller]:
        """The ``{aircraft index: controller}`` of this run in ``scenario``."""
        if self.kind == "baseline":
            return baseline_controllers(scenario)
        if self.kind == "scripted":
            assert self.name is not None
            return scripted_controllers(scenario, self.name, **self.params)
        if self.kind == "policy":
            assert self.policy_zip is not None
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "policy.zip"
                path.write_bytes(self.policy_zip)
                ctrl = load_policy(path, scenario, trust=self.trust)
            return policy_controllers(scenario, ctrl)
        raise ValueError(f"unknown controller recipe kind {self.kind!r}")


@dataclass(frozen=True)
class Shard:
    """Episodes ``lo .. hi - 1`` of a run, and how many of its first episodes to record."""

    index: int
    lo: int
    hi: int
    record: int


def shards(n: int, n_shards: int, record: int) -> list[Shard]:
    """``n`` episodes cut into ``n_shards`` contiguous shards of near-equal size (none empty);
    the tracks of episodes ``0 .. min(record, n) - 1`` are recorded by the shards holding them."""
    if n < 1 or n_shards < 1:
        raise ValueError(f"need n >= 1 and n_shards >= 1, got n={n}, n_shards={n_shards}")
    k = min(n, n_shards)
    edges = np.linspace(0, n, k + 1).round().astype(np.int64)
    K = min(max(record, 0), n)
    return [Shard(j, int(a), int(b), int(max(0, min(K, b) - a))) for j, (a, b) in
            enumerate(zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True))]


def fly_shard(scenario: Scenario, seeds: np.ndarray, recipe: ControllerRecipe, batch: int,
              record: int, record_stride: int, rewards: bool = False) -> dict[str, Any]:
    """One shard in a worker: the batched engine on ``seeds``; its arrays and its wall time."""
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a core dependency
        pass
    res = run_batched(scenario, seeds, recipe.build(scenario), batch=batch, record=record,
                      record_stride=record_stride, rewards=rewards)
    return {"outcome": res.outcome, "steps": res.steps, "acc": res.acc,
            "trajectories": res.trajectories, "wall_s": res.wall_s, "pid": os.getpid()}


def merge(scenario: Scenario, seeds: np.ndarray, parts: list[dict[str, Any]],
          record_stride: int, wall_s: float) -> EpisodeResults:
    """The shards' arrays (in shard order) as the one run's :class:`EpisodeResults`."""
    trajs = [p["trajectories"] for p in parts if p["trajectories"] is not None]
    return EpisodeResults(
        scenario, np.asarray(seeds, dtype=np.int64),
        np.concatenate([p["outcome"] for p in parts]),
        np.concatenate([p["steps"] for p in parts]),
        np.concatenate([p["acc"] for p in parts]),
        np.concatenate(trajs) if trajs else None,
        record_stride,
        wall_s=wall_s,
        extra={"shards": len(parts), "shard_wall_s": [float(p["wall_s"]) for p in parts],
               "worker_pids": sorted({int(p["pid"]) for p in parts})},
    )


def import_ray() -> Any:
    """``ray``, or a one-line :class:`UserError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UserError("--ray needs Ray, which is not installed: pip install "
                        "'acas_marl[ray]'") from None
    return ray


@contextlib.contextmanager
def connected(address: str, workers: int) -> Iterator[Any]:
    """Ray, connected for the run: ``local`` starts an instance of ``workers`` CPUs on this
    machine (stopped afterwards), anything else (``auto``, ``ray://host:10001``,
    ``host:6379``) joins that cluster; a session already connected is used as it is."""
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                              "configure_logging": False}
    try:
        if address == LOCAL:
            ray.init(num_cpus=workers, **kwargs)
        else:
            ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(f"--ray {address}: cannot connect to a Ray cluster ({first}); start "
                        "one with 'ray start --head' or use --ray local") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def run_sharded(
    scenario: Scenario,
    seeds: np.ndarray,
    recipe: ControllerRecipe,
    workers: int,
    batch: int | None = None,
    record: int = 0,
    record_stride: int = 1,
    shards_per_worker: int = 4,
    retries: int = 2,
    progress: Callable[[int], None] | None = None,
    task: Callable[..., dict[str, Any]] = fly_shard,
    rewards: bool = False,
) -> EpisodeResults:
    """:func:`run_batched` of ``seeds`` as Ray tasks on the connected cluster, merged.

    Args:
        scenario, seeds, batch, record, record_stride, rewards: as for :func:`run_batched`
            (batch None: :func:`default_batch` of the recipe's controllers).
        recipe: how each worker builds the controllers.
        workers: tasks in flight at once (one CPU each).
        shards_per_worker: shards per worker (more shards: finer progress and smaller
            retries, more per-task overhead); fewer where a shard would hold less than one
            ``batch``.
        retries: submissions of a failed shard beyond its first.
        progress: called with the number of episodes of each shard as it finishes.
        task: the function a task runs (:func:`fly_shard`; tests replace it).

    Raises:
        UserError: a shard failed ``1 + retries`` times.
    """
    import ray

    t0 = time.perf_counter()
    seeds = np.asarray(seeds, dtype=np.int64)
    n = int(seeds.shape[0])
    if batch is None:
        batch = default_batch(scenario, recipe.build(scenario))
    # every shard at least one full batch (as acas_marl.evaluation.workers does): a learned
    # policy's network then always runs on batch-row matrices, whose float32 rows do not
    # depend on the other rows, so the shards' episodes are the local run's to the last bit
    plan = shards(n, min(max(1, workers) * max(1, shards_per_worker), max(1, n // batch)),
                  record)
    remote = ray.remote(num_cpus=1, max_retries=0)(task)
    sc_ref = ray.put(scenario)
    recipe_ref = ray.put(recipe)

    def submit(s: Shard) -> Any:
        return remote.remote(sc_ref, seeds[s.lo:s.hi], recipe_ref, batch, s.record,
                             record_stride, rewards)

    queue = list(plan)
    pending: dict[Any, Shard] = {}
    tries = {s.index: 0 for s in plan}
    parts: dict[int, dict[str, Any]] = {}
    while queue or pending:
        while queue and len(pending) < workers:
            s = queue.pop(0)
            tries[s.index] += 1
            pending[submit(s)] = s
        done, _ = ray.wait(list(pending), num_returns=1)
        ref = done[0]
        s = pending.pop(ref)
        try:
            parts[s.index] = ray.get(ref)
        except ray.exceptions.RayError as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            if tries[s.index] > retries:
                for r in pending:
                    ray.cancel(r, force=True)
                raise UserError(f"--ray: shard {s.index} (episodes {s.lo}..{s.hi - 1}) failed "
                                f"{tries[s.index]} times; last: {first}") from None
            print(f"--ray: shard {s.index} (episodes {s.lo}..{s.hi - 1}) failed ({first}); "
                  f"retrying ({tries[s.index]}/{retries})", file=sys.stderr)
            queue.insert(0, s)
            continue
        if progress is not None:
            progress(s.hi - s.lo)
    res = merge(scenario, seeds, [parts[s.index] for s in plan], record_stride,
                time.perf_counter() - t0)
    res.extra["retried"] = sum(t - 1 for t in tries.values())
    res.extra["workers"] = int(workers)
    res.extra["batch"] = int(batch)
    return res


def evaluate_on_ray(
    scenario: Scenario,
    seeds: np.ndarray,
    recipes: dict[str, ControllerRecipe],
    address: str,
    workers: int | None = None,
    batch: int | None = None,
    record: int = 0,
    record_stride: int = 1,
    show_progress: bool = True,
    rewards: bool = False,
) -> dict[str, EpisodeResults]:
    """Each run of ``recipes`` (``{"policy": ..., "baseline": ...}``) through
    :func:`run_sharded` on the cluster at ``address``, with a progress bar per run.

    ``workers`` defaults to the cluster's CPUs (``local``: this machine's).
    """
    from tqdm import tqdm

    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    n_local = workers if workers is not None else (os.cpu_count() or 1)
    out: dict[str, EpisodeResults] = {}
    with connected(address, n_local) as ray:
        n_workers = workers if workers is not None else max(
            1, int(ray.cluster_resources().get("CPU", 1)))
        for name, recipe in recipes.items():
            with tqdm(total=int(seeds.shape[0]), desc=f"{name} (ray, {n_workers} workers)",
                      unit="ep", disable=not show_progress, dynamic_ncols=True,
                      file=sys.stderr) as bar:
                out[name] = run_sharded(scenario, seeds, recipe, n_workers, batch=batch,
                                        record=record, record_stride=record_stride,
                                        progress=bar.update, rewards=rewards)
    return out
