"""acas_marl: learned airborne collision avoidance in the ACAS 2D airspace of the paper.

    >>> import acas_marl
    >>> env = acas_marl.parallel_env(scenario="paper")
    >>> obs, infos = env.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

import gymnasium as _gymnasium

from acas_marl.envs.parallel import AcasParallelEnv, EpisodeFinishedError
from acas_marl.sim.scenario import Scenario, paper
from acas_marl.sim.scenario_io import load_scenario
from acas_marl.version import __version__

if "acas_marl/Acas2D-v0" not in _gymnasium.registry:
    # the single-agent reduction, imported lazily by make()
    _gymnasium.register(
        id="acas_marl/Acas2D-v0", entry_point="acas_marl.envs.single_agent:AcasGymEnv"
    )

__all__ = [
    "AcasParallelEnv",
    "EpisodeFinishedError",
    "Scenario",
    "__version__",
    "env",
    "load_scenario",
    "paper",
    "parallel_env",
]


def parallel_env(
    scenario: Scenario | str | None = "paper", render_mode: str | None = None, **overrides: Any
) -> AcasParallelEnv:
    """The PettingZoo parallel env of ``scenario``; every aircraft is an agent."""
    return AcasParallelEnv(scenario=scenario, render_mode=render_mode, **overrides)


def env(
    scenario: Scenario | str | None = "paper", render_mode: str | None = None, **overrides: Any
) -> Any:
    """The AEC version of :func:`parallel_env` (PettingZoo's ``parallel_to_aec``)."""
    from pettingzoo.utils import parallel_to_aec, wrappers

    aec = parallel_to_aec(parallel_env(scenario, render_mode=render_mode, **overrides))
    return wrappers.OrderEnforcingWrapper(aec)
