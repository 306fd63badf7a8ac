"""``acas-marl scenario``: list the shipped scenarios, show one as YAML, validate files.

acas-marl scenario list
acas-marl scenario show head_on          # every key, defaults filled in
acas-marl scenario validate my.yaml      # exit status 2 and one message if it is invalid
"""

from __future__ import annotations

import argparse

from acas_marl.sim.scenario_io import dump_scenario, list_scenarios, load_scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    sub.add_parser("list", help="the shipped scenarios, with their descriptions")
    show = sub.add_parser("show", help="a scenario as YAML, every key written out")
    show.add_argument("scenario", metavar="NAME|PATH", help="a shipped name or a YAML file")
    validate = sub.add_parser("validate", help="check scenario files; exit status 2 on an error")
    validate.add_argument(
        "paths", nargs="+", metavar="PATH", help="YAML files (or shipped names) to check"
    )


def run(args: argparse.Namespace) -> int:
    if args.action == "list":
        names = list_scenarios()
        width = max((len(n) for n in names), default=0)
        for name in names:
            print(f"{name:<{width}}  {load_scenario(name).description}")
    elif args.action == "show":
        print(dump_scenario(load_scenario(args.scenario)), end="")
    else:
        for path in args.paths:
            sc = load_scenario(path)
            agents = ", ".join(f"{a.name} ({a.control})" for a in sc.aircraft)
            print(f"{path}: ok: scenario {sc.name!r}, {len(sc.aircraft)} aircraft: {agents}")
    return 0
