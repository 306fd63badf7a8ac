"""Table and Pareto figure of docs/safe_rl.md from ``acas-marl evaluate`` output folders.

    python docs/figures/safe_rl/pareto.py LABEL=EVAL_DIR [LABEL=EVAL_DIR ...]

Each EVAL_DIR holds ``summary.json`` and ``episodes.csv`` of one policy evaluated on the same
encounters (``--seed 0``). A label ``GROUP/seedS`` groups seeds: the figure shows each run as
a point and the mean of the group's runs that reach GOAL >= 99.9 % (the others
as crosses). Writes ``results.csv`` and ``pareto.png`` beside this script and
prints the Markdown table. Extra path: mean path of the policy's GOAL episodes over the
straight line (the median path of the straight-flying baseline's GOAL episodes, 256 m), minus 1.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def row(label: str, folder: Path) -> dict[str, object]:
    s = json.loads((folder / "summary.json").read_text())
    pol = s["policy"]
    eps = list(csv.DictReader((folder / "episodes.csv").open()))
    mine = [e for e in eps if e["run"] == "policy"]
    base = [e for e in eps if e["run"] == "baseline"]
    straight = float(np.median([float(e["path_length"]) for e in base if e["outcome"] == "goal"]))
    goal_paths = [float(e["path_length"]) for e in mine if e["outcome"] == "goal"]
    n = len(mine)
    lo, hi = pol["los_rate_ci95"]
    return {
        "label": label, "episodes": n,
        "goal_pct": 100 * sum(e["outcome"] == "goal" for e in mine) / n,
        "nmac": int(pol["nmac"]), "los_pct": 100 * pol["los_rate"],
        "los_lo": 100 * lo, "los_hi": 100 * hi,
        "mean_cost": float(np.mean([float(e["cost_sum"]) for e in mine])),
        "extra_path_pct": 100 * (float(np.mean(goal_paths)) / straight - 1) if goal_paths
        else float("nan"),
        "min_sep": min(float(e["min_d_sep"]) for e in mine),
    }


def main(argv: list[str]) -> None:
    rows = [row(a.split("=", 1)[0], Path(a.split("=", 1)[1])) for a in argv]
    with open(HERE / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("| policy | episodes | GOAL | NMAC | loss of separation (95 % CI) | mean episode cost "
          "(steps) | extra path | min separation |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['label']} | {r['episodes']:,} | {r['goal_pct']:.2f} % | {r['nmac']} | "
              f"{r['los_pct']:.2f} % [{r['los_lo']:.2f}, {r['los_hi']:.2f}] | "
              f"{r['mean_cost']:.3f} | {r['extra_path_pct']:.2f} % | {r['min_sep']:.1f} m |")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    groups: dict[str, list[dict[str, object]]] = {}
    for r in rows:
        groups.setdefault(str(r["label"]).split("/")[0], []).append(r)
    for k, (name, rs) in enumerate(groups.items()):
        ok = [r for r in rs if float(r["goal_pct"]) >= 99.9]  # type: ignore[arg-type]
        bad = [r for r in rs if float(r["goal_pct"]) < 99.9]  # type: ignore[arg-type]
        c = f"C{k}"
        for group, marker in ((ok, "o"), (bad, "x")):
            x = [float(r["extra_path_pct"]) for r in group]  # type: ignore[arg-type]
            y = [float(r["los_pct"]) for r in group]  # type: ignore[arg-type]
            ax.scatter(x, y, color=c, alpha=0.6, s=22, marker=marker)
        if ok:
            x = [float(r["extra_path_pct"]) for r in ok]  # type: ignore[arg-type]
            y = [float(r["los_pct"]) for r in ok]  # type: ignore[arg-type]
            ax.scatter([np.mean(x)], [np.mean(y)], color=c, marker="D", s=50, edgecolor="k",
                       label=f"{name} ({len(ok)} of {len(rs)} runs GOAL >= 99.9 %)")
    ax.axhline(2.0, color="grey", ls=":", lw=1)
    ax.axvline(5.0, color="grey", ls=":", lw=1)
    ax.set_xlabel("extra path over the straight line (%), GOAL episodes")
    ax.set_ylabel("loss of separation < 38.4 m (% of encounters)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(0, 60)
    ax.set_title("o: a run, D: mean of its group's runs with GOAL >= 99.9 %, x: a run below",
                 fontsize=8)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(HERE / "pareto.png", dpi=120)


if __name__ == "__main__":
    main(sys.argv[1:])
