"""``acas-marl render``: a GIF of one encounter, flown by a policy or the baseline.

The encounter is the one ``AcasParallelEnv.reset(seed=SEED)`` draws, so the ``seed`` column of
an evaluation's ``episodes.csv`` (and its list of worst encounters) replays exactly. Frames
come from the env's ``rgb_array`` renderer; pillow writes the GIF.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from acas_marl.envs.parallel import AcasParallelEnv
from acas_marl.envs.rendering import Renderer
from acas_marl.envs.wrappers import ScriptedAgents
from acas_marl.evaluation.engine import all_controllers
from acas_marl.sim.policies import Policy


def render_encounter(
    scenario: Any,
    controllers: dict[int, Any],
    seed: int,
    frame_every: int = 5,
    width: int = 640,
    title: str | None = None,
    progress: bool = False,
) -> tuple[list[np.ndarray], dict[str, str | None]]:
    """Frames (RGB arrays) of the encounter reset with ``seed`` and each aircraft's outcome.

    Args:
        scenario: the scenario.
        controllers: ``{aircraft index: controller}`` as for the evaluation engine; the others
            fly their scenario policy.
        seed: the env reset seed of the encounter.
        frame_every: draw every n-th step (and the last one).
        width: frame width in pixels.
        title: the frames' title (default: the scenario and the seed).
        progress: show a progress bar over the episode's steps (on stderr).
    """
    from tqdm import tqdm

    ctrl = all_controllers(scenario, controllers)
    base = AcasParallelEnv(scenario, render_mode="rgb_array")
    base._renderer = Renderer(base.scenario, "rgb_array", width_px=width,
                              title=title or f"scenario {scenario.name!r}, seed {seed}")
    names = base.possible_agents
    env = ScriptedAgents(
        base, policies={names[i]: c for i, c in ctrl.items() if isinstance(c, Policy)}
    )
    learned = {names[i]: c for i, c in ctrl.items() if not isinstance(c, Policy)}
    obs, _ = env.reset(seed=seed)
    frames = [np.asarray(base.render())]
    outcome: dict[str, str | None] = dict.fromkeys(names)
    step = 0
    with tqdm(total=scenario.max_steps, desc="render", unit="step", disable=not progress,
              file=sys.stderr, dynamic_ncols=True) as bar:
        while base.agents:
            actions = {}
            for a in env.agents:
                _, info = base.policy_input(a)
                actions[a] = np.asarray(learned[a].act(obs[a][None], info), dtype=np.float64)
            obs, _, _, _, infos = env.step(actions)
            step += 1
            bar.update(1)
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
