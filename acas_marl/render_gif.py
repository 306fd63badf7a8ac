"""``acas-marl render``: a GIF of one encounter, flown by a policy or the baseline.

The encounter is the one ``AcasParallelEnv.reset(seed=SEED)`` draws, so the ``seed`` column of
an evaluation's ``episodes.csv`` (and its list of worst encounters) replays exactly. Frames
come from the env's ``rgb_array`` renderer; pillow writes the GIF.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", default="baseline",
                        help="SB3 model .zip (or run directory), 'pretrained' or 'baseline' "
                             "(default)")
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


def render_encounter(
    scenario: Any, controllers: dict[int, Any], seed: int, frame_every: int = 5, width: int = 640
) -> tuple[list[np.ndarray], dict[str, str | None]]:
    """Frames (RGB arrays) of the encounter reset with ``seed`` and each aircraft's outcome."""
    from acas_marl.env import AcasParallelEnv
    from acas_marl.evaluation import _normalise_controllers
    from acas_marl.policies import Policy
    from acas_marl.rendering import Renderer
    from acas_marl.wrappers import ScriptedAgents

    ctrl = _normalise_controllers(scenario, controllers)
    base = AcasParallelEnv(scenario, render_mode="rgb_array")
    base._renderer = Renderer(base.scenario, "rgb_array", width_px=width)
    names = base.possible_agents
    env = ScriptedAgents(
        base, policies={names[i]: c for i, c in ctrl.items() if isinstance(c, Policy)}
    )
    learned = {names[i]: c for i, c in ctrl.items() if not isinstance(c, Policy)}
    obs, _ = env.reset(seed=seed)
    frames = [np.asarray(base.render())]
    outcome: dict[str, str | None] = dict.fromkeys(names)
    step = 0
    while base.agents:
        actions = {}
        for a in env.agents:
            _, info = base.policy_input(a)
            actions[a] = np.asarray(learned[a].act(obs[a][None], info), dtype=np.float64)
        obs, _, _, _, infos = env.step(actions)
        step += 1
        for a, info in {**infos, **env.scripted_infos}.items():
            if info.get("outcome") is not None:
                outcome[a] = info["outcome"]
        if step % frame_every == 0 or not base.agents:
            frames.append(np.asarray(base.render()))
    base.close()
    return frames, outcome


def write_gif(frames: list[np.ndarray], path: Path, fps: float) -> None:
    """Write RGB frames as a looping GIF (the last frame held for a second)."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    duration = max(20, round(1000.0 / fps))
    durations = [duration] * (len(images) - 1) + [1000]
    images[0].save(path, save_all=True, append_images=images[1:], duration=durations, loop=0,
                   optimize=False)


def run(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(1)
    from acas_marl.evaluation import (
        baseline_controllers,
        load_policy,
        policy_controllers,
        resolve_policy_arg,
        resolve_scenario_arg,
    )

    if args.frame_every is not None and args.frame_every < 1:
        raise UserError(f"--frame-every must be >= 1, got {args.frame_every}")
    if args.fps <= 0:
        raise UserError(f"--fps must be positive, got {args.fps}")
    if args.width < 64:
        raise UserError(f"--width must be at least 64 pixels, got {args.width}")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    kind, ppath = resolve_policy_arg(args.policy)
    sc, _ = resolve_scenario_arg(args.scenario, ppath)
    if kind == "baseline":
        ctrls = baseline_controllers(sc)
    else:
        assert ppath is not None
        ctrls = policy_controllers(sc, load_policy(ppath, sc))
    out = Path(args.out)
    if out.suffix.lower() != ".gif":
        raise UserError(f"--out {args.out}: the file name must end in .gif")
    if not out.parent.exists():
        raise UserError(f"--out {args.out}: directory {str(out.parent)!r} does not exist")
    frame_every = args.frame_every or max(1, round(0.05 / sc.dt))
    frames, outcome = render_encounter(sc, ctrls, args.seed, frame_every, args.width)
    write_gif(frames, out, args.fps)
    summary = ", ".join(f"{a}: {o}" for a, o in outcome.items())
    print(f"wrote {out} ({len(frames)} frames; {summary})")
    return 0
