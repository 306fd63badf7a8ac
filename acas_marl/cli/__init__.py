"""``acas-marl``: train, evaluate, plot and render.

Each subcommand lives in its own module, which provides ``add_arguments(parser)`` and
``run(args) -> int``; this file only dispatches. Errors the user can fix (a bad scenario file, a
missing policy) are :class:`acas_marl.errors.UserError`: the CLI prints the message and exits
with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from acas_marl.errors import UserError
from acas_marl.version import __version__

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("acas_marl.cli.train", "train a PPO policy (the paper's protocol by default)"),
    "evaluate": (
        "acas_marl.cli.evaluate",
        "Monte-Carlo evaluation of a policy against the baseline on the same encounters",
    ),
    "plot": ("acas_marl.cli.plot", "the paper's figures from a run or evaluation directory"),
    "render": ("acas_marl.cli.render", "write a GIF of one encounter"),
    "scenario": ("acas_marl.cli.scenario", "list, show and validate scenario files"),
    "avoiders": ("acas_marl.cli.avoiders", "the scripted avoiders; solve the MDP logic's tables"),
    "estimate": ("acas_marl.cli.estimate", "rare-event P(NMAC): cross-entropy importance sampling"),
    "stress": ("acas_marl.cli.stress", "find likely NMAC encounters, write them replayable"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="acas-marl",
        description="Learned airborne collision avoidance in the ACAS 2D airspace.",
    )

    parser.add_argument("--version", action="version", version=f"acas_marl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        module = importlib.import_module(module_name)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._module.run(args) or 0)
    except UserError as exc:
        print(f"acas-marl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"acas-marl {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `acas-marl evaluate ... | head`: the reader left
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
