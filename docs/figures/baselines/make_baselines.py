"""Regenerate the table and figures of docs/baselines.md.

    python docs/figures/baselines/make_baselines.py                      # 10^4 encounters each
    python docs/figures/baselines/make_baselines.py --episodes 500 --no-docs   # a quick look

For every scenario and policy it runs ``acas-marl evaluate --policy P --scenario S --episodes N
--seed 0 --oracle`` (through ``acas_marl.cli.main``, into ``--out/S/P``), so every number of the
table is read from the ``summary.json`` of the command printed beside it; then it draws the
tracks of one encounter per scenario for every policy. The table replaces the lines between the
markers ``<!-- baselines table -->`` and ``<!-- end baselines table -->`` of docs/baselines.md.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shlex
import sys
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
DOC = ROOT / "docs" / "baselines.md"
SCENARIOS = ("paper", "paper_authors_code", "head_on", "crossing", "overtaking",
             "random_encounters", "two_intruders")
POLICIES = ("fly_to_goal", "mvp", "vo", "mdp", "pretrained")
#: The straight line to the goal circle of every shipped scenario: d_goal(0) - R_goal (m).
STRAIGHT_M = 281.6 - 28.8
SPEED = 40.0


def command(policy: str, scenario: str, episodes: int, out: Path) -> list[str]:
    return ["evaluate", "--policy", policy, "--scenario", scenario, "--episodes", str(episodes),
            "--seed", "0", "--oracle", "--no-progress", "--trajectories", "0", "--out",
            str(out), "--overwrite"]


def run_all(episodes: int, out: Path,
            only: tuple[str, ...] = POLICIES) -> dict[tuple[str, str], dict[str, Any] | str]:
    """Run the commands (those of the policies ``only``; the others' results are read from
    ``out`` where an earlier run left them)."""
    from acas_marl.cli import main

    results: dict[tuple[str, str], dict[str, Any] | str] = {}
    for sc in SCENARIOS:
        for pol in POLICIES:
            d = out / sc / pol
            if pol not in only and (d / "summary.json").is_file():
                results[(sc, pol)] = json.loads((d / "summary.json").read_text())
                continue
            cmd = command(pol, sc, episodes, d)
            print("acas-marl " + shlex.join(cmd), file=sys.stderr, flush=True)
            err = io.StringIO()
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                rc = main(cmd)
            if rc != 0:
                results[(sc, pol)] = err.getvalue().strip().splitlines()[-1].replace(
                    f"{ROOT}/", "")
                print(f"  refused: {results[(sc, pol)]}", file=sys.stderr)
                continue
            results[(sc, pol)] = json.loads((d / "summary.json").read_text())
    return results


def _pct(p: float) -> str:
    return f"{100 * p:.3g} %"


def _row(name: str, s: dict[str, Any], oracle: dict[str, Any], dt: float, cmd: str) -> str:
    o = s["outcomes"]
    n = sum(o.values())
    lo, hi = s["p_nmac_ci95"]
    c_hi = oracle["ci"][1]
    gp = s["goal_path_length"]
    gt = s["goal_time"]
    if gp["n"]:
        extra = gp["mean"] - STRAIGHT_M
        detour = (f"{extra:.1f} m ({100 * extra / STRAIGHT_M:.1f} %), "
                  f"{gt['mean'] - STRAIGHT_M / SPEED:.2f} s")
    else:
        detour = "- (no GOAL episode)"
    return (f"| {name} | {dt:g} | {_pct(o['goal'] / n)} | {_pct(s['p_nmac'])} "
            f"[{_pct(lo)}, {_pct(hi)}] | {_pct(oracle['p_nmac_avoidable'])} "
            f"({oracle['nmac_avoidable']}/{oracle['avoidable']}; <= {_pct(c_hi)}) | "
            f"{_pct(s['los_rate'])} | {detour} | `{cmd}` |")


def table(results: dict[tuple[str, str], dict[str, Any] | str], episodes: int) -> str:
    lines: list[str] = []
    head = ("| policy | dt (s) | GOAL | P(NMAC) [95 % CI] | P(NMAC \\| avoidable) (NMAC / "
            "avoidable; 95 % upper bound) | loss of separation | extra path, extra time "
            "(GOAL episodes) | command |")
    for sc in SCENARIOS:
        first = next((r for (s, _), r in results.items() if s == sc and isinstance(r, dict)),
                     None)
        if first is None:
            continue
        unav = first["oracle"]["policy"]["unavoidable"]
        lines += [f"\n**{sc}** ({unav} of {first['episodes']} encounters unavoidable at dt = "
                  f"0.01 s)\n", head, "|---|---:|---:|---:|---:|---:|---:|---|"]
        for pol in POLICIES:
            r = results[(sc, pol)]
            cmd = "acas-marl " + shlex.join([*command(pol, sc, episodes, Path("OUT"))[:9],
                                             "--oracle"])
            if isinstance(r, str):
                lines.append(f"| {pol} | | refused: {r.split('error: ')[-1]} | | | | | `{cmd}` |")
                continue
            dt = 0.1 if r.get("applied_settings") else 0.01
            if pol == "fly_to_goal":  # its run's baseline is straight flight
                lines.append(_row("straight flight", r["baseline"], r["oracle"]["baseline"],
                                  dt, cmd))
            name = pol if pol != "pretrained" else "pretrained (learned)"
            if pol == "pretrained":
                unav_p = r["oracle"]["policy"]["unavoidable"]
                name += f"; {unav_p} unavoidable at dt 0.1"
            lines.append(_row(name, r["policy"], r["oracle"]["policy"], dt, cmd))
    return "\n".join(lines) + "\n"


def figures(out: Path) -> list[Path]:
    """Tracks of one conflict per scenario (the first encounter of ``--seed 0`` in which the
    ownship collides flying straight) for every policy."""
    import matplotlib.pyplot as plt

    from acas_marl.evaluation.controllers import load_policy
    from acas_marl.evaluation.engine import (
        baseline_controllers,
        policy_controllers,
        run_batched,
        scripted_controllers,
    )
    from acas_marl.run_record import apply_policy_settings, resolve_policy
    from acas_marl.seeding import eval_seeds
    from acas_marl.sim.scenario_io import resolve_scenario

    names = ("paper", "head_on", "crossing", "overtaking", "random_encounters", "two_intruders")
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5))
    colours = {"straight": "0.5", "fly_to_goal": "tab:brown", "mvp": "tab:blue",
               "vo": "tab:green", "mdp": "tab:red", "pretrained": "tab:purple"}
    for ax, name in zip(axes.flat, names, strict=True):
        sc = resolve_scenario(name)
        seeds = eval_seeds(0, 200)
        base = run_batched(sc, seeds, baseline_controllers(sc))
        k = int(np.flatnonzero(base.outcome[:, 0] == 2)[0])  # the ownship's NMAC
        seed = seeds[k : k + 1]
        for pol, colour in colours.items():
            scn = sc
            if pol == "straight":
                ctrl = baseline_controllers(sc)
            elif pol == "pretrained":
                rec = resolve_policy("pretrained")
                try:
                    scn, _ = apply_policy_settings(sc, rec)
                except Exception:  # observes one intruder: refused on two_intruders
                    continue
                assert rec.path is not None
                ctrl = policy_controllers(scn, load_policy(rec.path, scn))
            else:
                ctrl = scripted_controllers(sc, pol)
            r = run_batched(scn, seed, ctrl, record=1)
            assert r.trajectories is not None
            tr = r.trajectories[0]
            ok = ~np.isnan(tr[:, 0, 1])
            end = {1: "goal", 2: "NMAC", 3: "timeout"}.get(int(r.outcome[0, 0]), "?")
            ax.plot(tr[ok, 0, 1], tr[ok, 0, 2], color=colour, lw=1.6, label=f"{pol} ({end})")
            if pol == "mvp":  # the intruders fly straight: their whole tracks, from o
                for j in range(1, tr.shape[1]):
                    okj = ~np.isnan(tr[:, j, 1])
                    ax.plot(tr[okj, j, 1], tr[okj, j, 2], color="k", lw=1.0, ls="--",
                            label="intruder" if j == 1 else None)
                    ax.plot(tr[okj, j, 1][:1], tr[okj, j, 2][:1], "ko", ms=4)
        goal = sc.aircraft[0].goal
        assert goal is not None
        ax.add_patch(plt.Circle((goal.x, goal.y), goal.radius, fill=False, color="0.3", lw=0.8))
        ax.set_title(f"{name}, seed {int(seed[0])}", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(-10, sc.airspace.width + 10)
        ax.set_ylim(-10, sc.airspace.height + 10)
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle("The ownship's track in one conflict per scenario (the first encounter of "
                 "--seed 0 in which it collides flying straight); intruders dashed, from o")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    path = out / "tracks.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def policy_map(out: Path) -> Path:
    """The MDP logic's advisory after COC for an intruder at each position around the
    ownship (flying East), for four relative headings: the paper's aircraft pair."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from acas_marl.sim.avoiders.mdp_table import MDPParams, get_table, interp_max

    params = MDPParams()
    table = get_table(params)
    k = params.switch_costs()
    xs = np.linspace(-150, 250, 201)
    ys = np.linspace(-150, 150, 151)
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.2))
    cmap = ListedColormap(["white", "#9ecae1", "#fdae6b", "#3182bd", "#e6550d"])
    q = np.zeros(5)
    for ax, rel in zip(axes, (180.0, 90.0, -90.0, 0.0), strict=True):
        adv = np.zeros((ys.size, xs.size))
        for iy, y in enumerate(ys):
            for ix, x in enumerate(xs):
                q[:] = 0.0
                interp_max(table.C, np.asarray(params.r_grid), float(np.hypot(x, y)),
                           float(np.arctan2(y, x)), float(np.radians(rel)), q)
                adv[iy, ix] = np.argmin(k[0] + q)
        ax.imshow(adv, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]), cmap=cmap,
                  vmin=-0.5, vmax=4.5, interpolation="nearest")
        ax.arrow(-20, 0, 30, 0, width=3, color="k")
        ax.add_patch(plt.Circle((0, 0), params.r_nmac, fill=False, color="k", lw=0.8))
        ax.set_title(f"intruder heading {rel:+.0f} deg relative", fontsize=10)
        ax.set_xlabel("intruder x ahead (m)")
    axes[0].set_ylabel("intruder y to the left (m)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(i), ec="0.5") for i in range(5)]
    fig.legend(handles, ["COC", "weak left", "weak right", "strong left", "strong right"],
               loc="lower center", ncol=5)
    fig.suptitle("MDP logic: the advisory after COC where the intruder is (ownship at the "
                 "origin flying East; 40 m/s both, NMAC circle 19.2 m)")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    path = out / "mdp_policy.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10_000)
    ap.add_argument("--out", default="results/baselines")
    ap.add_argument("--no-docs", action="store_true", help="print the table, leave the doc")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--only", nargs="+", default=list(POLICIES), choices=POLICIES,
                    help="run only these policies; read the others' results from --out")
    args = ap.parse_args(argv)
    results = run_all(args.episodes, Path(args.out), tuple(args.only))
    text = table(results, args.episodes)
    print(text)
    if not args.no_docs:
        doc = DOC.read_text()
        a, b = "<!-- baselines table -->\n", "<!-- end baselines table -->"
        i, j = doc.index(a) + len(a), doc.index(b)
        DOC.write_text(doc[:i] + text + doc[j:])
    if not args.no_figures:
        for p in [*figures(HERE), policy_map(HERE)]:
            print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
