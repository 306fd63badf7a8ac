"""Where the shipped policy's NMACs lie on paper_psi4, and where the CE search's proposal goes.

    python docs/figures/rare_events/wedge.py [--brute 400000] [--seed 71]

Prints each stratum's NMACs among ``--brute`` nominal encounters of it (and the P(NMAC)
they make together). Left: the North-East stratum's NMACs (ownship heading offset against
the intruder's heading), with the proposal of the stage that first reached the
NMAC level and the final proposal after the refinement stages, as 2-sigma boxes of their
truncated normals (before the final ``--spread``); right: the same seed's search without
refinement (``refine=0``). Writes wedge.png beside this file and prints what it drew.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from validate import setup  # noqa: E402

from acas_marl.evaluation.importance import strata  # noqa: E402
from acas_marl.evaluation.rare_events import cross_entropy, draw, r_nmac  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--brute", type=int, default=400_000)
    ap.add_argument("--seed", type=int, default=71)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    sc, sp, sim, _ = setup("pretrained", str(HERE / "paper_psi4.yaml"))
    sts = strata(sp)
    p_total = 0.0
    for k, st in enumerate(sts):
        b = draw(st.space, st.space.nominal(), sim, np.random.default_rng(12345 + k),
                 args.brute, 0)
        n_f = int(b.nmac.sum())
        p_total += st.prob * n_f / args.brute
        off = (st.space.coords[0].low + b.u[b.nmac, 0] * (st.space.coords[0].high
                                                          - st.space.coords[0].low))
        where = f", ownship offsets {off.min():.2f} to {off.max():.2f} deg" if n_f else ""
        print(f"stratum {st.label(sp)}: {n_f} NMACs in {args.brute} encounters{where}")
        if k == 0:
            brute = b
    print(f"P(NMAC) = {p_total:.3g} (the strata's NMAC rates, weighted 1/2 each)")
    ne = sts[0].space
    co = ne.coords
    lo = np.array([c.low for c in co])
    span = np.array([c.high - c.low for c in co])
    fails = lo + brute.u[brute.nmac] * span
    edge = fails[fails[:, 0] < -3.9]
    print(f"North-East NMACs: median offset {np.median(fails[:, 0]):.2f} deg, tip at "
          f"{fails[:, 0].max():.2f} deg; at offsets below -3.9 deg the intruder heading spans "
          f"{edge[:, 1].min():.2f} to {edge[:, 1].max():.2f} deg")
    n_stage = 200  # what estimate() uses on paper_psi4's 10,000-episode budget (5,000 a stratum)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, refine in zip(axes, (2, 0), strict=True):
        ce = cross_entropy(ne, sim, r_nmac(sc), np.random.default_rng(args.seed),
                           n_stage=n_stage, max_stages=12, refine=refine, spread=3.0)
        ax.scatter(fails[:, 0], fails[:, 1], s=3, color="0.5", label="NMAC (nominal sample)")
        s = ce.samples
        found = lo + s.u[s.nmac] * span
        ax.scatter(found[:, 0], found[:, 1], s=8, color="C3", marker="x",
                   label=f"NMACs the search found ({int(s.nmac.sum())})")
        # the fit of the stage that reached the level: what the next stage drew from, before
        # its widening (3x) when that stage refines; without refinement: the search's last fit
        first = [t for t, h in enumerate(ce.history) if h["level_m"] <= r_nmac(sc)]
        boxes = [(ce.proposals[first[0] + 1], 3.0) if refine else (ce.proposal, 1.0)]
        labels = ["fit at the first stage reaching 19.2 m" if first else
                  "last fit (19.2 m not reached)"]
        if refine:
            boxes.append((ce.proposal, 1.0))
            labels.append(f"after {ce.refined} refinement stages")
        for (prop, widened), color, label in zip(boxes, ("C0", "C2"), labels, strict=False):
            mu = lo + prop.mu * span
            sd = prop.sigma / widened * span
            ax.add_patch(Rectangle((mu[0] - 2 * sd[0], mu[1] - 2 * sd[1]), 4 * sd[0], 4 * sd[1],
                                   fill=False, color=color, lw=1.5, label=label + " (2 sd)"))
            print(f"refine={refine}: {label}: mean {mu.round(3)}, sd {sd.round(4)}")
        ax.set_xlim(-4.0, -2.4)
        ax.set_ylim(215.0, 218.5)
        ax.set_xlabel("ownship heading offset from the goal bearing (deg)")
        ax.set_title(f"refine={refine}, seed {args.seed}: {ce.history[-1]['stage'] + 1} stages",
                     fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[0].set_ylabel("North-East intruder heading (deg)")
    fig.tight_layout()
    fig.savefig(HERE / "wedge.png", dpi=100)


if __name__ == "__main__":
    main()
