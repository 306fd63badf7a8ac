"""Encounters per second of the scripted avoiders in the batched engine, against the baselines.

    python benchmarks/bench_avoiders.py                       # paper, random_encounters; 5 repeats
    python benchmarks/bench_avoiders.py --scenarios head_on --episodes 10000 --repeats 3
    python benchmarks/bench_avoiders.py --quick               # tiny budgets: checks that it runs
    python benchmarks/bench_avoiders.py --clock cpu           # this thread's CPU time, not wall
    python benchmarks/bench_avoiders.py --period 0.1          # avoiders deciding every 0.1 s

Each repeat flies the same encounters (``eval_seeds(0, episodes)``, drawn once) with
``acas_marl.evaluation.run_batched`` (``--batch`` at once) for the two baselines (straight
flight: every learning aircraft flies straight, the evaluation's baseline; ``fly_to_goal``:
each steers to its goal, the scripted policy of that name) and then for each avoider, back to
back, so that the ratio of a repeat compares runs made under the same load; the table gives
the median encounters/s, the median ratio of the repeats to each baseline and its spread.
Compilation is done before the first repeat (numba's cache). Target (issue 12): every avoider
at least 25 % of the fly-to-goal baseline's encounters/s (``--baseline``: which one the exit
status checks; both are printed). An avoider's encounters last longer than the baselines'
where they collide (an NMAC ends an episode), so the ratio also counts that work.
``--clock cpu`` times with ``time.thread_time`` (the engine and its kernels run in this one
thread): on a machine shared with other jobs it counts this run's own work, not the waits for
a core. ``--period P`` flies the avoiders with a decision period of P seconds
(``MVP(period=P)`` etc.; default: every step, as the CLI flies them).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from acas_marl.evaluation.controllers import Controller
from acas_marl.evaluation.engine import (
    BATCH_SCRIPTED,
    baseline_controllers,
    encounters,
    run_batched,
    scripted_controllers,
)
from acas_marl.seeding import eval_seeds
from acas_marl.sim.core import Core
from acas_marl.sim.scenario import Scenario
from acas_marl.sim.scenario_io import resolve_scenario

AVOIDERS = ("mvp", "vo", "mdp")
BASELINES = ("fly_to_goal", "straight")
TARGET = 0.25


@dataclass
class Row:
    scenario: str
    policy: str
    enc_s: float  # median encounters/s
    ratio: dict[str, tuple[float, float, float]]  # per baseline: median, min, max of repeats
    steps: float  # mean steps per encounter


CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}


def controllers(sc: Scenario, names: Sequence[str],
                period: float | None) -> dict[str, dict[int, Controller]]:
    """The baselines' controllers (``BASELINES``), then each avoider's, by name."""
    out = {"straight": baseline_controllers(sc), "fly_to_goal": scripted_controllers(
        sc, "fly_to_goal")}
    out.update({n: scripted_controllers(sc, n, period=period) for n in names})
    return out


def measure(scenario: str, episodes: int, batch: int | None, repeats: int,
            names: Sequence[str] = AVOIDERS, clock: str = "wall",
            period: float | None = None) -> list[Row]:
    """Rows of the table for one scenario: baseline first, then each avoider."""
    now = CLOCKS[clock]
    sc = resolve_scenario(scenario)
    seeds = eval_seeds(0, episodes)
    init = encounters(sc, seeds)
    ctrls = controllers(sc, names, period)
    for c in ctrls.values():  # compile (or load from numba's cache), build MDP tables
        run_batched(sc, seeds[:64], c, batch=batch, initial_states=init[:64])
    rates: dict[str, list[float]] = {k: [] for k in ctrls}
    steps: dict[str, float] = {}
    for _ in range(repeats):
        for k, c in ctrls.items():
            t0 = now()
            r = run_batched(sc, seeds, c, batch=batch, initial_states=init)
            rates[k].append(episodes / (now() - t0))
            steps[k] = float(r.steps.mean())
    rows = []
    for k, v in rates.items():
        ratio = {}
        for b in BASELINES:
            rs = [x / y for x, y in zip(v, rates[b], strict=True)]
            ratio[b] = (statistics.median(rs), min(rs), max(rs))
        rows.append(Row(scenario, k, statistics.median(v), ratio, steps[k]))
    return rows


def breakdown(scenario: str, episodes: int, batch: int | None,
              names: Sequence[str] = AVOIDERS, period: float | None = None) -> str:
    """Where one run's CPU time goes (``time.thread_time``), per policy: the controllers'
    ``act`` (the avoider's kernel and its Python around it), ``Core.step``, and the rest (the
    engine's loop), in s and in ns per encounter-step."""
    sc = resolve_scenario(scenario)
    seeds = eval_seeds(0, episodes)
    init = encounters(sc, seeds)
    ctrls = controllers(sc, names, period)
    spent = {"act": 0.0, "step": 0.0}

    def timed(f: Callable[..., Any], key: str) -> Callable[..., Any]:
        def g(*a: Any, **kw: Any) -> Any:
            t0 = time.thread_time()
            out = f(*a, **kw)
            spent[key] += time.thread_time() - t0
            return out
        return g

    lines = [f"| {scenario} | policy | total (s) | act (s) | Core.step (s) | rest (s) | "
             "act, step per encounter-step (ns) |", "|---|---|---:|---:|---:|---:|---:|"]
    step = Core.step
    Core.step = timed(step, "step")  # type: ignore[method-assign]
    try:
        for k, c in ctrls.items():
            run_batched(sc, seeds[:64], c, batch=batch, initial_states=init[:64])
            for ctl in c.values():
                ctl.act = timed(ctl.act, "act")  # type: ignore[method-assign]
            spent.update(act=0.0, step=0.0)
            t0 = time.thread_time()
            r = run_batched(sc, seeds, c, batch=batch, initial_states=init)
            total = time.thread_time() - t0
            for ctl in c.values():
                del ctl.act
            n = float(r.steps.sum())
            lines.append(f"| | {k} | {total:.2f} | {spent['act']:.2f} | {spent['step']:.2f} | "
                         f"{total - spent['act'] - spent['step']:.2f} | "
                         f"{1e9 * spent['act'] / n:.0f}, {1e9 * spent['step'] / n:.0f} |")
    finally:
        Core.step = step  # type: ignore[method-assign]
    return "\n".join(lines)


def table(rows: Sequence[Row]) -> str:
    out = ["| scenario | policy | encounters/s (median) | mean steps per encounter | "
           "ratio to fly_to_goal (median, spread) | >= 25 % | "
           "ratio to straight flight (median, spread) | >= 25 % | "
           "per encounter-step: ratio to straight flight |",
           "|---|---|---:|---:|---:|---|---:|---|---:|"]
    base = {r.scenario: r.steps for r in rows if r.policy == "straight"}
    for r in rows:
        cells = []
        for b in BASELINES:
            med, lo, hi = r.ratio[b]
            ok = "" if r.policy in BASELINES else ("met" if med >= TARGET else "NOT met")
            cells.append(f"{med:.2f} ({lo:.2f}-{hi:.2f}) | {ok}")
        med = r.ratio["straight"][0]
        per_step = med * r.steps / base[r.scenario] if base.get(r.scenario) else float("nan")
        out.append(f"| {r.scenario} | {r.policy} | {r.enc_s:,.0f} | {r.steps:.0f} | "
                   f"{' | '.join(cells)} | {per_step:.2f} |")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["paper", "random_encounters"])
    ap.add_argument("--episodes", type=int, default=10_000)
    ap.add_argument("--batch", type=int, default=None,
                    help="encounters at once (default: the engine's for scripted runs, "
                         "acas_marl.evaluation.engine.BATCH_SCRIPTED)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="64 episodes, 1 repeat")
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="wall",
                    help="wall time, or this thread's CPU time (a shared machine)")
    ap.add_argument("--period", type=float, default=None,
                    help="the avoiders' decision period (s; default: every step)")
    ap.add_argument("--baseline", choices=BASELINES, default="fly_to_goal",
                    help="the baseline whose 25 %% the exit status checks (default "
                         "fly_to_goal, issue 12's; both ratios are printed)")
    ap.add_argument("--breakdown", action="store_true",
                    help="one more run per policy: CPU time in act, Core.step and the rest")
    args = ap.parse_args(argv)
    if args.quick:
        args.episodes, args.repeats = 64, 1
    load0 = os.getloadavg()[0]
    rows: list[Row] = []
    for s in args.scenarios:
        rows += measure(s, args.episodes, args.batch, args.repeats, clock=args.clock,
                        period=args.period)
    batch = args.batch if args.batch is not None else f"{BATCH_SCRIPTED} (engine default)"
    period = "every step" if args.period is None else f"every {args.period:g} s"
    print(f"bench_avoiders: {args.episodes} encounters x {args.repeats} repeats, batch "
          f"{batch}, {args.clock} clock, avoiders deciding {period}; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"load average {load0:.2f} -> {os.getloadavg()[0]:.2f}; numpy {np.__version__}\n")
    print(table(rows))
    if args.breakdown:
        for s in args.scenarios:
            print("\n" + breakdown(s, args.episodes, args.batch, period=args.period))
    bad = [r for r in rows if r.policy not in BASELINES and r.ratio[args.baseline][0] < TARGET]
    return 1 if bad and not args.quick else 0


if __name__ == "__main__":
    sys.exit(main())
