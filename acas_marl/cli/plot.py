"""``acas-marl plot``: the paper's figures from an evaluation or training run directory."""

from __future__ import annotations

import argparse
from pathlib import Path

from acas_marl.errors import UserError
from acas_marl.viz.figures import make_plots


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", help="evaluation directory (acas-marl evaluate --out) or "
                                    "training run directory")
    parser.add_argument("--out", default=None, help="where to write the PNGs (default: DIR)")
    parser.add_argument("--scenario", default=None,
                        help="scenario for the reward-component figure (default: the run's)")
    parser.add_argument("--dpi", type=int, default=120, help="resolution (default 120)")


def run(args: argparse.Namespace) -> int:
    directory = Path(args.dir)
    if not directory.is_dir():
        raise UserError(f"{args.dir} is not a directory")
    if args.dpi < 10:
        raise UserError(f"--dpi must be at least 10, got {args.dpi}")
    out = Path(args.out) if args.out is not None else directory
    written = make_plots(directory, out, args.scenario, args.dpi)
    for p in written:
        print(f"wrote {p}")
    return 0
