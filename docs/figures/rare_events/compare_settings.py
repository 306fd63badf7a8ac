"""The estimator's settings compared on one stratum of a validation case (docs/rare_events.md).

    python docs/figures/rare_events/compare_settings.py CASE STRATUM RUNS SETTINGS...

CASE is one of validate.py's cases, STRATUM the index of a stratum of its space, SETTINGS
each a JSON object of keyword arguments of ``acas_marl.evaluation.rare_events.estimate``
(``'{}'``: the defaults). Each setting runs RUNS independent searches of the stratum's share
of the case's budget (seeds 5000 ..), and one line says its mean P(NMAC | stratum), the spread
across the runs (relative sd and MAD), the median reported cv, and the smallest and largest
run as multiples of the mean.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from validate import CASES, setup

from acas_marl.evaluation.importance import strata
from acas_marl.evaluation.rare_events import estimate, r_nmac


def main() -> None:
    case, k, runs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    policy, scenario, budget = CASES[case]
    sc, sp, sim, _ = setup(policy, scenario)
    sts = strata(sp)
    share = budget // len(sts)
    print(f"{case}, stratum {sts[k].label(sp)}, {share} episodes a run, {runs} runs")
    for arg in sys.argv[4:]:
        kw = json.loads(arg)
        ps, cvs = [], []
        t = time.perf_counter()
        for seed in range(runs):
            e = estimate(sts[k].space, sim, r_nmac(sc), share,
                         np.random.default_rng(5000 + seed), **kw).estimate
            ps.append(e.p)
            cvs.append(np.nan if e.cv is None else e.cv)
        p = np.array(ps)
        m = float(p.mean())
        mad = 1.4826 * float(np.median(np.abs(p - np.median(p)))) / float(np.median(p))
        print(f"| `{json.dumps(kw)}` | {m:.4g} | {100 * p.std(ddof=1) / m:.1f} %; "
              f"{100 * mad:.1f} % | {100 * float(np.nanmedian(cvs)):.1f} % | "
              f"{p.min() / m:.2f} / {p.max() / m:.2f} | {time.perf_counter() - t:.0f} s |",
              flush=True)


if __name__ == "__main__":
    main()
