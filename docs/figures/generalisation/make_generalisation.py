"""Regenerate the tables of docs/generalisation.md.

    python docs/figures/generalisation/make_generalisation.py                 # every run
    python docs/figures/generalisation/make_generalisation.py --only general-s1 --no-docs

Every number of the tables is read from the ``summary.json`` of the ``acas-marl evaluate``
command printed beside it (run through ``acas_marl.cli.main`` into ``--out/SCENARIO/POLICY``;
a run whose summary is already there is read, not rerun, unless named by ``--only``). The
tables replace the lines between ``<!-- generalisation table -->`` and
``<!-- end generalisation table -->`` of docs/generalisation.md. Rows of the reference avoiders
on the shipped scenarios are those of docs/baselines.md (same commands, same encounters); this
script runs them on the held-out scenarios only.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import shlex
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
DOC = ROOT / "docs" / "generalisation.md"
SHIPPED = ("paper", "paper_authors_code", "head_on", "crossing", "overtaking",
           "random_encounters", "two_intruders")
HELDOUT = tuple(f"docs/generalisation/heldout_{n}.yaml" for n in ("fast", "wide", "three"))
#: The three training seeds' policies (run directories of ``acas-marl train --hyperparams
#: general --seed S --out runs/general-sS``); seed 0 is the shipped ``general``.
SEEDS = (0, 1, 2)
SHIPPED_SEED = 0
AVOIDERS = ("fly_to_goal", "mvp", "vo", "mdp")


def policies() -> dict[str, str]:
    """Row name -> ``--policy`` argument."""
    out = {"general": "general"}
    out.update({f"general-s{s}": f"runs/general-s{s}" for s in SEEDS if s != SHIPPED_SEED})
    out["pretrained"] = "pretrained"
    return out


def command(policy: str, scenario: str, episodes: int, oracle: bool, out: Path | None) -> list[str]:
    cmd = ["evaluate", "--policy", policy, "--scenario", scenario, "--episodes", str(episodes),
           "--seed", "0"]
    if oracle:
        cmd.append("--oracle")
    if out is not None:
        cmd += ["--no-progress", "--trajectories", "0", "--out", str(out), "--overwrite"]
    return cmd


def _name(scenario: str) -> str:
    return Path(scenario).stem


def run(name: str, policy: str, scenario: str, episodes: int, oracle: bool, out: Path,
        rerun: bool) -> dict[str, Any] | str:
    from acas_marl.cli import main

    d = out / _name(scenario) / name
    if not rerun and (d / "summary.json").is_file():
        return dict(json.loads((d / "summary.json").read_text()))
    cmd = command(policy, scenario, episodes, oracle, d)
    print("acas-marl " + shlex.join(cmd), file=sys.stderr, flush=True)
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = main(cmd)
    if rc != 0:
        msg = err.getvalue().strip().splitlines()[-1].replace(f"{ROOT}/", "")
        print(f"  refused: {msg}", file=sys.stderr)
        return msg
    return dict(json.loads((d / "summary.json").read_text()))


def _pct(p: float) -> str:
    return f"{100 * p:.3g} %"


def _straight(scenario: str) -> float:
    """The straight line from the ownship's start to its goal circle (m)."""
    from acas_marl.sim.scenario import StartState, value_range
    from acas_marl.sim.scenario_io import resolve_scenario

    own = resolve_scenario(scenario).aircraft[0]
    assert isinstance(own.start, StartState) and own.goal is not None
    x, y = (sum(value_range(v)) / 2 for v in (own.start.x, own.start.y))
    return math.hypot(own.goal.x - x, own.goal.y - y) - own.goal.radius


def row(name: str, r: dict[str, Any] | str, scenario: str, cmd: str, which: str = "policy"
        ) -> str:
    if isinstance(r, str):
        return f"| {name} | | refused: {r.split('error: ')[-1]} | | | | | `{cmd}` |"
    s = r[which]
    o = s["outcomes"]
    n = sum(o.values())
    lo, hi = s["p_nmac_primary_ci95"]
    dt = 0.1 if r.get("applied_settings") else _dt(scenario)
    orc = r.get("oracle", {}).get(which)
    if orc is None:
        cond = "-"
    else:
        cond = (f"{_pct(orc['p_nmac_avoidable'])} ({orc['nmac_avoidable']}/{orc['avoidable']}; "
                f"<= {_pct(orc['ci'][1])})")
    gp = s["goal_path_length"]
    if gp["n"]:
        base = _straight(scenario)
        extra = gp["mean"] - base
        detour = f"{extra:.1f} m ({100 * extra / base:.1f} %)"
    else:
        detour = "- (no GOAL episode)"
    return (f"| {name} | {dt:g} | {100 * o['goal'] / n:.2f} % | {s['nmac_primary']} "
            f"({_pct(s['p_nmac_primary'])}) [{_pct(lo)}, {_pct(hi)}] | {cond} | "
            f"{_pct(s['los_rate'])} | {detour} | `{cmd}` |")


def _dt(scenario: str) -> float:
    from acas_marl.sim.scenario_io import resolve_scenario

    return resolve_scenario(scenario).dt


HEAD = ("| policy | dt (s) | GOAL | NMAC of the ownship (P) [95 % CI] | P(NMAC \\| avoidable) "
        "(NMAC / avoidable; 95 % upper bound) | loss of separation | extra path (GOAL "
        "episodes) | command |")


def tables(episodes: int, out: Path, only: set[str], heldout_episodes: int,
           avoider_episodes: int, rows_run: set[str] | None = None,
           scenarios: tuple[str, ...] = SHIPPED + HELDOUT) -> str:
    """The tables; a row not in ``rows_run`` (None: all) is only read from an earlier run."""
    lines: list[str] = []
    pols = policies()
    for sc in scenarios:
        held = sc in HELDOUT
        n = heldout_episodes if held else episodes
        lines += [f"\n**{_name(sc)}**{' (held out)' if held else ''}\n", HEAD,
                  "|---|---:|---:|---:|---:|---:|---:|---|"]
        rows: list[tuple[str, str, str]] = []  # (name, policy arg, which)
        for name, arg in pols.items():
            rows.append((name, arg, "policy"))
        if held:
            rows.append(("straight flight", "fly_to_goal", "baseline"))
            rows += [(a, a, "policy") for a in AVOIDERS]
        for name, arg, which in rows:
            oracle = name == "general"  # the oracle is slow; computed for the shipped seed
            # the avoiders fly at the scenario's dt 0.01 (10 times the steps): fewer episodes
            n_row = avoider_episodes if held and arg in AVOIDERS else n
            key = "fly_to_goal" if name == "straight flight" else name
            done = (out / _name(sc) / key / "summary.json").is_file()
            if rows_run is not None and key not in rows_run and not done:
                continue
            r = run(key, arg, sc, n_row, oracle, out, rerun=key in only)
            cmd = "acas-marl " + shlex.join(command(arg, sc, n_row, oracle, None))
            lines.append(row(name, r, sc, cmd, which))
    return "\n".join(lines) + "\n"


def worst(out: Path, scenarios: tuple[str, ...]) -> str:
    """The smallest-separation encounter of each general seed on each scenario, replayable."""
    lines = ["\n**Worst encounter of each training seed** (smallest separation; replay with the "
             "command)\n", "| scenario | policy | reset seed | outcome | min separation | replay |",
             "|---|---|---:|---|---:|---|"]
    pols = {k: v for k, v in policies().items() if k.startswith("general")}
    for sc in scenarios:
        for name, arg in pols.items():
            f = out / _name(sc) / name / "summary.json"
            if not f.is_file():
                continue
            w = json.loads(f.read_text())["policy"]["worst"]
            if not w:
                continue
            e = w[0]
            cmd = ("acas-marl " + shlex.join(["render", "--policy", arg, "--scenario", sc,
                                              "--seed", str(e["seed"]), "--out", "encounter.gif"]))
            lines.append(f"| {_name(sc)} | {name} | {e['seed']} | {e['outcome']} | "
                         f"{e['min_d_sep']:.1f} m | `{cmd}` |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10_000)
    ap.add_argument("--heldout-episodes", type=int, default=10_000)
    ap.add_argument("--avoider-episodes", type=int, default=10_000,
                    help="episodes of the reference avoiders on the held-out scenarios (the "
                         "first ones of the learned policies' encounters)")
    ap.add_argument("--out", default="results/generalisation")
    ap.add_argument("--only", nargs="*", default=[], help="rerun these rows (policy names)")
    ap.add_argument("--rows", nargs="*", default=None,
                    help="run only these rows (others are read where an earlier run left them)")
    ap.add_argument("--scenarios", nargs="*", default=None, help="only these scenarios")
    ap.add_argument("--no-docs", action="store_true", help="print the tables, leave the doc")
    args = ap.parse_args(argv)
    scs = tuple(args.scenarios) if args.scenarios else SHIPPED + HELDOUT
    text = tables(args.episodes, Path(args.out), set(args.only), args.heldout_episodes,
                  args.avoider_episodes, None if args.rows is None else set(args.rows), scs)
    text += worst(Path(args.out), scs)
    if args.no_docs:
        print(text)
        return 0
    doc = DOC.read_text()
    a, b = "<!-- generalisation table -->", "<!-- end generalisation table -->"
    head, rest = doc.split(a, 1)
    _, tail = rest.split(b, 1)
    DOC.write_text(f"{head}{a}\n{text}{b}{tail}")
    print(f"wrote {DOC}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
