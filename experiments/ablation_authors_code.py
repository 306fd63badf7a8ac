"""The ablation of docs/replication.md: which of the authors' code's departures from the paper
makes the paper's protocol learn to reach the goal.

Each row is the paper's protocol (``acas-marl train``: SB3 PPO defaults, 2^20 steps, one
environment, 10 evaluation episodes every 2^15 steps keeping the best model) on the paper's
scenario with one difference of the authors' code switched on (``authors_code`` switches,
acas_marl/sim/authors_code.py; the traffic headings; the timeout as a terminal step), and
all of them together (``authors_env`` with ``--timeout terminal``). Every run checkpoints every
2^15 steps; after training, its best model and every second checkpoint fly 1,000 encounters of the
run's own scenario (``acas-marl evaluate --seed 0``).

Runs go one at a time, in the order of ``QUEUE``; a finished run is skipped, an interrupted
one resumed from its last checkpoint, so the same command continues the table::

    nice -n 19 python experiments/ablation_authors_code.py --out runs/ablation
    python experiments/ablation_authors_code.py --out runs/ablation --table   # the results
    python experiments/ablation_authors_code.py --out runs/ablation \
        --figure docs/figures/replication/ablation.png \
        --authors-npz GYM_ACAS2D/gym_ACAS2D/models/best_model_1048576_11/results/evaluations.npz
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from acas_marl.sim.authors_code import SWITCHES
from acas_marl.sim.scenario_io import load_scenario, save_scenario

STEPS = 2**20
FREQ = 2**15
#: row -> (scenario: a shipped name, or the authors_code switches to turn on in paper, and
#: the timeout handling).
ROWS: dict[str, tuple[str | tuple[str, ...], str]] = {
    "all": ("authors_env", "terminal"),
    "none": ((), "bootstrap"),
    "headings": ("paper_authors_code", "bootstrap"),
    "timeout_terminal": ((), "terminal"),
    **{name: ((name,), "bootstrap") for name in SWITCHES},
}
#: The order the runs are made in: all together first, then the likeliest to matter.
QUEUE: tuple[tuple[str, int], ...] = (
    ("all", 0), ("all", 1), ("turn_rate", 0), ("headings", 0), ("timeout_terminal", 0),
    ("turn_rate", 1), ("headings", 1), ("timeout_terminal", 1), ("step_counter", 0),
    ("v_closing_lookahead", 0), ("timeout_first", 0), ("euler", 0), ("end_of_step_tests", 0),
    ("d_cpa_arctan", 0), ("none", 1),
    ("step_counter", 1), ("v_closing_lookahead", 1), ("timeout_first", 1), ("euler", 1),
    ("end_of_step_tests", 1), ("d_cpa_arctan", 1), ("none", 0),
)


def scenario_path(out: Path, row: str) -> str:
    """A shipped name, or a scenario file written under ``out/scenarios``."""
    spec, _ = ROWS[row]
    if isinstance(spec, str):
        return spec
    sc = load_scenario("paper").with_overrides(
        name=f"paper_{row}", authors_code={k: True for k in spec}
    )
    path = out / "scenarios" / f"{row}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    save_scenario(sc, path)
    return str(path)


def run(cmd: list[str], log: Path) -> None:
    with log.open("a") as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        subprocess.run(cmd, check=True, stdout=f, stderr=subprocess.STDOUT)


def goal_count(summary: Path) -> dict[str, Any]:
    s = json.loads(summary.read_text())
    pol = s["policy"]
    return {k: pol["outcomes"][k] for k in ("goal", "collision", "timeout")} | {
        "episodes": s["episodes"]}


def evaluate(run_dir: Path, log: Path) -> dict[str, Any]:
    """GOAL/COLLISION/TIMEOUT of the best model and every second checkpoint (every 2^16
    steps, and the last), 1,000 encounters each."""
    ckpts = sorted((run_dir / "checkpoints").glob("*.zip"))
    models = [run_dir / "best_model.zip", *ckpts[1::2], *ckpts[-1:]]
    out: dict[str, Any] = {}
    for m in dict.fromkeys(models):
        if not m.is_file():
            continue
        dest = run_dir / "eval" / m.stem
        if not (dest / "summary.json").is_file():
            run([sys.executable, "-m", "acas_marl", "evaluate", "--policy", str(m),
                 "--scenario", str(run_dir / "scenario.yaml"), "--episodes", "1000",
                 "--seed", "0", "--out", str(dest), "--overwrite",
                 "--trajectories", "0", "--no-progress"], log)
        out[m.stem] = goal_count(dest / "summary.json")
    return out


def one(out: Path, row: str, seed: int) -> None:
    run_dir = out / f"{row}-s{seed}"
    log = out / f"{row}-s{seed}.log"
    if not (run_dir / "results.json").is_file():
        if not (run_dir / "final_model.zip").is_file():
            _, timeout = ROWS[row]
            if (run_dir / "checkpoints").is_dir() and any((run_dir / "checkpoints").iterdir()):
                cmd = ["--resume", str(run_dir)]
            else:
                cmd = ["--scenario", scenario_path(out, row), "--seed", str(seed),
                       "--timeout", timeout, "--checkpoint-freq", str(FREQ),
                       "--out", str(run_dir)]
            run([sys.executable, "-m", "acas_marl", "train", *cmd, "--no-progress"], log)
        results = evaluate(run_dir, log)
        (run_dir / "results.json").write_text(json.dumps(results, indent=1) + "\n")


def table(out: Path) -> None:
    """Per run: the best model's GOAL count, the best checkpoint's, and the final model's."""
    print("| row | seed | best model (G/C/T) | best checkpoint | final (2^20) |")
    print("|---|---:|---|---|---|")
    for row, seed in QUEUE:
        f = out / f"{row}-s{seed}" / "results.json"
        if not f.is_file():
            print(f"| {row} | {seed} | not run | | |")
            continue
        r = json.loads(f.read_text())

        def show(k: str, r: dict[str, Any] = r) -> str:
            v = r[k]
            return f"{v['goal']}/{v['collision']}/{v['timeout']}"

        ck = [k for k in r if k != "best_model"]
        top = max(ck, key=lambda k: r[k]["goal"])
        last = max(ck)
        print(f"| {row} | {seed} | {show('best_model')} | {show(top)} ({top}) | {show(last)} |")


def figure(out: Path, dest: Path, authors_npz: Path | None = None) -> None:
    """The training curves: GOAL of each run's periodic 10-episode evaluations, and of the
    authors' own run (their ``evaluations.npz``: returns above 500 are goals) if given."""
    import csv

    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    if authors_npz is not None:
        with np.load(authors_npz, allow_pickle=False) as d:
            ax.plot(d["timesteps"], (d["results"] > 500).sum(axis=1), color="k", lw=2,
                    marker="o", ms=3, label="their env, their run (model 11)")
    for row, seed in QUEUE:
        f = out / f"{row}-s{seed}" / "evaluations.csv"
        if not f.is_file():
            continue
        with f.open() as fh:
            rows = list(csv.DictReader(fh))
        ax.plot([int(r["timesteps"]) for r in rows], [int(r["goal"]) for r in rows],
                marker=".", label=f"{row} s{seed}", ls="-" if seed == 0 else "--")
    ax.set_xlabel("training steps")
    ax.set_ylabel("GOAL of 10 evaluation episodes")
    ax.set_xlim(0, STEPS)
    ax.set_ylim(-0.5, 10.5)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    dest.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(dest, dpi=80)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/ablation"))
    p.add_argument("--only", nargs="*", help="ROW-sSEED runs to make (default: the queue)")
    p.add_argument("--table", action="store_true", help="print the table and stop")
    p.add_argument("--figure", type=Path, help="draw the training curves there and stop")
    p.add_argument("--authors-npz", type=Path, help="their run's evaluations.npz, drawn too")
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.table or a.figure:
        if a.table:
            table(a.out)
        if a.figure:
            figure(a.out, a.figure, a.authors_npz)
        return 0
    for row, seed in QUEUE:
        if a.only and f"{row}-s{seed}" not in a.only:
            continue
        one(a.out, row, seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
