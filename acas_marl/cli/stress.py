"""``acas-marl stress``: search for the most likely NMAC encounters of a policy.

The search (:mod:`acas_marl.evaluation.stress`) adapts a proposal over the scenario's encounter
parameters towards NMAC and ranks the failures it finds by nominal density. Each failure is
written as a scenario with fixed start states, ``failure_J.yaml``, replayed by
``acas-marl render --policy P --scenario DIR/failure_J.yaml --seed 0``; the command replays
each one itself (the one-encounter env path that render uses) and reports whether the NMAC
reproduces. docs/rare_events.md#stress-testing.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from acas_marl.cli.estimate import add_policy_arguments, fly, space_of
from acas_marl.errors import UserError
from acas_marl.evaluation.engine import primary_aircraft
from acas_marl.evaluation.rare_events import r_nmac, simulator
from acas_marl.evaluation.reference import run_reference
from acas_marl.evaluation.stress import find_failures, replay_scenario
from acas_marl.sim.core import COLLISION
from acas_marl.sim.policies import check_turns
from acas_marl.sim.scenario import Scenario, Turns
from acas_marl.sim.scenario_io import load_scenario, save_scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_policy_arguments(parser)
    parser.add_argument("--budget", type=int, default=20_000,
                        help="episodes to search with (default 20000)")
    parser.add_argument("--top", type=int, default=5,
                        help="distinct failures to write, most likely first (default 5)")
    parser.add_argument("--stage-size", type=int, default=None,
                        help="episodes per CE stage (default budget / 10, 100 to 5000)")
    parser.add_argument("--out", default="stress",
                        help="directory for failure_J.yaml and stress.json (default ./stress)")
    parser.add_argument("--render", action="store_true",
                        help="also write failure_J.gif for each failure")
    parser.add_argument("--turns", nargs=2, type=float, default=None,
                        metavar=("MAX_RATE", "INTERVAL"),
                        help="let every straight-flying traffic aircraft manoeuvre: turn rates "
                             "within +-MAX_RATE deg/s, a new one every INTERVAL s, searched "
                             "with the start parameters (docs/scenarios.md, 'Manoeuvres')")


def with_turns(sc: Scenario, max_rate: float, interval: float) -> Scenario:
    """``sc`` with every aircraft of ``control: straight`` flying ``turns`` (``--turns``)."""
    straight = [i for i, ac in enumerate(sc.aircraft) if ac.control == "straight"]
    if not straight:
        raise UserError(f"--turns: scenario {sc.name!r} has no straight-flying traffic to "
                        "manoeuvre")
    aircraft = list(sc.aircraft)
    for i in straight:
        aircraft[i] = replace(aircraft[i], control="turns", turns=Turns(max_rate, interval))
        try:
            check_turns(aircraft[i], sc)
        except ValueError as exc:
            raise UserError(f"--turns {max_rate:g} {interval:g}: {exc}") from None
    return replace(sc, aircraft=tuple(aircraft))


def run(args: argparse.Namespace) -> int:
    if args.budget < 100:
        raise UserError(f"--budget must be >= 100, got {args.budget}")
    if args.top < 1:
        raise UserError(f"--top must be >= 1, got {args.top}")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {args.out}: not a directory")
    flown = fly(args)
    if args.turns is not None:
        flown.scenario = with_turns(flown.scenario, *args.turns)
    sc = flown.scenario
    space = space_of(sc)
    if flown.applied:
        print(f"policy settings applied to the scenario: {flown.applied}", file=sys.stderr)
    sim = simulator(sc, flown.controllers, batch=args.batch)
    t0 = time.perf_counter()
    res = find_failures(space, sim, r_nmac(sc), args.budget, np.random.default_rng(args.seed),
                        top=args.top, n_stage=args.stage_size)
    wall = time.perf_counter() - t0
    n = int(res.samples.stage.shape[0])
    print(f"stress test of policy {flown.policy_name} on scenario {sc.name!r}: {n} episodes, "
          f"{int(res.samples.nmac.sum())} with an NMAC, {len(res.failures)} distinct written "
          f"({wall:.1f} s; CE levels (m): "
          + ", ".join(f"{h['level_m']:.2f}" for h in res.history) + ")")
    out.mkdir(parents=True, exist_ok=True)
    i0 = primary_aircraft(sc)
    report = []
    for j, f in enumerate(res.failures):
        path = out / f"failure_{j}.yaml"
        rsc = replay_scenario(sc, f.init, f"{sc.name}-failure-{j}",
                              f"NMAC encounter {j} of policy {flown.policy_name} found by "
                              f"acas-marl stress (seed {args.seed}); min separation "
                              f"{f.min_d_sep:.3f} m")
        save_scenario(rsc, path)
        loaded = load_scenario(path)
        ref = run_reference(loaded, [0], flown.controllers)
        replayed = bool(ref.outcome[0, i0] == COLLISION)
        cmd = shlex.join(["acas-marl", "render", "--policy", args.policy, "--scenario",
                          str(path), "--seed", "0", "--out", str(out / f"failure_{j}.gif")])
        row = {"file": str(path), **f.to_dict(space), "replayed_nmac": replayed,
               "replay_min_d_sep": float(ref.metric("min_d_sep", i0)[0]), "render": cmd}
        report.append(row)
        print(f"  {path}: log nominal density {f.log_p:.3f}, min separation "
              f"{f.min_d_sep:.3f} m, replay: {'NMAC' if replayed else 'NO NMAC'} "
              f"({row['replay_min_d_sep']:.3f} m)\n    {cmd}")
        if args.render:
            from acas_marl.viz.gif import render_encounter, write_gif

            frames, _ = render_encounter(loaded, flown.controllers, 0,
                                         max(1, round(0.05 / loaded.dt)), 640,
                                         title=f"{loaded.name}, policy {flown.policy_name}",
                                         progress=False)
            write_gif(frames, out / f"failure_{j}.gif", 20.0)
    if not res.failures:
        print("  no NMAC found: raise --budget (the CE levels above show how close it came)")
    summary = {"policy_name": flown.policy_name, "scenario": sc.name, "seed": args.seed,
               "turns": args.turns, "coordinates": space.labels(),
               "budget": args.budget, "episodes": n, "nmac": int(res.samples.nmac.sum()),
               "ce_stages": res.history, "ce_reached_nmac": res.reached,
               "failures": report, "wall_s": wall}
    (out / "stress.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {out}/stress.json")
    return 0 if res.failures else 1
