"""``acas-marl avoiders``: the scripted avoiders, and the MDP logic's cost tables.

acas-marl avoiders list                                # the avoiders and their defaults
acas-marl avoiders table --scenario paper overtaking   # solve and cache the tables they need
acas-marl avoiders table --force                       # solve again, replacing the cache

The ``mdp`` avoider solves a missing table when it is first flown (seconds); this command does
it ahead of time and says where the tables lie, how many sweeps value iteration took and its
final residual (docs/baselines.md#the-mdp-logic).
"""

from __future__ import annotations

import argparse
import inspect
import math
import sys
from pathlib import Path
from typing import Any

from acas_marl.errors import UserError
from acas_marl.run_record import scenario_for
from acas_marl.sim.avoiders.mdp import scenario_params
from acas_marl.sim.avoiders.mdp_table import cache_dir, get_table, save_table, solve, table_path
from acas_marl.sim.policies import AVOIDERS, policy_class


def add_avoider_period(parser: argparse.ArgumentParser) -> None:
    """``--avoider-period SECONDS`` of ``evaluate`` and ``render``."""
    parser.add_argument("--avoider-period", type=float, default=None, metavar="SECONDS",
                        help="with --policy mvp|vo|mdp: decide every SECONDS (a whole number "
                             "of the scenario's dt) and hold the decision in between "
                             "(default: every step; docs/baselines.md#decision-period)")


def avoider_params(args: argparse.Namespace) -> dict[str, Any]:
    """The constructor arguments ``--avoider-period`` gives the avoider of ``--policy``.

    Raises:
        UserError: ``--avoider-period`` with a policy that is not a scripted avoider, or not a
            positive number.
    """
    period = getattr(args, "avoider_period", None)
    if period is None:
        return {}
    if args.policy not in AVOIDERS:
        raise UserError(f"--avoider-period applies to --policy {'|'.join(AVOIDERS)}, "
                        f"not {args.policy!r}")
    if not (math.isfinite(period) and period > 0):
        raise UserError(f"--avoider-period must be a positive number of seconds, got {period}")
    return {"period": period}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    sub.add_parser("list", help="the scripted avoiders and their constructor defaults")
    table = sub.add_parser("table", help="solve and cache the MDP tables of some scenarios")
    table.add_argument("--scenario", nargs="+", default=["paper"], metavar="NAME|PATH",
                       help="scenarios whose aircraft pairs need tables (default: paper)")
    table.add_argument("--cache", default=None,
                       help=f"cache folder (default {cache_dir()}; or $ACAS_MARL_CACHE)")
    table.add_argument("--force", action="store_true", help="solve again even if cached")
    table.add_argument("--no-progress", action="store_true", help="no sweep-by-sweep output")


def _list() -> None:
    for name in AVOIDERS:
        cls = policy_class(name)
        sig = inspect.signature(cls.__init__)
        params = ", ".join(f"{p.name}={p.default!r}" for p in sig.parameters.values()
                           if p.name != "self" and p.default is not inspect.Parameter.empty
                           and p.name not in ("progress", "cache", "build"))
        doc = (inspect.getdoc(cls) or "").splitlines()[0]
        print(f"{name:<4} {cls.__module__}.{cls.__qualname__}: {doc}\n     defaults: {params}")


def run(args: argparse.Namespace) -> int:
    if args.action == "list":
        _list()
        return 0
    folder = Path(args.cache) if args.cache else None
    for name in args.scenario:
        sc, _ = scenario_for(name)
        for params in scenario_params(sc):
            path = table_path(params, folder)
            what = (f"V {params.v_own:g} / {params.v_int:g} m/s, a_max {params.a_max_own:.4g} / "
                    f"{params.a_max_int:.4g} m/s^2, r_nmac {params.r_nmac:g} m")

            def show(n: int, res: float) -> None:
                if not args.no_progress and (n % 10 == 0 or n < 3):
                    print(f"  sweep {n}: residual {res:.3g}", file=sys.stderr)

            try:
                if args.force:
                    table = solve(params, show)
                    save_table(table, path)
                else:
                    table = get_table(params, folder, progress=show)
            except OSError as exc:
                raise UserError(f"cannot write the table to {path} ({exc})") from None
            print(f"{sc.name}: {what}: {path} ({table.sweeps} sweeps, residual "
                  f"{table.residual:.2g}, solved in {table.build_s:.1f} s)")
    return 0
