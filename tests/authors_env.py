"""The authors' environment (Christos-14/gym-ACAS2D), run from its own code, for comparisons.

Their code is never copied into this repository: it is found on this machine, either a work
tree named by ``ACAS_MARL_AUTHORS_REPO`` (the folder holding ``gym_ACAS2D/``) or a work tree
extracted from the bare git mirror named by ``ACAS_MARL_AUTHORS_MIRROR`` (default: the
project machine's ``/work/.mirror/Christos-14+gym-ACAS2D/repo``). Without either, the tests
that need it skip and say why.

Their env imports ``gym`` (old API) and ``pygame``, and only for the Gym base class, the spaces
and the window: ``gym``, ``pygame`` and the wall-clock throttle (``clock.tick(FPS)``) are
replaced here by inert stand-ins while their modules load. Physics, reward and termination are
their code, untouched. Units: their pixels are 5 px = 1 m.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import types
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

#: Their pixels per metre (AIRSPEED 200 px/s = 40 m/s).
PX = 5.0
DEFAULT_MIRROR = "/work/.mirror/Christos-14+gym-ACAS2D/repo"
#: The files of theirs that the env needs (their repository also holds models and logs).
FILES = ("gym_ACAS2D/__init__.py", "gym_ACAS2D/settings.py", "gym_ACAS2D/envs",
         "gym_ACAS2D/models/best_model_1048576_11/best_model.zip")
#: Their shipped best model (SB3 1.1, trained 917,504 steps), relative to the located folder.
BEST_MODEL = "gym_ACAS2D/models/best_model_1048576_11/best_model.zip"


def locate(tmp: Path) -> tuple[Path | None, str]:
    """The folder holding their ``gym_ACAS2D`` package, or None and the reason."""
    repo = os.environ.get("ACAS_MARL_AUTHORS_REPO")
    if repo:
        p = Path(repo)
        if (p / "gym_ACAS2D" / "envs" / "game.py").is_file():
            return p, ""
        return None, f"ACAS_MARL_AUTHORS_REPO={repo} holds no gym_ACAS2D/envs/game.py"
    mirror = Path(os.environ.get("ACAS_MARL_AUTHORS_MIRROR", DEFAULT_MIRROR))
    if not mirror.is_dir():
        return None, (
            "the authors' code (github.com/Christos-14/gym-ACAS2D) is not on this machine: set "
            "ACAS_MARL_AUTHORS_REPO to a work tree of it, or ACAS_MARL_AUTHORS_MIRROR to a bare "
            f"git mirror of it (default {DEFAULT_MIRROR})"
        )
    out = tmp / "gym-ACAS2D"
    out.mkdir(parents=True, exist_ok=True)
    try:
        archive = subprocess.run(
            ["git", f"--git-dir={mirror}", "archive", "HEAD", *FILES],
            check=True, capture_output=True,
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True,
                       capture_output=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        return None, f"cannot extract the authors' code from {mirror}: {exc}"
    return out, ""


def _stubs() -> dict[str, types.ModuleType]:
    """Inert ``gym`` and ``pygame``: what their env touches, doing nothing."""
    gym = types.ModuleType("gym")
    spaces = types.ModuleType("gym.spaces")
    envs = types.ModuleType("gym.envs")
    registration = types.ModuleType("gym.envs.registration")

    class Env:
        pass

    class Box:
        def __init__(self, low: Any = None, high: Any = None, shape: Any = None,
                     dtype: Any = None) -> None:
            self.low, self.high, self.shape, self.dtype = low, high, shape, dtype

    gym.Env = Env  # type: ignore[attr-defined]
    spaces.Box = Box  # type: ignore[attr-defined]
    gym.spaces = spaces  # type: ignore[attr-defined]
    registration.register = lambda **kwargs: None  # type: ignore[attr-defined]
    envs.registration = registration  # type: ignore[attr-defined]
    gym.envs = envs  # type: ignore[attr-defined]

    class Anything:
        """Any attribute, any call: returns itself (windows, images, fonts)."""

        def __getattr__(self, name: str) -> Anything:
            return self

        def __call__(self, *args: Any, **kwargs: Any) -> Anything:
            return self

    class Clock:
        def tick(self, fps: float = 0) -> int:  # their throttle to FPS frames of wall time
            return 0

    pygame = types.ModuleType("pygame")
    anything = Anything()
    for name in ("display", "image", "font", "draw", "event"):
        setattr(pygame, name, anything)
    pygame.init = anything  # type: ignore[attr-defined]
    pygame.QUIT = -1  # type: ignore[attr-defined]
    pygame.time = types.SimpleNamespace(Clock=Clock)  # type: ignore[attr-defined]
    return {"gym": gym, "gym.spaces": spaces, "gym.envs": envs,
            "gym.envs.registration": registration, "pygame": pygame}


@contextmanager
def authors_modules(root: Path) -> Iterator[types.SimpleNamespace]:
    """Their ``environment``, ``game`` and ``settings`` modules, loaded from ``root`` with the
    stand-ins; ``sys.modules`` and ``sys.path`` are restored afterwards."""
    saved = dict(sys.modules)
    sys.path.insert(0, str(root))
    try:
        sys.modules.update(_stubs())
        for name in [m for m in sys.modules if m == "gym_ACAS2D" or m.startswith("gym_ACAS2D.")]:
            del sys.modules[name]
        ns = types.SimpleNamespace(
            environment=importlib.import_module("gym_ACAS2D.envs.environment"),
            game=importlib.import_module("gym_ACAS2D.envs.game"),
            settings=importlib.import_module("gym_ACAS2D.settings"),
        )
        yield ns
    finally:
        sys.path.remove(str(root))
        for name in list(sys.modules):
            if name not in saved:
                del sys.modules[name]
        sys.modules.update(saved)


def start(env: Any, init: Any) -> Any:
    """Put their env in the encounter ``init`` (acas_marl's (x m, y m, psi deg) per aircraft,
    shape (2, 3)) and return its first observation, as their ``reset`` would."""
    env.reset()
    g = env.game
    g.player.x, g.player.y, g.player.psi = init[0, 0] * PX, init[0, 1] * PX, float(init[0, 2])
    t = g.traffic[0]
    t.x, t.y, t.psi = init[1, 0] * PX, init[1, 1] * PX, float(init[1, 2])
    g.steps = 0  # reset's observation counted one step; observe again from the new state
    return g.observe()
