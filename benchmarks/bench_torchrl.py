"""Agent-steps/s of the native TorchRL env (``acas_marl.torchrl.AcasTorchRLEnv``) against the
batched core it steps, in the same run.

    python benchmarks/bench_torchrl.py                      # 1,024 encounters; 3 scenarios
    python benchmarks/bench_torchrl.py --num-envs 4096 --scenarios cooperative_pair
    python benchmarks/bench_torchrl.py --quick              # tiny budgets: checks that it runs

Each repeat runs ``--steps`` steps of the core loop and then as many of the TorchRL env, back
to back, so that the ratio of a repeat compares loops run under the same load; the table gives
the medians over the repeats. The core loop is what the env does without TorchRL: the learning
aircraft's actions (zeros, fixed), the scripted aircraft's policies on the batch,
``Core.step``, and a new encounter drawn for every row whose learning aircraft have all
finished. The env loop is a collector's: ``env.step_and_maybe_reset(td)`` with the same
actions put into ``td`` every step. An agent-step is one learning aircraft in one encounter
for one step (finished ones included: both loops step every row). Target (issue 16): the env
at >= 50 % of the core's agent-steps/s at 1,024 encounters. ``torch.set_num_threads(1)``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Sequence

import numpy as np
import torch
from gymnasium.utils import seeding

from acas_marl.sim.core import ACTIVE
from acas_marl.torchrl import AcasTorchRLEnv

SCENARIOS = ("paper", "cooperative_pair", "cooperative_four")
TARGET = 0.5


def core_loop(env: AcasTorchRLEnv, steps: int) -> float:
    """Seconds for ``steps`` steps of the env's core without TorchRL (see the docstring)."""
    core, sc = env.core, env.scenario
    rngs = [seeding.np_random(10_000 + k)[0] for k in range(core.n_encounters)]
    acts = np.zeros((core.n_encounters, core.n_aircraft))
    learners = env.learners
    t0 = time.perf_counter()
    for _ in range(steps):
        acts[:, learners] = 0.0
        for i, pol, obs_i, info_i in env._scripted:
            acts[:, i] = pol.act(obs_i, info_i)
        core.step(acts)
        done = ~np.any(core.status[:, learners] == ACTIVE, axis=1)
        if done.any():
            idx = np.flatnonzero(done)
            init = np.stack([sc.sample_encounter(rngs[k]) for k in idx.tolist()])
            core.reset(init, idx)
    return time.perf_counter() - t0


def env_loop(env: AcasTorchRLEnv, steps: int) -> float:
    """Seconds for ``steps`` of ``step_and_maybe_reset`` with fixed zero actions."""
    td = env.reset()
    act = env.full_action_spec.zero()
    td.update(act)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, td = env.step_and_maybe_reset(td)
        td.update(act)
    return time.perf_counter() - t0


def measure(scenario: str, num_envs: int, steps: int, repeats: int) -> dict[str, float]:
    env = AcasTorchRLEnv(scenario, num_envs=num_envs, seed=0)
    env.reset()
    core_loop(env, 5)  # warm-up: compiled kernels loaded, first TorchRL calls made
    env_loop(env, 5)
    n = env.learners.size * num_envs * steps
    core_rate, env_rate, ratios = [], [], []
    for _ in range(repeats):
        env.reset()
        c = n / core_loop(env, steps)
        e = n / env_loop(env, steps)
        core_rate.append(c)
        env_rate.append(e)
        ratios.append(e / c)
    return {"agents": float(env.learners.size), "core": statistics.median(core_rate),
            "env": statistics.median(env_rate), "ratio": statistics.median(ratios),
            "lo": min(ratios), "hi": max(ratios)}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--steps", type=int, default=500, help="steps per loop and repeat")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--quick", action="store_true", help="64 encounters, 20 steps, 1 repeat")
    a = p.parse_args(argv)
    if a.quick:
        a.num_envs, a.steps, a.repeats = 64, 20, 1
    torch.set_num_threads(1)
    print(f"# {a.num_envs} encounters, {a.steps} steps x {a.repeats} repeats; "
          f"load average {os.getloadavg()[0]:.2f} at start; python {platform.python_version()}, "
          f"torch {torch.__version__}; {platform.machine()}, {os.cpu_count()} CPUs")
    print("| scenario | agents | core agent-steps/s | TorchRL env agent-steps/s "
          "| env / core (min-max) | target >= 50 % |")
    print("|---|---:|---:|---:|---:|---|")
    ok = True
    for sc in a.scenarios:
        r = measure(sc, a.num_envs, a.steps, a.repeats)
        met = r["ratio"] >= TARGET
        ok &= met
        print(f"| {sc} | {r['agents']:.0f} | {r['core']:,.0f} | {r['env']:,.0f} | "
              f"{100 * r['ratio']:.0f} % ({100 * r['lo']:.0f}-{100 * r['hi']:.0f}) | "
              f"{'met' if met else 'missed'} |", flush=True)
    print(f"# load average {os.getloadavg()[0]:.2f} at the end", file=sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
