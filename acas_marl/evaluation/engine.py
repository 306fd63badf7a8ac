"""Monte-Carlo evaluation: a policy and the baseline on the same encounters, thousands at a time.

The engine (:func:`run_batched`) steps ``M`` encounters together through one
:class:`acas_marl.sim.core.Core`: every step, each controlled aircraft's actions come from one call
of its controller on the whole batch (an SB3 policy's network on a torch tensor, or a scripted
:class:`acas_marl.sim.policies.Policy`); finished encounters are replaced by the next ones of the
seed bank; per-episode results are copied out of the core's accumulators as arrays.

Encounter ``k`` of a run with reset seeds ``seeds`` is the one ``AcasParallelEnv.reset(seed=
seeds[k])`` draws, ``scenario.sample_encounter(gymnasium.utils.seeding.np_random(seeds[k])[0])``,
so :func:`run_reference`, which plays the same seeds one episode at a time through
``acas_marl.parallel_env`` and :class:`acas_marl.envs.wrappers.ScriptedAgents` with the policy
called once per step, gives the same episodes (tests/test_evaluation.py checks it).

``acas-marl evaluate`` (:func:`run`) evaluates a policy and the baseline (the learning aircraft
fly straight along their initial heading, the paper's fly-to-goal agent) on the seeds
``acas_marl.seeding.eval_seeds(seed, episodes)`` (common random numbers) and reports outcome
counts, P(NMAC), the collision risk ratio, loss of separation with exact intervals
(:mod:`acas_marl.evaluation.stats`), separation and mission metrics and the worst encounters.
"""


from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from acas_marl.evaluation.controllers import Controller
from acas_marl.sim.core import (
    A_PATH,
    A_T_END,
    ACCUMULATOR_FIELDS,
    ACTIVE,
    COLLISION,
    O_D_CPA,
    O_D_SEP,
    O_PSI,
    O_T,
    O_V_CLOSING,
    O_X,
    O_Y,
    Core,
)
from acas_marl.sim.policies import StraightFlight, make_policy, scenario_policies
from acas_marl.sim.sampling import sample_encounters
from acas_marl.sim.scenario import Scenario

#: Per-step fields recorded for the trajectory plots (Figs. 2, 7 and 8a), in this order.
TRAJECTORY_FIELDS: tuple[str, ...] = ("t", "x", "y", "psi", "d_sep", "d_cpa", "v_closing")
_TRAJ_COLS = np.array([O_T, O_X, O_Y, O_PSI, O_D_SEP, O_D_CPA, O_V_CLOSING])



# --- encounters -----------------------------------------------------------------------------------
def encounters(scenario: Scenario, seeds: np.ndarray | Sequence[int]) -> np.ndarray:
    """Initial states of the encounters reset with ``seeds``: shape (len(seeds), N, C), C the
    scenario's ``encounter_columns`` (3, or 5 where speeds are drawn or the traffic varies).

    Row k equals what ``AcasParallelEnv.reset(seed=seeds[k])`` draws (compiled:
    :func:`acas_marl.sim.sampling.sample_encounters`).
    """
    return sample_encounters(scenario, seeds)


# --- results ----------------------------------------------------------------------------------
@dataclass
class EpisodeResults:
    """Per-episode results of one run, arrays indexed by episode.

    Attributes:
        scenario: the scenario the episodes ran in.
        seeds: env reset seed of each episode, shape (n,).
        outcome: final status of each aircraft (``core.GOAL``, ``COLLISION``, ``TIMEOUT``),
            shape (n, N).
        steps: steps until the encounter ended (every aircraft finished), shape (n,).
        acc: the core's per-episode accumulators, shape (n, N, len(ACCUMULATOR_FIELDS)).
        trajectories: recorded per-step fields of the first episodes, shape
            (K, L, N, len(TRAJECTORY_FIELDS)) float32, NaN after an episode's end, or None.
        traj_stride: steps between two recorded points (the last point of an episode is its
            final state).
        wall_s: wall time of the run (s).
    """

    scenario: Scenario
    seeds: np.ndarray
    outcome: np.ndarray
    steps: np.ndarray
    acc: np.ndarray
    trajectories: np.ndarray | None = None
    traj_stride: int = 1
    wall_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.seeds.shape[0])

    def metric(self, name: str, aircraft: int = 0) -> np.ndarray:
        """Accumulator ``name`` (one of ``ACCUMULATOR_FIELDS``) of ``aircraft``, shape (n,)."""
        return self.acc[:, aircraft, ACCUMULATOR_FIELDS.index(name)]

    @property
    def nmac(self) -> np.ndarray:
        """Episodes in which some aircraft collided (an NMAC), shape (n,) bool."""
        hit = self.outcome[:, 0] == COLLISION  # column by column: the same as np.any over
        for j in range(1, self.outcome.shape[1]):  # axis 1, several times faster for few
            hit |= self.outcome[:, j] == COLLISION  # aircraft
        return hit


def all_controllers(
    scenario: Scenario, controllers: Mapping[int, Controller]
) -> dict[int, Controller]:
    """Every aircraft's controller: the given ones, the scenario's scripted policy otherwise."""
    N = len(scenario.aircraft)
    bad = [i for i in controllers if not 0 <= i < N]
    if bad:
        raise ValueError(f"controllers given for aircraft {bad}; the scenario has {N} aircraft")
    scripted = scenario_policies(scenario)
    out: dict[int, Controller] = {}
    for i, ac in enumerate(scenario.aircraft):
        if i in controllers:
            out[i] = controllers[i]
        elif ac.name in scripted:
            out[i] = scripted[ac.name]
        else:
            raise ValueError(
                f"aircraft {ac.name!r} is a learning aircraft and has no controller; pass one "
                "(an SB3Controller or a Policy) for index " + str(i)
            )
    return out


#: Encounters stepped together by default where a network flies (its forward pass runs best
#: on large batches) and where only scripted policies fly (the core's arrays of 2,048
#: encounters stay in a core's L2 cache: ~13 % faster with two workers, docs/performance.md).
#: Results do not depend on the batch size (tests/test_evaluation.py).
BATCH_NETWORK = 4096
BATCH_SCRIPTED = 2048


def reads_obs(controller: Controller) -> bool:
    """Whether ``controller`` reads its observations: a network, or a scripted policy unless
    its ``uses_obs`` is False."""
    return bool(getattr(controller, "uses_obs", True))


def _batch_for(ctrl: Mapping[int, Controller]) -> int:
    return BATCH_NETWORK if any(reads_obs(c) for c in ctrl.values()) else BATCH_SCRIPTED


def default_batch(scenario: Scenario, controllers: Mapping[int, Controller]) -> int:
    """:data:`BATCH_NETWORK` if some aircraft's controller reads observations (a network, or
    a scripted policy that says it does), else :data:`BATCH_SCRIPTED`."""
    return _batch_for(all_controllers(scenario, controllers))


def baseline_controllers(scenario: Scenario) -> dict[int, Controller]:
    """The paper's baseline: every learning aircraft flies straight along its initial heading."""
    out: dict[int, Controller] = {}
    for i, ac in enumerate(scenario.aircraft):
        if ac.control == "learn":
            pol = StraightFlight()
            pol.bind(ac, scenario)
            out[i] = pol
    return out


def policy_controllers(scenario: Scenario, controller: Controller) -> dict[int, Controller]:
    """``controller`` for every learning aircraft (parameter sharing); scripted ones as given."""
    return {i: controller for i, ac in enumerate(scenario.aircraft) if ac.control == "learn"}


def scripted_controllers(scenario: Scenario, name: str,
                         **params: Any) -> dict[int, Controller]:
    """The scripted policy ``name`` (``mvp``, ``vo``, ``mdp``, ...) for every learning
    aircraft, one instance each (a policy is bound to the aircraft it flies), constructed with
    ``params`` (e.g. ``period=0.1``)."""
    return {i: make_policy(name, ac, scenario, **params)
            for i, ac in enumerate(scenario.aircraft) if ac.control == "learn"}


def trajectory_shape(scenario: Scenario, n: int, record: int,
                     record_stride: int) -> tuple[int, int, int, int]:
    """Shape (K, L, N, F) of the float32 track buffer :func:`run_batched` allocates for ``n``
    episodes recording the first ``record`` every ``record_stride`` steps: L is sized by the
    scenario's step limit (``max_steps // record_stride + 2``), not by how long episodes last."""
    return (min(record, n), scenario.max_steps // record_stride + 2, len(scenario.aircraft),
            len(TRAJECTORY_FIELDS))


@njit(cache=True)
def _finished(status: np.ndarray, slot_ep: np.ndarray, out: np.ndarray) -> int:
    """Write into ``out`` the slots in use whose encounter has no ACTIVE aircraft left (in
    slot order); return how many (one pass, instead of four array operations per step)."""
    n = 0
    for e in range(status.shape[0]):
        if slot_ep[e] < 0:
            continue
        alive = False
        for i in range(status.shape[1]):
            if status[e, i] == ACTIVE:
                alive = True
                break
        if not alive:
            out[n] = e
            n += 1
    return n


@njit(cache=True)
def _collect(fin: np.ndarray, slot_ep: np.ndarray, status: np.ndarray, steps: np.ndarray,
             S: np.ndarray, outcome: np.ndarray, steps_out: np.ndarray,
             acc: np.ndarray) -> None:
    """Copy the results of the finished slots ``fin`` to their episodes' rows of the outputs
    (one pass instead of three fancy-indexed copies per step)."""
    for r in range(fin.shape[0]):
        e = fin[r]
        k = slot_ep[e]
        steps_out[k] = steps[e]
        for i in range(status.shape[1]):
            outcome[k, i] = status[e, i]
            for f in range(acc.shape[2]):
                acc[k, i, f] = S[e, i, A_PATH + f]


#: Episodes a run takes at a time from its seed bank (drawing their encounters together).
BLOCK = 1024

#: Where a run's next episodes come from: ``(lo, hi)``, the next block of episode indices, or
#: None when there are none left.
BlockSource = Callable[[], "tuple[int, int] | None"]


def in_order(n: int, size: int = BLOCK) -> BlockSource:
    """The episodes ``0 .. n - 1`` in blocks of ``size`` (one process's run)."""
    lo = 0

    def take() -> tuple[int, int] | None:
        nonlocal lo
        if lo >= n:
            return None
        block = (lo, min(n, lo + size))
        lo = block[1]
        return block

    return take


@dataclass
class EpisodeArrays:
    """The per-episode arrays a run writes, indexed by episode (shared memory in workers)."""

    outcome: np.ndarray
    steps: np.ndarray
    acc: np.ndarray
    traj: np.ndarray | None

    @classmethod
    def empty(cls, scenario: Scenario, n: int, record: int, record_stride: int,
              alloc: Callable[[tuple[int, ...], Any, float], np.ndarray] | None = None,
              ) -> EpisodeArrays:
        """The arrays of ``n`` episodes recording the first ``record``, each made by
        ``alloc(shape, dtype, fill)`` (default: :func:`numpy.full`; the workers pass their
        shared-memory allocator)."""
        if alloc is None:
            def alloc(shape: tuple[int, ...], dtype: Any, fill: float) -> np.ndarray:
                return np.full(shape, fill, dtype=dtype)
        N = len(scenario.aircraft)
        shape = trajectory_shape(scenario, n, record, record_stride)
        return cls(alloc((n, N), np.int8, 0), alloc((n,), np.int64, 0),
                   alloc((n, N, A_T_END + 1 - A_PATH), np.float64, 0),
                   alloc(shape, np.float32, np.nan) if shape[0] else None)


def run_batched(
    scenario: Scenario,
    seeds: np.ndarray | Sequence[int],
    controllers: Mapping[int, Controller],
    batch: int | None = None,
    record: int = 0,
    record_stride: int = 1,
    progress: Callable[[int], None] | None = None,
    initial_states: np.ndarray | None = None,
    rewards: bool = False,
) -> EpisodeResults:
    """Play the episodes reset with ``seeds``, ``batch`` encounters at a time.

    Args:
        scenario: the scenario.
        seeds: env reset seeds, one per episode.
        controllers: ``{aircraft index: controller}``; aircraft not named fly their scenario
            policy (a learning aircraft must be named).
        batch: encounters stepped together (the core's size); None:
            :func:`default_batch`.
        record: record the per-step ``TRAJECTORY_FIELDS`` of the first ``record`` episodes.
        record_stride: record every ``record_stride``-th step (and each episode's last one).
        progress: called with the number of episodes that just finished.
        initial_states: ``encounters(scenario, seeds)`` if already drawn (a policy and the
            baseline share them); drawn block by block otherwise.
        rewards: compute the rewards, and so each episode's ``return``; off by default (the
            rest of the results does not need them; the ``return`` metric is then NaN).

    The core writes the observations of the aircraft whose controller reads them (a network;
    a scripted :class:`acas_marl.sim.policies.Policy` unless its ``uses_obs`` is False) and
    of no other, and the goal geometry (``info["d_goal"]`` ...) only of those aircraft and of
    the ones whose controller reads its info: outcomes, metrics and tracks are the same
    either way.

    Returns:
        The per-episode results, in the order of ``seeds``.
    """
    t0 = time.perf_counter()
    seeds = np.asarray(seeds, dtype=np.int64)
    n = int(seeds.shape[0])
    ctrl = all_controllers(scenario, controllers)
    batch = check_run_args(scenario, n, ctrl, batch, record_stride, initial_states)
    out = EpisodeArrays.empty(scenario, n, record, record_stride)
    if n:
        fly(scenario, seeds, ctrl, min(batch, n), in_order(n, max(batch, BLOCK)), out,
            record_stride, progress, initial_states, rewards)
    return EpisodeResults(
        scenario, seeds, out.outcome, out.steps, out.acc, out.traj, record_stride,
        wall_s=time.perf_counter() - t0, extra={"batch": batch},
    )


def check_run_args(scenario: Scenario, n: int, ctrl: Mapping[int, Controller],
                   batch: int | None, record_stride: int,
                   initial_states: np.ndarray | None) -> int:
    """The checks :func:`run_batched` makes before it runs; the batch size it uses (``batch``,
    or :func:`default_batch` of the resolved controllers ``ctrl``)."""
    if batch is not None and batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    if record_stride < 1:
        raise ValueError(f"record_stride must be >= 1, got {record_stride}")
    if initial_states is not None:
        shape = (n, len(scenario.aircraft), scenario.encounter_columns)
        if np.shape(initial_states) != shape:
            raise ValueError(
                f"initial_states must have shape {shape}, got {np.shape(initial_states)}")
    return _batch_for(ctrl) if batch is None else int(batch)


def fly(
    scenario: Scenario,
    seeds: np.ndarray,
    ctrl: Mapping[int, Controller],
    M: int,
    next_block: BlockSource,
    out: EpisodeArrays,
    record_stride: int,
    progress: Callable[[int], None] | None,
    initial_states: np.ndarray | None,
    rewards: bool,
) -> None:
    """Fly the episodes that ``next_block`` hands out, ``M`` at a time in one core, and write
    each one's results at its index in ``out`` (:func:`run_batched`, and each worker of
    :func:`acas_marl.evaluation.workers.run_parallel`, which share one block source so that
    a faster worker flies more episodes). An episode's results do not depend on which
    episodes share its batch, so any order of the blocks gives the same arrays."""
    N = len(scenario.aircraft)
    uses_info = {i: bool(getattr(c, "uses_info", True)) for i, c in ctrl.items()}
    observe = [i for i, c in ctrl.items() if reads_obs(c)]
    core = Core(scenario, M, rewards=rewards, observe=observe,
                read=[i for i, u in uses_info.items() if u])
    slot_ep = np.full(M, -1, dtype=np.int64)
    # one policy_input view dict per aircraft (views stay valid: the core updates in place)
    infos = [core.policy_input(i) for i in range(N)]
    whole = {i: bool(getattr(c, "whole_batch", False)) for i, c in ctrl.items()}
    actions = np.zeros((M, N))
    bank = None if initial_states is None else np.asarray(initial_states, dtype=np.float64)
    traj = out.traj
    K = 0 if traj is None else traj.shape[0]
    # episodes taken from the source and not yet flown, with their initial states
    pending = (np.zeros(0, np.int64), np.zeros((0, N, scenario.encounter_columns)))

    def take(k: int) -> tuple[np.ndarray, np.ndarray]:
        """Up to ``k`` next episodes and their initial states."""
        nonlocal pending
        eps, states = [pending[0]], [pending[1]]
        have = eps[0].shape[0]
        while have < k and (block := next_block()) is not None:
            lo, hi = block
            eps.append(np.arange(lo, hi, dtype=np.int64))
            states.append(bank[lo:hi] if bank is not None else encounters(scenario, seeds[lo:hi]))
            have += hi - lo
        e, s = (np.concatenate(eps), np.concatenate(states)) if len(eps) > 1 else pending
        pending = (e[k:], s[k:])
        return e[:k], s[:k]

    def record_rows(slots: np.ndarray, final: bool) -> None:
        if traj is None or slots.size == 0:
            return
        eps = slot_ep[slots]
        keep = (eps >= 0) & (eps < K)
        if not keep.any():
            return
        slots = slots[keep]
        eps = eps[keep]
        st = core.steps[slots]
        if final:
            pos = (st + record_stride - 1) // record_stride
        else:
            on = st % record_stride == 0
            slots, eps, pos = slots[on], eps[on], st[on] // record_stride
        traj[eps, pos] = core.O[slots][:, :, _TRAJ_COLS]

    fin_buf = np.empty(M, dtype=np.int64)
    eps, states = take(M)
    idx = np.arange(eps.shape[0], dtype=np.int64)
    if idx.size:
        core.reset(states, idx)
    slot_ep[idx] = eps
    record_rows(idx, final=False)
    n_live = int(idx.size)
    while n_live > 0:
        live = None if n_live == M else np.flatnonzero(slot_ep >= 0)
        for i, c in ctrl.items():
            # the whole batch (finished rows ignored in the tail) unless the controller reads
            # its info and has not said that it can take the whole batch: a network's float32
            # rows then always come from one matrix shape and so do not depend on how many
            # encounters still fly
            if live is None or not uses_info[i] or whole[i]:
                actions[:, i] = c.act(core.obs[:, i], infos[i])
            else:  # the tail, for a controller reading its info: only the encounters flying
                sub = {k: v[live] for k, v in infos[i].items()}
                actions[live, i] = c.act(core.obs[live, i], sub)
        core.step(actions)
        fin = fin_buf[: _finished(core.status, slot_ep, fin_buf)]
        if traj is not None:
            running = np.ones(M, dtype=np.bool_)
            running[fin] = False
            record_rows(np.flatnonzero(running & (slot_ep >= 0)), final=False)
        if fin.size == 0:
            continue
        fin = fin.copy()
        record_rows(fin, final=True)
        _collect(fin, slot_ep, core.status, core.steps, core.S, out.outcome, out.steps, out.acc)
        if progress is not None:
            progress(int(fin.size))
        eps, states = take(int(fin.size))
        k = int(eps.shape[0])
        if k > 0:
            new = fin[:k]
            core.reset(states, new)
            slot_ep[new] = eps
            record_rows(new, final=False)
        slot_ep[fin[k:]] = -1
        n_live = int(np.count_nonzero(slot_ep >= 0))


def primary_aircraft(scenario: Scenario) -> int:
    """The aircraft whose outcome is the episode's outcome: the first learning one with a goal."""
    for i, ac in enumerate(scenario.aircraft):
        if ac.control == "learn" and ac.goal is not None:
            return i
    for i, ac in enumerate(scenario.aircraft):
        if ac.goal is not None:
            return i
    return 0


def d_safe(scenario: Scenario, aircraft: int) -> float:
    """D_safe of ``aircraft`` (m): the reward's safety buffer, d_safe_factor x R_collision."""
    return scenario.reward.d_safe_factor * scenario.aircraft[aircraft].r_collision


