"""acas_marl benchmarks: every figure a ratio against a baseline measured in the same run.

    python benchmarks/run.py                  # all sections, default budgets (a few minutes)
    python benchmarks/run.py --write-docs     # ... and write the table to docs/performance.md
    python benchmarks/run.py --quick          # tiny budgets: checks that everything runs
    python benchmarks/run.py --sections ab --repeats 7 --scale 3   # longer, selected sections

Sections:
  (a) PettingZoo parallel env steps/s on one core vs a minimal hand-written env of the same
      dynamics (benchmarks/baselines.py), and the single-agent Gymnasium env beside them.
  (b) batched core encounter-steps/s, straight flight, 4,096 encounters, vs plain numpy.
  (c) evaluation episodes/s: one encounter at a time (``acas_marl.evaluation.run_reference``)
      vs batched (``run_batched``), for the scripted baseline and an SB3 policy.
  (d) PPO training fps: 8 DummyVecEnv envs of the gym env vs BatchedVecEnv (8 and 64 envs) vs
      SB3 on a trivial env of the same spaces.
  (e) the whole evaluation of a policy and its baseline (``acas-marl evaluate``'s work: the
      encounters drawn, both runs, the summaries) on 10^6 encounters, encounter-steps/s with one
      worker and with every core, vs section (b)'s plain-numpy straight flight.

Every figure is the median of ``--repeats`` repeats (the machines are shared and noisy); the
table also gives the spread (min-max). Timing never decides a test; tests/test_benchmarks.py
only checks that ``--quick`` runs.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import baselines  # noqa: E402

import acas_marl  # noqa: E402

ISSUE_QUOTES = {
    "minimal": "~140,000 steps/s",
    "authors": "~14,000 steps/s for the authors' implementation",
    "numpy": "~4,700,000 encounter-steps/s",
}


@dataclass
class Row:
    section: str
    name: str
    values: list[float]
    unit: str
    baseline: str | None = None  # name of the row this one is a ratio against
    target: str = ""
    met: bool | None = None

    @property
    def median(self) -> float:
        return statistics.median(self.values)

    def spread(self) -> str:
        if len(self.values) < 2:
            return ""
        return f"{_fmt(min(self.values))}-{_fmt(max(self.values))}"


def _fmt(x: float) -> str:
    if x >= 100:
        return f"{x:,.0f}"
    if x >= 10:
        return f"{x:,.1f}"
    return f"{x:,.2f}"


def repeat(fn: Callable[[], float], repeats: int) -> list[float]:
    return [fn() for _ in range(repeats)]


def interleaved(fns: list[Callable[[], Any]], repeats: int) -> list[list[Any]]:
    """Run ``fns`` in turn, ``repeats`` rounds, so that load from other processes hits all
    of them alike; the results of each function, in order."""
    out: list[list[Any]] = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            out[k].append(fn())
    return out


# --- (a) parallel env ------------------------------------------------------------------------
def _env_rate(env: Any, actions: dict[str, Any], seconds: float, seed0: int) -> float:
    steps = 0
    seed = seed0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        env.reset(seed=seed)
        seed += 1
        while env.agents:
            env.step(actions)
            steps += 1
        if time.perf_counter() >= deadline:
            break
    return steps / (time.perf_counter() - t0)


def _gym_rate(env: Any, action: np.ndarray, seconds: float, seed0: int) -> float:
    steps = 0
    seed = seed0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        env.reset(seed=seed)
        seed += 1
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(action)
            done = term or trunc
            steps += 1
        if time.perf_counter() >= deadline:
            break
    return steps / (time.perf_counter() - t0)


def section_a(cfg: argparse.Namespace) -> list[Row]:
    sec = "(a) parallel env, one core"
    ours = acas_marl.parallel_env("paper")
    minimal = baselines.MinimalEnv()
    zero = np.zeros(1, dtype=np.float32)  # preallocated: Box.sample() per step costs ~19 us
    actions = {a: zero for a in ours.possible_agents}
    _env_rate(ours, actions, 0.05, 0)  # warm-up (numba cache load)
    _env_rate(minimal, actions, 0.05, 0)
    sec_s = cfg.seconds
    fns: list[Callable[[], float]] = [
        lambda: _env_rate(minimal, actions, sec_s, 1000),
        lambda: _env_rate(ours, actions, sec_s, 1000),
    ]
    gym_env: Any = None
    try:
        from acas_marl.envs.single_agent import AcasGymEnv
    except ImportError:
        print("  (a) acas_marl.envs.single_agent not found: gym env row skipped")
    else:
        gym_env = AcasGymEnv("paper")
        _gym_rate(gym_env, zero, 0.05, 0)
        fns.append(lambda: _gym_rate(gym_env, zero, sec_s, 1000))
    results = interleaved(fns, cfg.repeats)
    r_min, r_ours = results[0], results[1]
    rows = [
        Row(sec, "minimal hand-written env (plain Python)", r_min, "steps/s"),
        Row(
            sec,
            "acas_marl.parallel_env (paper)",
            r_ours,
            "steps/s",
            "minimal hand-written env (plain Python)",
            ">= 50,000 steps/s",
        ),
    ]
    rows[1].met = rows[1].median >= 50_000
    if gym_env is not None:
        rows.append(
            Row(
                sec,
                "AcasGymEnv (ownship learns, traffic scripted)",
                results[2],
                "steps/s",
                "minimal hand-written env (plain Python)",
            )
        )
    return rows


# --- (b) batched core ------------------------------------------------------------------------
def _encounters(n: int, seed: int = 0) -> np.ndarray:
    from gymnasium.utils import seeding

    sc = acas_marl.paper()
    return np.stack([sc.sample_encounter(seeding.np_random(seed + k)[0]) for k in range(n)])


def _core_rate(core: Any, init: np.ndarray, steps: int) -> float:
    actions = np.zeros((core.n_encounters, core.n_aircraft))
    core.reset(init)
    t0 = time.perf_counter()
    for _ in range(steps):
        core.step(actions)
    dt = time.perf_counter() - t0
    return float(core.steps.sum()) / dt  # live encounter-steps only


def _numpy_rate(batch: baselines.NumpyBatch, init: np.ndarray, steps: int) -> float:
    actions = np.zeros((batch.n, 2))
    batch.reset(init)
    t0 = time.perf_counter()
    for _ in range(steps):
        batch.step(actions)
    dt = time.perf_counter() - t0
    return float(batch.steps.sum()) / dt


def section_b(cfg: argparse.Namespace) -> list[Row]:
    from acas_marl.sim.core import Core

    sec = f"(b) batched core, {cfg.encounters:,} encounters, straight flight"
    worst = baselines.check_against_core(n=16 if cfg.quick else 64, steps=700)
    print(f"  (b) baselines agree with the core: max |difference| {worst:.2g}")
    init = _encounters(cfg.encounters)
    core = Core(acas_marl.paper(), cfg.encounters)
    batch = baselines.NumpyBatch(cfg.encounters)
    _core_rate(core, init, 2)
    _numpy_rate(batch, init, 2)
    n = cfg.core_steps
    r_np, r_core = interleaved(
        [lambda: _numpy_rate(batch, init, n), lambda: _core_rate(core, init, n)], cfg.repeats
    )
    rows = [
        Row(sec, "plain numpy, same dynamics", r_np, "enc-steps/s"),
        Row(
            sec,
            "acas_marl.sim.core.Core",
            r_core,
            "enc-steps/s",
            "plain numpy, same dynamics",
            ">= 5,000,000 enc-steps/s",
        ),
    ]
    rows[1].met = rows[1].median >= 5_000_000
    return rows


# --- (c) evaluation --------------------------------------------------------------------------
def _sb3_controller(ev: Any) -> tuple[Any, str, Any]:
    """The pretrained policy and the scenario it was trained on (its record beside it) if one
    ships, else an untrained PPO MlpPolicy (same network) on the paper scenario."""
    from stable_baselines3 import PPO

    from acas_marl import pretrained
    from acas_marl.envs.vec_env import BatchedVecEnv

    if "paper" in pretrained.available():
        from acas_marl.run_record import resolve_policy

        path = pretrained.path("paper")
        sc = resolve_policy("pretrained").scenario or acas_marl.paper()
        return ev.load_policy(path, sc), "pretrained (paper)", sc
    sc = acas_marl.paper()
    model = PPO("MlpPolicy", BatchedVecEnv(sc, 1), seed=0, device="cpu")
    return ev.SB3Controller(model, "untrained"), "untrained PPO MlpPolicy (default network)", sc


def section_c(cfg: argparse.Namespace) -> list[Row]:
    try:
        import acas_marl.evaluation as ev

        needed = (
            "run_batched",
            "run_reference",
            "baseline_controllers",
            "policy_controllers",
            "SB3Controller",
            "load_policy",
        )
        missing = [n for n in needed if not hasattr(ev, n)]
        if missing:
            raise ImportError(f"acas_marl.evaluation lacks {missing}")
    except ImportError as exc:
        print(f"  (c) skipped: {exc}")
        return []
    ctrl, label, sc = _sb3_controller(ev)
    rows: list[Row] = []
    for who, controllers, n_ref in (
        ("baseline (straight flight)", ev.baseline_controllers(sc), cfg.ref_episodes * 4),
        (f"SB3 policy: {label}", ev.policy_controllers(sc, ctrl), cfg.ref_episodes),
    ):
        sec = f"(c) evaluation at dt = {sc.dt:g} s, {who}"
        n_bat = cfg.batched_episodes
        seeds_ref = np.arange(n_ref)
        seeds_bat = np.arange(n_bat)

        def ref(seeds: np.ndarray = seeds_ref, c: Any = controllers) -> float:
            t0 = time.perf_counter()
            ev.run_reference(sc, seeds, c)
            return len(seeds) / (time.perf_counter() - t0)

        def bat(seeds: np.ndarray = seeds_bat, c: Any = controllers) -> float:
            t0 = time.perf_counter()
            ev.run_batched(sc, seeds, c, batch=min(cfg.encounters, len(seeds)))
            return len(seeds) / (time.perf_counter() - t0)

        ev.run_batched(sc, seeds_bat[:8], controllers, batch=8)  # warm-up
        one = Row(
            sec,
            "one encounter at a time (run_reference)",
            repeat(ref, cfg.heavy_repeats),
            "episodes/s",
        )
        many = Row(
            sec,
            f"batched, {min(cfg.encounters, n_bat):,} at once (run_batched)",
            repeat(bat, cfg.heavy_repeats),
            "episodes/s",
            one.name,
        )
        for row in (one, many):
            row.target = f"100,000 episodes in {100_000 / row.median:,.0f} s"
        rows += [one, many]
    if cfg.cli_episodes:
        rows += _evaluate_cli(cfg, rows)
    return rows


def _evaluate_cli(cfg: argparse.Namespace, rows: list[Row]) -> list[Row]:
    """Wall time of ``acas-marl evaluate --policy P --episodes N`` (policy and baseline runs)."""
    import subprocess

    n = cfg.cli_episodes
    cmd = [
        sys.executable,
        "-m",
        "acas_marl.cli",
        "evaluate",
        "--policy",
        cfg.cli_policy,
        "--episodes",
        str(n),
        "--no-progress",
    ]
    shown = f"acas-marl evaluate --policy {cfg.cli_policy} --episodes {n:,}"
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["(no output)"]
        print(f"  (c) `{shown}` failed (exit {proc.returncode}): {tail[0]}")
        return []
    # the one-encounter path's time for the same work: policy run + baseline run, from (c)
    ref = [r.median for r in rows if r.name.startswith("one encounter")]
    one = sum(n / rate for rate in ref)
    row = Row("(c) evaluation CLI", f"`{shown}` (policy + baseline)", [wall], "s wall")
    row.target = f"<= 90 s; one-encounter path: ~{one:,.0f} s (projected from (c))"
    row.met = wall <= 90.0
    return [row]


# --- (e) the whole evaluation ----------------------------------------------------------------
def _evaluation_rate(ev: Any, sc: Any, ctrl: Any, seeds: np.ndarray, workers: int,
                     batch: int | None = None) -> float:
    """Encounter-steps/s of what ``acas-marl evaluate`` computes: the encounters drawn, the
    policy's and the baseline's runs on them (each with evaluate's default batch unless
    ``batch`` is given), both summaries and the comparison."""
    from acas_marl.evaluation.workers import encounters_parallel, run_parallel

    t0 = time.perf_counter()
    init = encounters_parallel(sc, seeds, workers)
    runs = [run_parallel(sc, seeds, c, workers=workers, batch=batch, initial_states=init)
            for c in (ev.policy_controllers(sc, ctrl), ev.baseline_controllers(sc))]
    ev.compare(runs[0], runs[1])
    for r in runs:
        ev.summarize(r)
    dt = time.perf_counter() - t0
    return float(sum(int(r.steps.sum()) for r in runs)) / dt


def section_e(cfg: argparse.Namespace) -> list[Row]:
    import torch

    import acas_marl.evaluation as ev
    from acas_marl.evaluation.workers import default_workers

    torch.set_num_threads(1)
    ctrl, label, sc = _sb3_controller(ev)
    n = cfg.eval_episodes
    seeds = np.arange(10**9, 10**9 + n)
    cores = default_workers()
    sec = (f"(e) evaluation of {label} and the baseline, {n:,} encounters at dt = {sc.dt:g} s "
           "(encounters drawn, both runs, summaries)")
    init = _encounters(cfg.encounters)
    batch = baselines.NumpyBatch(cfg.encounters)
    _numpy_rate(batch, init, 2)
    _evaluation_rate(ev, sc, ctrl, seeds[: 2 * cfg.encounters], 1)  # warm-up
    fns: list[Callable[[], float]] = [lambda: _numpy_rate(batch, init, cfg.core_steps)]
    names = ["plain numpy straight flight (section (b)'s baseline)"]
    for w in sorted({1, cores}):
        fns.append(lambda w=w: _evaluation_rate(ev, sc, ctrl, seeds, w))
        names.append(f"evaluate, {w} worker{'s' if w > 1 else ''}")
    res = interleaved(fns, cfg.heavy_repeats)
    rows = [Row(sec, names[0], res[0], "enc-steps/s")]
    for name, vals in zip(names[1:], res[1:], strict=True):
        row = Row(sec, name, vals, "enc-steps/s", names[0], ">= 2x plain numpy")
        rows.append(row)
    base = rows[0].median
    for row in rows[1:]:
        row.met = row.median >= 2.0 * base
    return rows


# --- (d) PPO training ------------------------------------------------------------------------
class _TrivialEnv:
    """Constant observation, zero reward, episodes of ``length`` steps: SB3's own cost."""

    def __new__(cls, observation_space: Any, length: int) -> Any:
        import gymnasium
        from gymnasium import spaces

        class TrivialEnv(gymnasium.Env):
            def __init__(self) -> None:
                self.observation_space = observation_space
                self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
                self._obs = ((observation_space.low + observation_space.high) / 2).astype(
                    np.float32
                )
                self._t = 0

            def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
                super().reset(seed=seed)
                self._t = 0
                return self._obs.copy(), {}

            def step(self, action: Any) -> Any:
                self._t += 1
                return self._obs.copy(), 0.0, False, self._t >= length, {}

        return TrivialEnv()


def _ppo_rates(
    make_env: Callable[[], Any], n_steps: int, cfg: argparse.Namespace
) -> tuple[float, float]:
    """(overall learn() fps, rollout-collection fps) of one short PPO run."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    class RolloutTimer(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.t = 0.0
            self.t0 = 0.0

        def _on_rollout_start(self) -> None:
            self.t0 = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.t += time.perf_counter() - self.t0

        def _on_step(self) -> bool:
            return True

    env = make_env()
    kwargs: dict[str, Any] = {}
    if cfg.quick:
        kwargs = {"batch_size": 64, "n_epochs": 1}
    model = PPO("MlpPolicy", env, n_steps=n_steps, seed=0, device="cpu", verbose=0, **kwargs)
    total = n_steps * env.num_envs * cfg.ppo_iterations
    timer = RolloutTimer()
    t0 = time.perf_counter()
    model.learn(total, callback=timer)
    wall = time.perf_counter() - t0
    env.close()
    return model.num_timesteps / wall, model.num_timesteps / timer.t


def section_d(cfg: argparse.Namespace) -> list[Row]:
    import torch
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from acas_marl.envs.vec_env import BatchedVecEnv

    torch.set_num_threads(1)
    try:
        from acas_marl.envs.single_agent import AcasGymEnv
    except ImportError:
        print("  (d) acas_marl.envs.single_agent not found: section skipped")
        return []
    rollout = cfg.rollout  # samples per PPO iteration, the same for every configuration
    space = AcasGymEnv("paper").observation_space

    def dummy(n: int, make: Callable[[], Any]) -> Callable[[], Any]:
        return lambda: DummyVecEnv([lambda: Monitor(make()) for _ in range(n)])

    length = acas_marl.paper().max_steps
    configs: list[tuple[str, Callable[[], Any], int]] = [
        (
            "SB3 on a trivial env of the same spaces, DummyVecEnv x 8",
            dummy(8, lambda: _TrivialEnv(space, length)),
            8,
        ),
        ("AcasGymEnv, DummyVecEnv x 8", dummy(8, lambda: AcasGymEnv("paper")), 8),
        ("BatchedVecEnv x 8", lambda: BatchedVecEnv("paper", 8, seed=0), 8),
        ("BatchedVecEnv x 64", lambda: BatchedVecEnv("paper", 64, seed=0), 64),
    ]
    sec = f"(d) PPO ({cfg.ppo_iterations} x {rollout:,} samples, torch 1 thread)"

    def ppo(make: Callable[[], Any], n: int) -> Callable[[], tuple[float, float]]:
        return lambda: _ppo_rates(make, max(1, rollout // n), cfg)

    runs = interleaved([ppo(make, n) for _, make, n in configs], cfg.heavy_repeats)
    out = {
        name: ([r[0] for r in res], [r[1] for r in res])
        for (name, _, _), res in zip(configs, runs, strict=True)
    }
    dummy8 = "AcasGymEnv, DummyVecEnv x 8"
    rows: list[Row] = []
    for kind, pos in (("learn() fps", 0), ("rollout fps", 1)):
        for name, _, _ in configs:
            base = None if name == dummy8 else f"AcasGymEnv, DummyVecEnv x 8: {kind}"
            row = Row(sec, f"{name}: {kind}", out[name][pos], "steps/s", base)
            if name == "BatchedVecEnv x 8" and pos == 0:
                row.target = ">= DummyVecEnv x 8"
                row.met = row.median >= statistics.median(out[dummy8][0])
            rows.append(row)
    return rows


# --- report ----------------------------------------------------------------------------------
def table(rows: list[Row]) -> str:
    by_name = {(r.section, r.name): r for r in rows}
    lines = [
        "| Section | Measurement | Median | Spread | Unit | Ratio | vs | Target |",
        "|---|---|---:|---:|---|---:|---|---|",
    ]
    for r in rows:
        ratio = ""
        vs = ""
        if r.baseline is not None:
            base = by_name.get((r.section, r.baseline))
            if base is not None:
                ratio = f"{r.median / base.median:.2f}x"
                vs = r.baseline
        target = r.target
        if r.met is not None:
            target += " — met" if r.met else " — NOT met"
        lines.append(
            f"| {r.section} | {r.name} | {_fmt(r.median)} | {r.spread()} | {r.unit} | {ratio} "
            f"| {vs} | {target} |"
        )
    return "\n".join(lines)


def machine() -> dict[str, str]:
    import gymnasium
    import numba
    import stable_baselines3
    import torch

    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        avail = len(os.sched_getaffinity(0))
    except AttributeError:
        avail = os.cpu_count() or 0
    return {
        "date (UTC)": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M"),
        "CPU": cpu,
        "cores": f"{os.cpu_count()} ({avail} available to this process)",
        "OS": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__
        + (" (JIT disabled)" if os.environ.get("NUMBA_DISABLE_JIT") == "1" else ""),
        "torch": torch.__version__,
        "stable-baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "acas_marl": acas_marl.__version__,
    }


def _load() -> str:
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except OSError:
        return "unknown"


def write_docs(path: Path, rows: list[Row], cfg: argparse.Namespace, command: str) -> None:
    info = machine()
    info["load average (1 min), start / end of run"] = f"{cfg.load_start} / {_load()}"
    lines = [
        "# Performance",
        "",
        f"Written by `{command}` (benchmarks/run.py); rerun it to refresh this file.",
        "Every figure is the median of the repeats of that run, with the spread (min-max); ratios",
        "are against baselines measured in the same run on the same machine. The machines are",
        "shared: the load average below says how busy this one was (above the core count,",
        "other processes were competing for the CPUs and every figure is pessimistic).",
        "",
        "## Machine",
        "",
        *[f"- {k}: {v}" for k, v in info.items()],
        f"- budgets: repeats {cfg.repeats} ((a), (b)) / {cfg.heavy_repeats} ((c), (d), (e)), "
        f"{cfg.seconds:g} s per env repeat, "
        f"{cfg.core_steps} core steps, {cfg.encounters:,} encounters, {cfg.ref_episodes} / "
        f"{cfg.batched_episodes:,} evaluation episodes, PPO {cfg.ppo_iterations} x "
        f"{cfg.rollout:,} samples",
        "",
        "## Results",
        "",
        table(rows),
        "",
        "## What is measured",
        "",
        '- **(a)** `acas_marl.parallel_env("paper")` stepped with preallocated zero actions',
        "  (both aircraft fly straight), episodes reset with consecutive seeds, resets included,",
        "  single-threaded. The baseline is `benchmarks/baselines.py:MinimalEnv`, the same",
        "  dynamics (exact-arc kinematics, in-step collision, goal, timeout, eqs. 7-15, reward,",
        "  both observations) in plain Python with `math`, dict in, dict out, *without* infos or",
        "  input checks; the benchmark first checks that it gives the core's observations and",
        "  rewards. Ours also returns the 20 raw info fields per agent per step and validates",
        "  actions. For reference, the figures this benchmark was planned against are",
        f"  {ISSUE_QUOTES['minimal']} for such a minimal env and {ISSUE_QUOTES['authors']}.",
        "- **(b)** `acas_marl.sim.core.Core` with 4,096 paper encounters, zero actions, the first",
        f"  {cfg.core_steps} steps of each repeat (live encounter-steps counted), versus",
        "  `benchmarks/baselines.py:NumpyBatch`, the same dynamics and outputs (reward, both",
        "  observations) as whole-array numpy operations. The figure it was planned against",
        f"  is {ISSUE_QUOTES['numpy']} for plain numpy.",
        "- **(c)** `acas_marl.evaluation.run_reference` (one encounter at a time through the",
        "  parallel env, the SB3 policy called through `model.predict` once per step) versus",
        "  `run_batched` (the encounters in one core, the policy on the whole batch per step), on",
        "  the same seeds; the Target column converts each rate into the time for 100,000",
        "  episodes.",
        '- **(d)** `PPO("MlpPolicy", env)` with SB3\'s default hyperparameters except `n_steps`,',
        "  which is set so that every configuration collects the same number of samples per",
        "  iteration (`n_steps x n_envs` = the rollout size), `torch.set_num_threads(1)`, on CPU;",
        "  *learn() fps* is samples / wall time of `learn()` (rollouts and gradient updates),",
        "  *rollout fps* the samples / time spent collecting rollouts (env steps plus the policy's",
        "  forward pass). The trivial env has the same spaces, a constant observation and",
        "  1,000-step episodes: it is the most SB3 can do here.",
        "- **(e)** what `acas-marl evaluate --policy pretrained --trajectories 0` computes, in",
        f"  process: the {cfg.eval_episodes:,} encounters drawn from their seeds",
        "  (`acas_marl.sim.sampling`, by the workers), the policy's and the baseline's runs on",
        "  them (`acas_marl.evaluation.workers.run_parallel`, with one worker and with every",
        "  core; evaluate's default batches: 4,096 for the policy, 2,048 for the scripted",
        "  baseline; no rewards), both summaries and the comparison; encounter-steps of both",
        "  runs over the wall time, against section (b)'s plain-numpy straight flight",
        "  (4,096 encounters, its fastest batch) measured in the same rounds.",
        "",
    ]
    learn = {
        r.name[: -len(": learn() fps")]: r.median for r in rows if r.name.endswith(": learn() fps")
    }
    roll = {
        r.name[: -len(": rollout fps")]: r.median for r in rows if r.name.endswith(": rollout fps")
    }
    shares = [f"{name}: {100 * learn[name] / roll[name]:.0f} %" for name in learn if name in roll]
    if shares:
        lines += [
            "Share of `learn()` time spent collecting rollouts in (d) (learn fps / rollout fps;",
            "the rest is PPO's gradient updates, the same work in every configuration): "
            + "; ".join(shares)
            + ".",
            "",
        ]
    kept = kept_blocks(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + ("\n" + "\n\n".join(kept) + "\n" if kept else ""))
    note = f" (kept {len(kept)} block(s) other benchmarks wrote)" if kept else ""
    print(f"wrote {path}{note}")


def kept_blocks(path: Path) -> list[str]:
    """The blocks ``<!-- NAME -->`` ... ``<!-- end NAME -->`` of ``path`` (written by the other
    benchmarks, e.g. benchmarks/bench_torchrl.py), which a rewrite of the file keeps."""
    import re

    if not path.is_file():
        return []
    text = path.read_text()
    pat = re.compile(r"^<!-- (?!end )([\w -]+?) -->$.*?^<!-- end \1 -->$", re.M | re.S)
    return [m.group(0) for m in pat.finditer(text)]


SECTIONS: dict[str, Callable[[argparse.Namespace], list[Row]]] = {
    "a": section_a,
    "b": section_b,
    "c": section_c,
    "d": section_d,
    "e": section_e,
}


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="tiny budgets: check that it runs")
    p.add_argument("--write-docs", action="store_true", help="write docs/performance.md")
    p.add_argument(
        "--docs-path",
        default=str(ROOT / "docs" / "performance.md"),
        help="where --write-docs writes",
    )
    p.add_argument("--sections", default="abcde", help="which sections to run, e.g. 'ab'")
    p.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="repeats per figure (default 5 for (a), (b); 3 for (c), (d))",
    )
    p.add_argument("--scale", type=float, default=1.0, help="multiply every budget by this")
    p.add_argument("--encounters", type=int, default=4096, help="batch size for (b) and (c)")
    p.add_argument(
        "--cli-episodes",
        type=int,
        default=0,
        help="(c): also time `acas-marl evaluate --episodes N` (default 0: skip)",
    )
    p.add_argument("--cli-policy", default="pretrained", help="policy for --cli-episodes")
    args = p.parse_args(argv)
    bad = set(args.sections) - set(SECTIONS)
    if bad or not args.sections:
        p.error(f"--sections takes letters from 'abcde', got {args.sections!r}")
    if args.scale <= 0:
        p.error("--scale must be positive")
    if args.encounters < 1:
        p.error("--encounters must be >= 1")
    if args.cli_episodes < 0:
        p.error("--cli-episodes must be >= 0")
    s = args.scale
    if args.quick:
        args.heavy_repeats = args.repeats or 1
        args.repeats = args.repeats or 1
        args.seconds = 0.05 * s
        args.core_steps = max(1, int(5 * s))
        args.encounters = min(args.encounters, 256)
        args.ref_episodes = max(1, int(1 * s))
        args.batched_episodes = max(1, int(32 * s))
        args.rollout = max(8, int(128 * s))
        args.ppo_iterations = 1
        args.eval_episodes = max(1, int(600 * s))
    else:
        args.heavy_repeats = args.repeats or 3
        args.repeats = args.repeats or 5
        args.seconds = 1.0 * s
        args.core_steps = max(1, int(250 * s))
        args.ref_episodes = max(1, int(10 * s))
        args.batched_episodes = max(1, int(4096 * s))
        args.rollout = max(8, int(16384 * s))
        args.ppo_iterations = 1
        args.eval_episodes = max(1, int(1_000_000 * s))
    if args.repeats < 1 or args.heavy_repeats < 1:
        p.error("--repeats must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    cfg = parse(argv)
    cfg.load_start = _load()
    print(f"load average (1 min): {cfg.load_start} on {os.cpu_count()} cores", flush=True)
    rows: list[Row] = []
    t_all = time.perf_counter()
    for key in cfg.sections:
        t0 = time.perf_counter()
        print(f"running section ({key}) ...", flush=True)
        rows += SECTIONS[key](cfg)
        print(f"  ({key}) took {time.perf_counter() - t0:.0f} s", flush=True)
    print()
    print(table(rows))
    print(f"\ntotal {time.perf_counter() - t_all:.0f} s")
    if cfg.write_docs:
        command = "python benchmarks/run.py " + " ".join(sys.argv[1:] if argv is None else argv)
        write_docs(Path(cfg.docs_path), rows, cfg, command.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
