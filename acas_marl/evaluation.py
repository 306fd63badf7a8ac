"""Monte-Carlo evaluation: a policy and the baseline on the same encounters, thousands at a time.

The engine (:func:`run_batched`) steps ``M`` encounters together through one
:class:`acas_marl.core.Core`: every step, each controlled aircraft's actions come from one call
of its controller on the whole batch (an SB3 policy's network on a torch tensor, or a scripted
:class:`acas_marl.policies.Policy`); finished encounters are replaced by the next ones of the
seed bank; per-episode results are copied out of the core's accumulators as arrays.

Encounter ``k`` of a run with reset seeds ``seeds`` is the one ``AcasParallelEnv.reset(seed=
seeds[k])`` draws, ``scenario.sample_encounter(gymnasium.utils.seeding.np_random(seeds[k])[0])``,
so :func:`run_reference`, which plays the same seeds one episode at a time through
``acas_marl.parallel_env`` and :class:`acas_marl.wrappers.ScriptedAgents` with the policy
called once per step, gives the same episodes (tests/test_evaluation.py checks it).

``acas-marl evaluate`` (:func:`run`) evaluates a policy and the baseline (the learning aircraft
fly straight along their initial heading, the paper's fly-to-goal agent) on the seeds
``acas_marl.seeding.eval_seeds(seed, episodes)`` (common random numbers) and reports outcome
counts, P(NMAC), the collision risk ratio, loss of separation with exact intervals
(:mod:`acas_marl.stats`), separation and mission metrics and the worst encounters.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from acas_marl.core import (
    A_PATH,
    A_T_END,
    ACCUMULATOR_FIELDS,
    ACTIVE,
    COLLISION,
    GOAL,
    O_D_CPA,
    O_D_SEP,
    O_PSI,
    O_T,
    O_V_CLOSING,
    O_X,
    O_Y,
    OUTCOME_NAMES,
    TIMEOUT,
    Core,
    observation_size,
)
from acas_marl.errors import UserError
from acas_marl.policies import Policy, StraightFlight, scenario_policies
from acas_marl.scenario import Scenario, resolve_scenario

#: Per-step fields recorded for the trajectory plots (Figs. 2, 7 and 8a), in this order.
TRAJECTORY_FIELDS: tuple[str, ...] = ("t", "x", "y", "psi", "d_sep", "d_cpa", "v_closing")
_TRAJ_COLS = np.array([O_T, O_X, O_Y, O_PSI, O_D_SEP, O_D_CPA, O_V_CLOSING])


class Controller(Protocol):
    """Anything that maps a batch of one aircraft's observations to actions (B,) in [-1, 1]."""

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray: ...


# --- SB3 policies on a batch --------------------------------------------------------------------
class SB3Controller:
    """Deterministic actions of a Stable-Baselines3 model, evaluated on a whole batch at once.

    For actor-critic policies (PPO, A2C) the actor is run directly: features, the policy half of
    the MLP extractor and the action head, in float32 under ``torch.no_grad`` (the mean of the
    Gaussian, which is what ``model.predict(deterministic=True)`` returns), clipped to the
    action space. Other policies go through ``policy._predict`` and the same post-processing as
    ``predict``.

    Args:
        model: a loaded SB3 model with a ``Box`` action space of shape (1,).
        name: how the policy is called in reports (a path, ``"pretrained"``).
    """

    def __init__(self, model: Any, name: str = "policy") -> None:
        import torch

        torch.set_num_threads(1)
        self.model = model
        self.name = name
        self.policy = model.policy
        self.policy.set_training_mode(False)
        space = model.action_space
        self.low = float(np.asarray(space.low).reshape(-1)[0])
        self.high = float(np.asarray(space.high).reshape(-1)[0])
        self._torch = torch
        from stable_baselines3.common.policies import ActorCriticPolicy

        self._actor_critic = isinstance(self.policy, ActorCriticPolicy) and hasattr(
            self.policy, "action_net"
        )
        self._plan = self._fused_plan() if self._actor_critic else None

    def _fused_plan(self) -> list[tuple[str, Any, Any]] | None:
        """The actor as (op, weight^T, bias) steps, when it is Flatten -> [Linear, act]* ->
        Linear: ``addmm`` and in-place activations run about twice as fast as the modules on a
        4096 batch, with the same kernels and so the same numbers."""
        from stable_baselines3.common.torch_layers import FlattenExtractor
        from torch import nn

        p = self.policy
        if not isinstance(p.pi_features_extractor, FlattenExtractor):
            return None
        if len(self.model.observation_space.shape) != 1:
            return None
        acts = {nn.Tanh: "tanh", nn.ReLU: "relu", nn.Identity: "identity"}
        plan: list[tuple[str, Any, Any]] = []
        for mod in [*p.mlp_extractor.policy_net, p.action_net]:
            if isinstance(mod, nn.Linear) and mod.bias is not None:
                plan.append(("linear", mod.weight.detach().t(), mod.bias.detach()))
            elif type(mod) in acts:
                plan.append((acts[type(mod)], None, None))
            else:
                return None
        return plan

    @property
    def obs_dim(self) -> int:
        return int(np.prod(self.model.observation_space.shape))

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        torch = self._torch
        p = self.policy
        with torch.no_grad():
            x = torch.as_tensor(np.ascontiguousarray(obs, dtype=np.float32))
            if self._plan is not None:
                h = x
                for op, w, b in self._plan:
                    if op == "linear":
                        h = torch.addmm(b, h, w)
                    elif op == "tanh":
                        h = h.tanh_()
                    elif op == "relu":
                        h = h.relu_()
                a = h.numpy().reshape(-1).astype(np.float64)
            elif self._actor_critic:
                features = p.extract_features(x, p.pi_features_extractor)
                mean = p.action_net(p.mlp_extractor.forward_actor(features))
                a = mean.numpy().reshape(-1).astype(np.float64)
            else:
                a = p._predict(x, deterministic=True).numpy().reshape(-1).astype(np.float64)
                if getattr(p, "squash_output", False):
                    return self.low + 0.5 * (a + 1.0) * (self.high - self.low)
        return np.clip(a, self.low, self.high)

    def predict_one(self, obs: np.ndarray) -> np.ndarray:
        """One step of one encounter through ``model.predict`` (the one-encounter path)."""
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float64)


def load_policy(path: str | Path, scenario: Scenario | None = None) -> SB3Controller:
    """Load an SB3 model zip (PPO, A2C, SAC, TD3) as a batched controller.

    Raises:
        UserError: the file does not exist, is not an SB3 model, or its observation space does
            not fit ``scenario``'s observation (for example the other heading encoding).
    """
    import torch

    torch.set_num_threads(1)
    p = Path(path)
    if not p.exists() and p.suffix != ".zip" and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise UserError(f"policy file {str(path)!r} does not exist (give an SB3 .zip, "
                        "'pretrained' or 'baseline')")
    import warnings

    from stable_baselines3 import A2C, PPO, SAC, TD3

    model = None
    errors: list[str] = []
    for algo in (PPO, A2C, SAC, TD3):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model = algo.load(str(p), device="cpu")
            break
        except Exception as exc:
            msg = f"{type(exc).__name__}: {exc}"[:160]
            if msg not in errors:
                errors.append(msg)
    if model is None:
        raise UserError(
            f"policy file {str(p)!r} is not a loadable Stable-Baselines3 model (tried PPO, A2C, "
            "SAC, TD3: " + "; ".join(errors) + ")"
        )
    ctrl = SB3Controller(model, name=str(path))
    shape = getattr(model.action_space, "shape", None)
    if shape not in ((1,), ()):
        raise UserError(f"policy {str(p)!r} has action space shape {shape}; expected (1,)")
    if scenario is not None:
        want = observation_size(scenario)
        if ctrl.obs_dim != want:
            raise UserError(
                f"policy {str(p)!r} expects observations of size {ctrl.obs_dim}, but scenario "
                f"{scenario.name!r} gives {want} (heading_encoding="
                f"{scenario.observation.heading_encoding!r}, n_intruders="
                f"{scenario.observation.n_intruders}); evaluate it on the scenario it was "
                "trained on (--scenario)"
            )
    return ctrl


# --- encounters -----------------------------------------------------------------------------------
def encounters(scenario: Scenario, seeds: np.ndarray | Sequence[int]) -> np.ndarray:
    """Initial states of the encounters reset with ``seeds``: shape (len(seeds), N, 3).

    Row k equals what ``AcasParallelEnv.reset(seed=seeds[k])`` draws.
    """
    from gymnasium.utils import seeding

    seeds = np.asarray(seeds, dtype=np.int64)
    out = np.empty((seeds.shape[0], len(scenario.aircraft), 3))
    for k, s in enumerate(seeds.tolist()):
        out[k] = scenario.sample_encounter(seeding.np_random(int(s))[0])
    return out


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
        return np.any(self.outcome == COLLISION, axis=1)


def _normalise_controllers(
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


def run_batched(
    scenario: Scenario,
    seeds: np.ndarray | Sequence[int],
    controllers: Mapping[int, Controller],
    batch: int = 4096,
    record: int = 0,
    record_stride: int = 1,
    progress: Callable[[int], None] | None = None,
    initial_states: np.ndarray | None = None,
) -> EpisodeResults:
    """Play the episodes reset with ``seeds``, ``batch`` encounters at a time.

    Args:
        scenario: the scenario.
        seeds: env reset seeds, one per episode.
        controllers: ``{aircraft index: controller}``; aircraft not named fly their scenario
            policy (a learning aircraft must be named).
        batch: encounters stepped together (the core's size).
        record: record the per-step ``TRAJECTORY_FIELDS`` of the first ``record`` episodes.
        record_stride: record every ``record_stride``-th step (and each episode's last one).
        progress: called with the number of episodes that just finished.
        initial_states: ``encounters(scenario, seeds)`` if already drawn (a policy and the
            baseline share them); drawn chunk by chunk otherwise.

    Returns:
        The per-episode results, in the order of ``seeds``.
    """
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    if record_stride < 1:
        raise ValueError(f"record_stride must be >= 1, got {record_stride}")
    t0 = time.perf_counter()
    seeds = np.asarray(seeds, dtype=np.int64)
    n = int(seeds.shape[0])
    ctrl = _normalise_controllers(scenario, controllers)
    N = len(scenario.aircraft)
    n_acc = A_T_END + 1 - A_PATH
    outcome = np.zeros((n, N), dtype=np.int8)
    steps_out = np.zeros(n, dtype=np.int64)
    acc = np.zeros((n, N, n_acc))
    K = min(record, n)
    L = scenario.max_steps // record_stride + 2
    traj = np.full((K, L, N, len(TRAJECTORY_FIELDS)), np.nan, dtype=np.float32) if K else None
    if n == 0:
        return EpisodeResults(scenario, seeds, outcome, steps_out, acc, traj, record_stride)
    M = min(batch, n)
    core = Core(scenario, M)
    slot_ep = np.full(M, -1, dtype=np.int64)
    # one policy_input view dict per aircraft (views stay valid: the core updates in place)
    infos = [core.policy_input(i) for i in range(N)]
    actions = np.zeros((M, N))
    chunk = max(M, 1024)
    bank_start = 0
    if initial_states is not None:
        bank = np.asarray(initial_states, dtype=np.float64)
        if bank.shape != (n, N, 3):
            raise ValueError(f"initial_states must have shape {(n, N, 3)}, got {bank.shape}")
    else:
        bank = encounters(scenario, seeds[:chunk])
    next_ep = 0

    def take(k: int) -> np.ndarray:
        nonlocal bank, bank_start
        if next_ep + k > bank_start + bank.shape[0]:
            lo = next_ep
            bank = encounters(scenario, seeds[lo : min(n, lo + max(k, chunk))])
            bank_start = lo
        return bank[next_ep - bank_start : next_ep - bank_start + k]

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

    idx = np.arange(M, dtype=np.int64)
    core.reset(take(M), idx)
    slot_ep[:] = np.arange(M)
    next_ep = M
    record_rows(idx, final=False)
    n_live = M
    while n_live > 0:
        if n_live == M:
            for i, c in ctrl.items():
                actions[:, i] = c.act(core.obs[:, i], infos[i])
        else:  # the tail: only the encounters still flying
            live = np.flatnonzero(slot_ep >= 0)
            for i, c in ctrl.items():
                sub = {k: v[live] for k, v in infos[i].items()}
                actions[live, i] = c.act(core.obs[live, i], sub)
        core.step(actions)
        active = core.status == ACTIVE
        done_now = (slot_ep >= 0) & ~np.any(active, axis=1)
        running = np.flatnonzero((slot_ep >= 0) & ~done_now)
        if traj is not None:
            record_rows(running, final=False)
        fin = np.flatnonzero(done_now)
        if fin.size == 0:
            continue
        record_rows(fin, final=True)
        eps = slot_ep[fin]
        outcome[eps] = core.status[fin]
        steps_out[eps] = core.steps[fin]
        acc[eps] = core.S[fin, :, A_PATH : A_T_END + 1]
        if progress is not None:
            progress(int(fin.size))
        k = min(int(fin.size), n - next_ep)
        if k > 0:
            new = fin[:k]
            core.reset(take(k), new)
            slot_ep[new] = np.arange(next_ep, next_ep + k)
            next_ep += k
            record_rows(new, final=False)
        slot_ep[fin[k:]] = -1
        n_live = int(np.count_nonzero(slot_ep >= 0))
    return EpisodeResults(
        scenario, seeds, outcome, steps_out, acc, traj, record_stride,
        wall_s=time.perf_counter() - t0,
    )


def run_reference(
    scenario: Scenario,
    seeds: np.ndarray | Sequence[int],
    controllers: Mapping[int, Controller],
    use_predict: bool = False,
) -> EpisodeResults:
    """The same episodes, one at a time, through ``acas_marl.parallel_env`` + ``ScriptedAgents``.

    Scripted :class:`acas_marl.policies.Policy` controllers are flown by
    :class:`acas_marl.wrappers.ScriptedAgents`; any other controller (an :class:`SB3Controller`)
    is called once per step on the agent's observation from the env (a batch of one), or, with
    ``use_predict``, through ``model.predict(obs, deterministic=True)`` as a user would (about
    five times slower). Outcomes and episode lengths come from the env's infos and its step
    count; the accumulators from the env's own one-encounter core. Slow: for tests and
    benchmarks.
    """
    from acas_marl.env import AcasParallelEnv
    from acas_marl.wrappers import ScriptedAgents

    t0 = time.perf_counter()
    seeds = np.asarray(seeds, dtype=np.int64)
    n = int(seeds.shape[0])
    ctrl = _normalise_controllers(scenario, controllers)
    base = AcasParallelEnv(scenario)
    names = base.possible_agents
    scripted = {names[i]: c for i, c in ctrl.items() if isinstance(c, Policy)}
    learned = {names[i]: c for i, c in ctrl.items() if not isinstance(c, Policy)}

    def call(agent: str, obs: np.ndarray) -> np.ndarray:
        c = learned[agent]
        if use_predict and isinstance(c, SB3Controller):
            return c.predict_one(obs)
        _, info = base.policy_input(agent)
        return np.asarray(c.act(obs[None], info), dtype=np.float64).reshape(1)

    env = ScriptedAgents(base, policies=scripted)
    N = len(names)
    outcome = np.zeros((n, N), dtype=np.int8)
    steps_out = np.zeros(n, dtype=np.int64)
    acc = np.zeros((n, N, A_T_END + 1 - A_PATH))
    codes = {v: k for k, v in OUTCOME_NAMES.items()}
    for k, s in enumerate(seeds.tolist()):
        obs, _ = env.reset(seed=int(s))
        final: dict[str, int] = {}
        n_steps = 0
        while base.agents:
            actions = {a: call(a, obs[a]) for a in env.agents}
            obs, _, _, _, infos = env.step(actions)
            n_steps += 1
            for a, info in {**infos, **env.scripted_infos}.items():
                if info["outcome"] is not None:
                    final[a] = codes[info["outcome"]]
        for i, a in enumerate(names):
            outcome[k, i] = final.get(a, TIMEOUT)
        steps_out[k] = n_steps
        acc[k] = base.core.S[0, :, A_PATH : A_T_END + 1]
    return EpisodeResults(
        scenario, seeds, outcome, steps_out, acc, wall_s=time.perf_counter() - t0
    )


# --- summaries ----------------------------------------------------------------------------------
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


def _finite(x: float) -> float | None:
    """JSON has no NaN or infinity: they are written as null."""
    return float(x) if math.isfinite(x) else None


def _describe(values: np.ndarray) -> dict[str, float | int | None]:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0, "mean": None, "std": None, "min": None, "p05": None, "median": None,
                "p95": None, "max": None}
    q = np.quantile(v, [0.05, 0.5, 0.95])
    return {
        "n": int(v.size), "mean": float(v.mean()), "std": float(v.std()),
        "min": float(v.min()), "p05": float(q[0]), "median": float(q[1]), "p95": float(q[2]),
        "max": float(v.max()),
    }


def summarize(res: EpisodeResults, worst: int = 10, alpha: float = 0.05) -> dict[str, Any]:
    """The numbers of one run (one policy): outcomes, P(NMAC), loss of separation, metrics."""
    from acas_marl.stats import clopper_pearson

    sc = res.scenario
    i = primary_aircraft(sc)
    n = res.n
    out = res.outcome[:, i]
    counts = {OUTCOME_NAMES[c]: int(np.count_nonzero(out == c)) for c in (GOAL, COLLISION, TIMEOUT)}
    k_nmac = int(np.count_nonzero(res.nmac))
    min_sep = res.metric("min_d_sep", i)
    ds = d_safe(sc, i)
    k_los = int(np.count_nonzero(min_sep < ds))
    goal = out == GOAL
    order = np.argsort(min_sep, kind="stable")[: min(worst, n)]
    worst_rows = [
        {
            "episode": int(e), "seed": int(res.seeds[e]), "outcome": OUTCOME_NAMES[int(out[e])],
            "min_d_sep": _finite(float(min_sep[e])),
            "min_abs_d_cpa": _finite(float(res.metric("min_abs_d_cpa", i)[e])),
            "steps": int(res.steps[e]),
        }
        for e in order
    ]
    lo, hi = clopper_pearson(k_nmac, n, alpha) if n else (0.0, 1.0)
    llo, lhi = clopper_pearson(k_los, n, alpha) if n else (0.0, 1.0)
    return {
        "outcomes": counts,
        "outcomes_pct": {k: (100.0 * v / n if n else None) for k, v in counts.items()},
        "nmac": k_nmac,
        "p_nmac": k_nmac / n if n else None,
        "p_nmac_ci95": [lo, hi],
        "los": k_los,
        "los_rate": k_los / n if n else None,
        "los_rate_ci95": [llo, lhi],
        "min_d_sep": _describe(min_sep),
        "min_abs_d_cpa": _describe(res.metric("min_abs_d_cpa", i)),
        "time_threat": _describe(res.metric("time_threat", i)),
        "goal_path_length": _describe(res.metric("path_length", i)[goal]),
        "goal_time": _describe(res.metric("t_end", i)[goal]),
        "return": _describe(res.metric("return", i)),
        "steps": _describe(res.steps),
        "worst": worst_rows,
        "wall_s": res.wall_s,
        "episodes_per_s": n / res.wall_s if res.wall_s > 0 else None,
    }


def compare(
    policy: EpisodeResults, baseline: EpisodeResults, alpha: float = 0.05
) -> dict[str, Any]:
    """CRR = P(NMAC | policy) / P(NMAC | baseline) with its interval, and the paired counts."""
    from acas_marl.stats import mcnemar_exact, rate_ratio_interval

    if not np.array_equal(policy.seeds, baseline.seeds):
        raise ValueError("policy and baseline must be evaluated on the same seeds")
    n = policy.n
    k1 = int(np.count_nonzero(policy.nmac))
    k2 = int(np.count_nonzero(baseline.nmac))
    crr, lo, hi = rate_ratio_interval(k1, n, k2, n, alpha) if n else (math.nan, 0.0, math.inf)
    mc = mcnemar_exact(policy.nmac, baseline.nmac)
    return {
        "crr": _finite(crr),
        "crr_ci95": [_finite(lo), _finite(hi)],
        "crr_method": (
            "conditional binomial (exact Clopper-Pearson interval of k_policy given "
            "k_policy + k_baseline, mapped to the rate ratio); the two runs are treated as "
            "independent samples, which is conservative under the positive correlation of "
            "common random numbers; null = undefined (0 baseline NMACs) or unbounded"
        ),
        "paired_nmac": {
            "both": mc.both, "policy_only": mc.only_first, "baseline_only": mc.only_second,
            "mcnemar_exact_p": mc.p_value,
        },
    }


CSV_FIELDS: tuple[str, ...] = (
    "run", "episode", "seed", "outcome", "nmac", "steps", "t_end", "path_length", "min_d_sep",
    "min_abs_d_cpa", "time_threat", "cost_sum", "return",
)
_PER_AIRCRAFT = ("outcome", "path_length", "min_d_sep", "min_abs_d_cpa", "time_threat",
                 "cost_sum", "return", "t_end")


def _extra_aircraft(scenario: Scenario) -> list[int]:
    """Aircraft with their own columns in episodes.csv: every other one that has a goal or
    learns (scripted traffic without a goal, like the paper's, adds nothing of its own)."""
    i0 = primary_aircraft(scenario)
    return [
        i for i, ac in enumerate(scenario.aircraft)
        if i != i0 and (ac.goal is not None or ac.control == "learn")
    ]


def csv_header(scenario: Scenario) -> list[str]:
    """Columns of episodes.csv: the primary aircraft's, then ``<agent>.<field>`` of the other
    aircraft with a goal or a learning controller (cooperative scenarios)."""
    cols = list(CSV_FIELDS)
    for i in _extra_aircraft(scenario):
        cols += [f"{scenario.aircraft[i].name}.{f}" for f in _PER_AIRCRAFT]
    return cols


def write_episodes_csv(path: Path, runs: Mapping[str, EpisodeResults]) -> None:
    """One row per episode per run (floats written exactly, ``repr``-style; inf as ``inf``)."""
    first = next(iter(runs.values()))
    sc = first.scenario
    i0 = primary_aircraft(sc)
    extra = _extra_aircraft(sc)
    fi = {f: ACCUMULATOR_FIELDS.index(f) for f in ACCUMULATOR_FIELDS}
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(csv_header(sc))
        for name, res in runs.items():
            n = res.n
            names = np.array([OUTCOME_NAMES.get(c, "timeout") for c in range(4)])
            outc = np.clip(res.outcome, 0, 3)
            cols: list[list[Any]] = [
                [name] * n, list(range(n)), res.seeds.tolist(), names[outc[:, i0]].tolist(),
                res.nmac.astype(int).tolist(), res.steps.tolist(),
            ]
            cols += [res.acc[:, i0, fi[k]].tolist() for k in CSV_FIELDS[6:]]
            for i in extra:
                cols.append(names[outc[:, i]].tolist())
                cols += [res.acc[:, i, fi[k]].tolist() for k in _PER_AIRCRAFT[1:]]
            w.writerows(zip(*cols, strict=True))


def write_trajectories(path: Path, runs: Mapping[str, EpisodeResults]) -> None:
    """The recorded per-step fields of each run in one compressed .npz.

    Keys: ``<run>`` (K, L, N, F) float32 (NaN after an episode ends), ``<run>_seeds``,
    ``<run>_outcome`` (K, N) status codes, ``fields``, ``agents``, ``stride``, ``dt``.
    """
    first = next(iter(runs.values()))
    sc = first.scenario
    arrays: dict[str, Any] = {
        "fields": np.array(TRAJECTORY_FIELDS),
        "agents": np.array(sc.agents),
        "stride": np.array(first.traj_stride),
        "dt": np.array(sc.dt),
        "primary": np.array(primary_aircraft(sc)),
        "d_safe": np.array(d_safe(sc, primary_aircraft(sc))),
        "r_nmac": np.array(sum(sorted(a.r_collision for a in sc.aircraft)[:2])),
    }
    for name, res in runs.items():
        if res.trajectories is None:
            continue
        K = res.trajectories.shape[0]
        arrays[name] = res.trajectories
        arrays[f"{name}_seeds"] = res.seeds[:K]
        arrays[f"{name}_outcome"] = res.outcome[:K]
    np.savez_compressed(path, **arrays)


def _fmt_ci(lo: float | None, hi: float | None, pct: bool = True) -> str:
    def f(x: float | None) -> str:
        if x is None:
            return "inf"
        return f"{100 * x:.3g} %" if pct else f"{x:.3g}"

    return f"[{f(lo)}, {f(hi)}]"


def format_report(summary: Mapping[str, Any]) -> str:
    """The outcome table and the headline numbers, as printed by ``acas-marl evaluate``."""
    runs = [(k, summary[k]) for k in ("policy", "baseline") if k in summary]
    n = summary["episodes"]
    lines = [
        f"scenario {summary['scenario']!r}, {n} encounters (seed {summary['seed']}), "
        f"policy {summary['policy_name']}, the same encounters for both runs",
        "",
        f"{'outcome':<12}" + "".join(f"{name:>22}" for name, _ in runs),
    ]
    for key in ("goal", "collision", "timeout"):
        cells = "".join(
            f"{s['outcomes'][key]:>12d} ({s['outcomes_pct'][key]:6.2f} %)" for _, s in runs
        )
        lines.append(f"{key.upper():<12}{cells}")
    lines.append("")

    def row(label: str, fn: Callable[[Mapping[str, Any]], str]) -> None:
        lines.append(f"{label:<34}" + "".join(f"{fn(s):>26}" for _, s in runs))

    row("P(NMAC)", lambda s: f"{100 * s['p_nmac']:.4g} %")
    row("  95 % Clopper-Pearson", lambda s: _fmt_ci(*s["p_nmac_ci95"]))
    los = f"loss of separation (< {summary['d_safe']:.4g} m)"
    row(los, lambda s: f"{100 * s['los_rate']:.4g} %")
    row("  95 % Clopper-Pearson", lambda s: _fmt_ci(*s["los_rate_ci95"]))

    def stat(key: str, unit: str, q: str = "median") -> Callable[[Mapping[str, Any]], str]:
        def f(s: Mapping[str, Any]) -> str:
            d = s[key]
            if d["n"] == 0:
                return "-"
            return f"{d['min']:.3g} / {d[q]:.3g} / {d['mean']:.3g} {unit}"

        return f

    lines.append("")
    lines.append(f"{'(min / median / mean)':<34}")
    row("min separation d_sep", stat("min_d_sep", "m"))
    row("min |d_cpa| while closing", stat("min_abs_d_cpa", "m"))
    row("time to safety (v_closing < 0)", stat("time_threat", "s"))
    row("path length, GOAL episodes", stat("goal_path_length", "m"))
    row("time, GOAL episodes", stat("goal_time", "s"))
    crr = summary["crr"]
    lo, hi = summary["crr_ci95"]
    lines.append("")
    lines.append(
        "CRR = P(NMAC|policy) / P(NMAC|baseline) = "
        + ("undefined (no baseline NMAC)" if crr is None else f"{crr:.4g}")
        + f", 95 % interval {_fmt_ci(lo, hi, pct=False)} (conditional binomial)"
    )
    pn = summary["paired_nmac"]
    lines.append(
        f"paired NMACs: both {pn['both']}, policy only {pn['policy_only']}, baseline only "
        f"{pn['baseline_only']} (exact McNemar p = {pn['mcnemar_exact_p']:.3g})"
    )
    if "policy" in summary and summary["policy"]["worst"]:
        lines.append("")
        replay = summary.get("replay", "acas-marl render --seed SEED")
        lines.append(f"worst encounters of the policy (smallest separation); replay one with "
                     f"`{replay}`:")
        lines.append(f"  {'episode':>8} {'seed':>20} {'outcome':>10} {'min d_sep':>10}")
        for w in summary["policy"]["worst"][:5]:
            sep = "inf" if w["min_d_sep"] is None else f"{w['min_d_sep']:.2f}"
            lines.append(f"  {w['episode']:>8d} {w['seed']:>20d} {w['outcome']:>10} {sep:>8} m")
    return "\n".join(lines)


# --- the command ------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", required=True,
                        help="SB3 model .zip (or a training run directory), 'pretrained' (the "
                             "policy shipped with acas_marl) or 'baseline' (straight flight)")
    parser.add_argument("--episodes", type=int, default=1000,
                        help="Monte-Carlo encounters per run (default 1000)")
    parser.add_argument("--seed", type=int, default=0,
                        help="evaluation seed: episode k resets with seed 10^9 (1 + SEED) + k "
                             "(default 0)")
    parser.add_argument("--out", default=None,
                        help="output directory for summary.json, episodes.csv and "
                             "trajectories.npz (default: print only)")
    parser.add_argument("--scenario", default=None,
                        help="scenario name or YAML path (default: the scenario.yaml beside the "
                             "policy if there is one, else paper)")
    parser.add_argument("--batch", type=int, default=4096,
                        help="encounters simulated at once (default 4096)")
    parser.add_argument("--trajectories", type=int, default=1000,
                        help="record the per-step tracks of the first K episodes of each run "
                             "for the plots (default 1000; 0: none)")
    parser.add_argument("--trajectory-stride", type=int, default=5,
                        help="record every n-th step of those tracks (default 5)")
    parser.add_argument("--worst", type=int, default=10,
                        help="worst encounters listed in summary.json (default 10)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def resolve_policy_arg(arg: str) -> tuple[str, Path | None]:
    """(kind, path): kind is 'baseline', 'pretrained' or 'file'."""
    if arg == "baseline":
        return "baseline", None
    if arg == "pretrained":
        try:
            from acas_marl import pretrained
        except ImportError as exc:  # pragma: no cover
            raise UserError(f"the pretrained policy is not available ({exc})") from None
        get = getattr(pretrained, "path", None)
        if get is None:
            raise UserError("this acas_marl build ships no pretrained policy "
                            "(acas_marl.pretrained.path is missing)")
        try:
            p = Path(get())
        except (FileNotFoundError, OSError, RuntimeError, ValueError) as exc:
            raise UserError(f"the pretrained policy is not available: {exc}") from None
        if not p.is_file():
            raise UserError(f"the pretrained policy file {str(p)!r} is missing from this install")
        return "pretrained", p
    p = Path(arg)
    if p.is_dir():
        for name in ("best_model.zip", "final_model.zip"):
            if (p / name).is_file():
                return "file", p / name
        raise UserError(f"--policy {arg}: directory has no best_model.zip or final_model.zip")
    return "file", p


def resolve_scenario_arg(arg: str | None, policy_path: Path | None) -> tuple[Scenario, str]:
    """The scenario to evaluate ``policy_path`` on, and how it was named.

    ``--scenario`` wins. Without it, the policy's own record decides: ``NAME.yaml`` beside
    ``NAME.zip`` or the ``scenario.yaml`` of its training run directory; else the ``scenario``,
    ``env_kwargs`` (top level or under ``hyperparams``) and ``heading_encoding`` recorded in
    ``NAME.json`` (a shipped policy) or the run's ``config.json``; else the paper scenario.
    The observation size is checked when the policy loads, but a policy trained at another
    ``dt`` has the same observation size: the record is what keeps the two apart.
    """
    encoding: str | None = None
    env_kwargs: Any = None
    if arg is None and policy_path is not None:
        for cand in (policy_path.with_suffix(".yaml"), policy_path.parent / "scenario.yaml"):
            if cand.is_file():
                arg = str(cand)
                break
        else:
            for rec in (policy_path.with_suffix(".json"), policy_path.parent / "config.json"):
                if rec.is_file():
                    try:
                        meta = json.loads(rec.read_text())
                    except (OSError, ValueError):
                        continue
                    if not isinstance(meta, dict):
                        continue
                    found = meta.get("scenario")
                    if isinstance(found, dict):  # e.g. {"name": ..., "heading_encoding": ...}
                        encoding = found.get("heading_encoding")
                        found = found.get("name") or found.get("scenario")
                    if isinstance(found, str):
                        arg = found
                    encoding = meta.get("heading_encoding", encoding)
                    hp = meta.get("hyperparams")
                    env_kwargs = meta.get(
                        "env_kwargs", hp.get("env_kwargs") if isinstance(hp, dict) else None
                    )
                    break
    name = arg if arg is not None else "paper"
    try:
        sc = resolve_scenario(name)
    except UserError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"--scenario {name}: {exc}") from None
    if env_kwargs is not None:  # e.g. dt and the heading encoding the policy was trained with
        from acas_marl.training import apply_env_kwargs

        sc = apply_env_kwargs(sc, env_kwargs, where=f"env_kwargs recorded beside {policy_path}")
    if encoding in ("paper", "sincos") and encoding != sc.observation.heading_encoding:
        from dataclasses import replace

        enc: Literal["paper", "sincos"] = "sincos" if encoding == "sincos" else "paper"
        sc = sc.with_overrides(observation=replace(sc.observation, heading_encoding=enc))
    return sc, name


def run(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(1)
    from acas_marl.seeding import EVAL_SEED_BASE, eval_seeds

    if args.episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {args.episodes}")
    if args.batch < 1:
        raise UserError(f"--batch must be >= 1, got {args.batch}")
    if args.trajectories < 0 or args.trajectory_stride < 1:
        raise UserError("--trajectories must be >= 0 and --trajectory-stride >= 1")
    kind, ppath = resolve_policy_arg(args.policy)
    sc, sc_name = resolve_scenario_arg(args.scenario, ppath)
    if not any(ac.control == "learn" for ac in sc.aircraft):
        raise UserError(f"scenario {sc_name!r} has no learning aircraft to evaluate")
    try:
        seeds = eval_seeds(args.seed, args.episodes)
    except ValueError as exc:
        raise UserError(f"--seed/--episodes: {exc}") from None
    out_dir = Path(args.out) if args.out is not None else None
    if out_dir is not None:
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--out {args.out}: cannot create the directory ({exc})") from None
    runs: dict[str, dict[int, Controller]] = {}
    if kind == "baseline":
        policy_name = "baseline"
    else:
        assert ppath is not None
        ctrl = load_policy(ppath, sc)
        policy_name = "pretrained" if kind == "pretrained" else str(ppath)
        runs["policy"] = policy_controllers(sc, ctrl)
    runs["baseline"] = baseline_controllers(sc)
    results: dict[str, EpisodeResults] = {}
    from tqdm import tqdm

    init = encounters(sc, seeds)

    for name, ctrls in runs.items():
        with tqdm(total=args.episodes, desc=name, unit="ep", disable=args.no_progress,
                  dynamic_ncols=True, smoothing=0.1, file=sys.stderr) as bar:
            results[name] = run_batched(
                sc, seeds, ctrls, batch=args.batch, record=args.trajectories,
                record_stride=args.trajectory_stride, progress=bar.update,
                initial_states=init,
            )
    if "policy" not in results:  # --policy baseline: the policy is the baseline
        results["policy"] = results["baseline"]
    i0 = primary_aircraft(sc)
    summary: dict[str, Any] = {
        "scenario": sc.name,
        "scenario_arg": sc_name,
        "heading_encoding": sc.observation.heading_encoding,
        "episodes": args.episodes,
        "seed": args.seed,
        "seeds": f"{EVAL_SEED_BASE} * (1 + seed) + k, k = 0 .. episodes - 1",
        "policy_name": policy_name,
        "replay": shlex.join(
            ["acas-marl", "render", "--policy", args.policy]
            + ([] if args.scenario is None else ["--scenario", args.scenario])
        ) + " --seed SEED --out encounter.gif",
        "policy_path": None if ppath is None else str(ppath),
        "batch": args.batch,
        "primary_aircraft": sc.aircraft[i0].name,
        "d_safe": d_safe(sc, i0),
        "policy": summarize(results["policy"], worst=args.worst),
        "baseline": summarize(results["baseline"], worst=args.worst),
    }
    summary.update(compare(results["policy"], results["baseline"]))
    if len(sc.learning_agents) > 1:  # every aircraft: acas_marl.marl_eval
        from acas_marl.marl_eval import format_per_aircraft, per_aircraft_summary

        summary["per_aircraft"] = per_aircraft_summary(results["policy"], results["baseline"])
    summary["wall_s"] = sum(r.wall_s for k, r in results.items() if k in runs)
    print(format_report(summary))
    if "per_aircraft" in summary:
        print(format_per_aircraft(summary["per_aircraft"]))
    if out_dir is not None:
        written = {k: results[k] for k in ("policy", "baseline")}
        if kind == "baseline":
            written = {"baseline": results["baseline"]}
        with open(out_dir / "summary.json", "w") as f:
            json.dump(summary, f, indent=2, allow_nan=False)
            f.write("\n")
        write_episodes_csv(out_dir / "episodes.csv", written)
        if args.trajectories > 0:
            write_trajectories(out_dir / "trajectories.npz", written)
        print(f"\nwrote {out_dir / 'summary.json'}, episodes.csv"
              + (", trajectories.npz" if args.trajectories > 0 else ""))
    return 0

