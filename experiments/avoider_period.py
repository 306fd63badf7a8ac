"""What a decision period changes for the scripted avoiders (docs/baselines.md, "Decision
period"): P(NMAC), P(NMAC | avoidable) and GOAL of MVP, VO and the MDP logic deciding every
step and every ``--periods`` seconds, on the same encounters (``acas-marl evaluate --seed 0``'s).

    python experiments/avoider_period.py                         # the docs' table (~15 min)
    python experiments/avoider_period.py --episodes 500 --scenarios crossing   # a quick look

The oracle (``acas_marl.evaluation.oracle.avoidable``) runs once per scenario where it applies
(single-learner scenarios with scripted traffic); the cooperative scenarios report P(NMAC) of
any pair and the share of encounters with every aircraft at its goal. Speed is measured by
``benchmarks/bench_avoiders.py --period P``, not here.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from acas_marl.evaluation import run_batched
from acas_marl.evaluation.engine import encounters, scripted_controllers
from acas_marl.evaluation.oracle import avoidable, conditional_nmac
from acas_marl.evaluation.stats import clopper_pearson
from acas_marl.seeding import eval_seeds
from acas_marl.sim.core import GOAL
from acas_marl.sim.scenario_io import resolve_scenario

SCENARIOS = ("crossing", "overtaking", "random_encounters", "two_intruders",
             "cooperative_pair", "cooperative_four")
AVOIDERS = ("mvp", "vo", "mdp")


def _pct(k: int, n: int) -> str:
    lo, hi = clopper_pearson(k, n)
    return f"{100 * k / n:.2f} % [{100 * lo:.2f}, {100 * hi:.2f}]"


def rows(scenario: str, episodes: int, periods: Sequence[float]) -> list[str]:
    sc = resolve_scenario(scenario)
    seeds = eval_seeds(0, episodes)
    init = encounters(sc, seeds)
    learners = [i for i, ac in enumerate(sc.aircraft) if ac.control == "learn"]
    mask = avoidable(sc, init).avoidable if len(learners) == 1 else None
    out = []
    for name in AVOIDERS:
        for period in (None, *periods):
            r = run_batched(sc, seeds, scripted_controllers(sc, name, period=period),
                            initial_states=init)
            k = int(r.nmac.sum())
            if mask is not None:
                c = conditional_nmac(r, mask)
                cond = (f"{c['nmac_avoidable']} / {c['avoidable']} "
                        f"(upper {100 * c['ci'][1]:.3f} %)")
                goal = float(np.mean(r.outcome[:, learners[0]] == GOAL))
            else:
                cond = "-"
                goal = float(np.mean((r.outcome[:, learners] == GOAL).all(axis=1)))
            label = "every step" if period is None else f"{period:g} s"
            out.append(f"| {scenario} | {name} | {label} | {_pct(k, r.n)} | {cond} | "
                       f"{100 * goal:.2f} % |")
            print(out[-1], file=sys.stderr, flush=True)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--episodes", type=int, default=10_000)
    ap.add_argument("--periods", type=float, nargs="+", default=[0.1, 0.5])
    args = ap.parse_args(argv)
    lines = ["| scenario | avoider | decides | P(NMAC) [95 %] | NMAC / avoidable (95 % upper) "
             "| GOAL (cooperative: every aircraft) |", "|---|---|---|---:|---:|---:|"]
    for s in args.scenarios:
        lines += rows(s, args.episodes, args.periods)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
