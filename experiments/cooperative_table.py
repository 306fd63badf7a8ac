"""The comparison tables and figures of docs/cooperative.md, from ``acas-marl evaluate`` outputs.

Each row is one evaluation directory (its ``summary.json``), labelled ``METHOD:SEED=DIR`` (the
seed may be left out, ``METHOD=DIR``, for a scripted policy)::

    python experiments/cooperative_table.py --title cooperative_four \
        MAPPO:0=results/coop/four/mappo-s0 MAPPO:1=results/coop/four/mappo-s1 ... \
        MVP=results/coop/four/mvp --figure docs/figures/cooperative/four.png

prints a markdown table (every aircraft at its goal, P(NMAC) and loss of separation of any
pair with their 95 % Clopper-Pearson intervals, goals per aircraft, the team's and each
aircraft's extra path, the largest offset from the initial track per aircraft, the minimum
separation) and one line per method with the spread over its seeds; ``--figure`` draws the
two rates per method, one point per seed with its interval. Every evaluation must have flown
the same encounters (scenario name, episodes and reset seeds): the script refuses others.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from acas_marl.evaluation.multi_agent import pct_ci

Row = dict[str, Any]


def parse_label(arg: str) -> tuple[str, int | None, Path]:
    """``METHOD[:SEED]=DIR`` -> (method, seed or None, dir)."""
    label, sep, path = arg.partition("=")
    if not sep or not label or not path:
        raise SystemExit(f"cooperative_table: {arg!r}: expected METHOD[:SEED]=DIR")
    method, _, seed = label.partition(":")
    if seed and not seed.isdigit():
        raise SystemExit(f"cooperative_table: {arg!r}: the seed must be a whole number")
    return method, int(seed) if seed else None, Path(path)


def load_row(method: str, seed: int | None, path: Path) -> Row:
    """The numbers of one row from ``path/summary.json``."""
    f = path / "summary.json"
    try:
        s = json.loads(f.read_text())
        pa = s["per_aircraft"]
        aircraft = pa["aircraft"].values()
        return {
            "method": method, "seed": seed, "dir": str(path), "policy": s.get("policy_name"),
            "scenario": s["scenario"], "episodes": int(s["episodes"]),
            "eval_seed": s.get("seed"), "dt": pa["dt"],
            "p_all_goal": pa["p_all_goal"], "p_all_goal_ci95": pa["p_all_goal_ci95"],
            "p_nmac": pa["p_nmac"], "p_nmac_ci95": pa["p_nmac_ci95"], "nmac": pa["nmac"],
            "los_rate": pa["p_los"], "los_rate_ci95": pa["p_los_ci95"],
            "goals": [a["outcomes"]["goal"] for a in aircraft],
            "team_extra_path_m": pa["total_extra_path_m"],
            "extra_path_m": [a["extra_path_m"] for a in aircraft],
            "max_offset_m": [a["max_offset_m"] for a in aircraft],
            "min_d_sep_m": pa["min_d_sep_m"],
            "training": training(s.get("policy_path")),
        }
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SystemExit(f"cooperative_table: {f}: not a multi-aircraft evaluation of this "
                         f"version ({type(exc).__name__}: {exc})") from None


def training(policy_path: str | None) -> dict[str, float] | None:
    """Agent steps and wall time of the run that wrote ``policy_path`` (its ``state.json``:
    MAPPO / IPPO or SB3 runs), or None for a scripted policy or a file outside a run."""
    if not policy_path:
        return None
    f = Path(policy_path).parent / "state.json"
    try:
        segments = json.loads(f.read_text())["segments"]
        wall = sum(float(g["wall_time_s"]) for g in segments)
        steps = sum(float(g["agent_steps"]) if "agent_steps" in g
                    else float(g["end_timesteps"]) - float(g["start_timesteps"])
                    for g in segments)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return {"agent_steps": steps, "wall_s": wall, "agent_steps_per_s": steps / wall}


def _pct(p: float) -> str:
    return f"{100 * p:.1f}"


def _span(xs: Sequence[float | None], unit: str = " m") -> str:
    v = [x for x in xs if x is not None and x == x]
    if not v:
        return "-"
    lo, hi = min(v), max(v)
    return f"{lo:.1f}{unit}" if abs(hi - lo) < 0.05 else f"{lo:.1f}-{hi:.1f}{unit}"


def _goals(goals: Sequence[int]) -> str:
    return " / ".join(str(g) for g in goals)


def _training(t: dict[str, float] | None) -> str:
    if t is None:
        return "-"
    return (f"{t['agent_steps'] / 1e6:.2f} M, {t['wall_s']:.0f} s "
            f"({t['agent_steps_per_s']:,.0f})")


def table(rows: Sequence[Row]) -> str:
    """The markdown table, one line per row, then one line per method with several seeds."""
    head = ("| method | seed | every aircraft at goal | P(NMAC) any pair | loss of separation "
            "| goals per aircraft | team extra path | extra path per aircraft | largest offset "
            "per aircraft (who gives way) | min separation mean / p05 | training: agent steps, "
            "wall time (agent-steps/s) |")
    out = [head, "|" + "---|" * 11]
    for r in rows:
        team = r["team_extra_path_m"]
        md = r["min_d_sep_m"]
        out.append(
            f"| {r['method']} | {'-' if r['seed'] is None else r['seed']} "
            f"| {pct_ci(r['p_all_goal'], r['p_all_goal_ci95'])} "
            f"| {pct_ci(r['p_nmac'], r['p_nmac_ci95'])} "
            f"| {pct_ci(r['los_rate'], r['los_rate_ci95'])} | {_goals(r['goals'])} "
            f"| {'-' if team is None else f'{team:.1f} m'} | {_span(r['extra_path_m'])} "
            f"| {_span(r['max_offset_m'])} | {md['mean']:.1f} / {md['p05']:.1f} m "
            f"| {_training(r['training'])} |")
    return "\n".join(out)


def spread(rows: Sequence[Row]) -> str:
    """Per method with several seeds: how many seeds reach every aircraft at goal in >= 99 %
    with no NMAC, and the range over seeds of the two rates."""
    lines = []
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        if len(rs) < 2:
            continue
        ok = sum(r["p_all_goal"] >= 0.99 and r["nmac"] == 0 for r in rs)
        g = [r["p_all_goal"] for r in rs]
        n = [r["p_nmac"] for r in rs]
        lines.append(
            f"- {m}: {ok} of {len(rs)} seeds with every aircraft at its goal in >= 99 % and no "
            f"NMAC; every aircraft at goal {_pct(min(g))}-{_pct(max(g))} %, P(NMAC) "
            f"{_pct(min(n))}-{_pct(max(n))} % over the seeds.")
    return "\n".join(lines)


def figure(rows: Sequence[Row], path: Path, title: str) -> None:
    """Every aircraft at goal and P(NMAC) per method: one point per seed, its 95 % interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(r["method"] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(10, 0.5 * len(methods) + 1.6), sharey=True)
    for ax, key, name in ((axes[0], "p_all_goal", "every aircraft at its goal"),
                          (axes[1], "p_nmac", "P(NMAC), any pair")):
        for y, m in enumerate(methods):
            rs = [r for r in rows if r["method"] == m]
            for k, r in enumerate(rs):
                dy = (k - (len(rs) - 1) / 2) * 0.15
                p, (lo, hi) = 100 * r[key], r[f"{key}_ci95"]
                ax.errorbar([p], [y + dy], xerr=[[p - 100 * lo], [100 * hi - p]], fmt="o",
                            ms=4, color=f"C{y}", capsize=2)
        ax.set_xlim(-3, 103)
        ax.set_xlabel(f"{name} (%)")
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(range(len(methods)), methods)
    axes[0].set_ylim(len(methods) - 0.5, -0.5)  # the first method on top
    n = rows[0]["episodes"]
    fig.suptitle(f"{title}: {n} encounters, one point per training seed (95 % intervals)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="+", help="METHOD[:SEED]=DIR of an acas-marl evaluate output")
    ap.add_argument("--title", default="", help="the scenario's name for the figure")
    ap.add_argument("--figure", type=Path, help="write the figure here (PNG)")
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args(argv)
    rows = [load_row(*parse_label(a)) for a in args.rows]
    first = rows[0]
    for r in rows[1:]:
        for k in ("scenario", "episodes", "eval_seed", "dt"):
            if r[k] != first[k]:
                raise SystemExit(f"cooperative_table: {r['dir']}: {k} {r[k]!r} differs from "
                                 f"{first['dir']}'s {first[k]!r}: not the same encounters")
    print(table(rows))
    print()
    print(spread(rows))
    if args.figure:
        figure(rows, args.figure, args.title or first["scenario"])
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
