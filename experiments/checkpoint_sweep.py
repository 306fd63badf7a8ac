"""Every checkpoint of a training run on each encounter family, on validation seeds
(docs/generalisation.md, "Checkpoints"): which model to keep when the training mixture's
evaluation hides a family the policy forgets.

Each checkpoint (and the run's best and final models) flies ``--episodes`` encounters of each
``--scenarios`` family with the run's own observation settings, on the seeds of
``acas-marl evaluate --seed VALIDATION_SEED`` (7 by default: the docs' test figures use seed 0,
so choosing on these seeds and reporting on those keeps the choice honest); the primary
aircraft's NMAC and GOAL rates go into a JSON file, one entry per model, written after each
(the sweep resumes where it stopped)::

    python experiments/checkpoint_sweep.py runs/general-s0 --out results/sweep-s0.json
    python experiments/checkpoint_sweep.py runs/general-s0 --out results/sweep-s0.json --table
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

FAMILIES = ("random_encounters", "two_intruders", "crossing", "overtaking", "head_on", "paper")
VALIDATION_SEED = 7


def models(run: Path, start: int, stride: int) -> list[Path]:
    """Checkpoints from step ``start`` on, every ``stride``-th, then the best and final models."""
    ckpts = sorted((run / "checkpoints").glob("ckpt_*.zip"))
    ckpts = [c for c in ckpts if int(c.stem.split("_")[1]) >= start][::stride]
    return ckpts + [p for p in (run / "best_model.zip", run / "final_model.zip") if p.is_file()]


def sweep(run: Path, out: Path, families: Sequence[str], episodes: int, seed: int,
          start: int, stride: int) -> dict[str, Any]:
    import torch

    from acas_marl.evaluation import load_policy, policy_controllers, run_batched
    from acas_marl.run_record import apply_policy_settings, resolve_policy, scenario_for
    from acas_marl.seeding import eval_seeds
    from acas_marl.sim.core import COLLISION, GOAL

    torch.set_num_threads(1)
    record = resolve_policy(str(run))
    scenarios = {}
    for f in families:
        sc, _ = scenario_for(f, record)
        scenarios[f], _ = apply_policy_settings(sc, record)
    res: dict[str, Any] = json.loads(out.read_text()) if out.is_file() else {}
    seeds = eval_seeds(seed, episodes)
    for m in models(run, start, stride):
        if m.name in res:
            continue
        row = {}
        for f, sc in scenarios.items():
            r = run_batched(sc, seeds, policy_controllers(sc, load_policy(m, sc)))
            own = r.outcome[:, 0]
            row[f] = {"nmac": float((own == COLLISION).mean()), "goal": float((own == GOAL).mean())}
        res[m.name] = row
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(".tmp")
        tmp.write_text(json.dumps(res, indent=1))
        tmp.replace(out)  # a killed sweep leaves the last complete file
        print(m.name, "  ".join(f"{f} {100 * v['nmac']:.2f} %" for f, v in row.items()),
              flush=True)
    return res


def table(res: dict[str, Any]) -> str:
    """Markdown: NMAC % per family, the worst family's, ordered by step."""
    fams = list(next(iter(res.values())))
    lines = ["| model | " + " | ".join(fams) + " | worst |",
             "|---|" + "---:|" * (len(fams) + 1)]
    for name, row in res.items():
        worst = max(v["nmac"] for v in row.values())
        lines.append(f"| {name} | " + " | ".join(f"{100 * row[f]['nmac']:.2f}" for f in fams)
                     + f" | {100 * worst:.2f} |")
    best = min(res, key=lambda k: max(v["nmac"] for v in res[k].values()))
    lines.append(f"\nsmallest worst-family NMAC: {best}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a training run directory (with checkpoints/)")
    ap.add_argument("--out", type=Path, required=True, help="the JSON file of results")
    ap.add_argument("--scenarios", nargs="+", default=list(FAMILIES))
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=VALIDATION_SEED)
    ap.add_argument("--start", type=int, default=0, help="first checkpoint step")
    ap.add_argument("--stride", type=int, default=1, help="every n-th checkpoint")
    ap.add_argument("--table", action="store_true", help="print the table of --out and stop")
    args = ap.parse_args(argv)
    if args.table:
        if not args.out.is_file():
            print(f"checkpoint_sweep: {args.out} does not exist", file=sys.stderr)
            return 2
        print(table(json.loads(args.out.read_text())))
        return 0
    if not (args.run / "checkpoints").is_dir():
        print(f"checkpoint_sweep: {args.run} has no checkpoints/ folder", file=sys.stderr)
        return 2
    sweep(args.run, args.out, args.scenarios, args.episodes, args.seed, args.start,
          args.stride)
    return 0


if __name__ == "__main__":
    sys.exit(main())
