"""``acas-marl render``: a GIF of one encounter, flown by a policy or the baseline.

The encounter is the one ``AcasParallelEnv.reset(seed=SEED)`` draws, so the ``seed`` column of
an evaluation's ``episodes.csv`` (and its list of worst encounters) replays exactly.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from acas_marl.cli.avoiders import add_avoider_period, avoider_params
from acas_marl.cli.evaluate import load_controller
from acas_marl.errors import UserError
from acas_marl.evaluation.engine import (
    baseline_controllers,
    policy_controllers,
    scripted_controllers,
)
from acas_marl.run_record import apply_policy_settings, resolve_policy, scenario_for
from acas_marl.viz.gif import render_encounter, write_gif


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", default="baseline",
                        help="SB3 model .zip (or run directory), 'pretrained', 'baseline' "
                             "(default) or a scripted avoider: mvp, vo, mdp, fly_to_goal")
    add_avoider_period(parser)
    parser.add_argument("--seed", type=int, default=0,
                        help="env reset seed of the encounter (the 'seed' column of "
                             "episodes.csv; default 0)")
    parser.add_argument("--scenario", default=None,
                        help="scenario name or YAML path (default: the scenario.yaml beside the "
                             "policy if there is one, else paper)")
    parser.add_argument("--out", default="encounter.gif", help="GIF file (default encounter.gif)")
    parser.add_argument("--frame-every", type=int, default=None,
                        help="draw every n-th simulation step (default: 20 frames per "
                             "simulated second, i.e. 5 at dt = 0.01 s and 1 at dt = 0.1 s)")
    parser.add_argument("--fps", type=float, default=20.0,
                        help="GIF frames per second (default 20: real time with the defaults)")
    parser.add_argument("--width", type=int, default=640, help="frame width in pixels")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--trust-policy", action="store_true",
                        help="load the policy with SB3's own loader, which unpickles the file "
                             "and so runs any code it carries: only for files you trust "
                             "(default: the safe loader, PPO/A2C MlpPolicy zips; "
                             "docs/security.md)")


def run(args: argparse.Namespace) -> int:
    if args.frame_every is not None and args.frame_every < 1:
        raise UserError(f"--frame-every must be >= 1, got {args.frame_every}")
    if args.fps <= 0:
        raise UserError(f"--fps must be positive, got {args.fps}")
    if args.width < 64:
        raise UserError(f"--width must be at least 64 pixels, got {args.width}")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    out = Path(args.out)
    if out.suffix.lower() != ".gif":
        raise UserError(f"--out {args.out}: the file name must end in .gif")
    if not out.parent.exists():
        raise UserError(f"--out {args.out}: directory {str(out.parent)!r} does not exist")
    avoider_params(args)  # checked before anything runs
    policy = resolve_policy(args.policy)
    sc, _ = scenario_for(args.scenario, policy)
    applied = None
    if args.scenario is not None:  # another scenario: fly it with the policy's own settings
        sc, applied = apply_policy_settings(sc, policy)
    if policy.kind == "scripted":
        try:
            ctrls = scripted_controllers(sc, policy.name, **avoider_params(args))
        except ValueError as exc:
            raise UserError(f"--policy {policy.name}: {exc}") from None
    elif policy.path is None:
        ctrls = baseline_controllers(sc)
    else:
        import torch

        torch.set_num_threads(1)
        ctrls = policy_controllers(sc, load_controller(policy.path, sc, trust=args.trust_policy))
    frame_every = args.frame_every or max(1, round(0.05 / sc.dt))
    if applied is not None:
        print(f"policy settings applied to the scenario: {applied}", file=sys.stderr)
    label = "baseline (straight flight)" if policy.kind == "baseline" else policy.name
    title = f"scenario {sc.name!r}, policy {label}, seed {args.seed}"
    frames, outcome = render_encounter(sc, ctrls, args.seed, frame_every, args.width, title=title,
                                       progress=not args.no_progress)
    write_gif(frames, out, args.fps)
    summary = ", ".join(f"{a}: {o}" for a, o in outcome.items())
    print(f"wrote {out} ({len(frames)} frames; {summary})")
    return 0
