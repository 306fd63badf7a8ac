"""A MAPPO / IPPO policy file as a controller of the batched evaluation engine.

The actor of :mod:`acas_marl.training.mappo` is shared by every learning aircraft and reads
only the aircraft's own observation, so one :class:`MappoController` flies each of them
(:func:`acas_marl.evaluation.policy_controllers`), on the engine's whole batch, with the
action the training's evaluations used: the deterministic one (TorchRL's
``InteractionType.DETERMINISTIC`` of the ``TanhNormal`` actor). ``acas-marl evaluate``,
``render`` and ``estimate`` use this loader for files that
:func:`acas_marl.policy_file.is_mappo_policy` recognises, and the SB3 one otherwise
(:func:`acas_marl.cli.evaluate.load_controller`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type

from acas_marl.errors import UserError
from acas_marl.sim.observation import observation_size
from acas_marl.sim.scenario import Scenario
from acas_marl.training.mappo import G, load_policy


class MappoController:
    """Deterministic actions of a MAPPO / IPPO actor on a batch of one aircraft's
    observations.

    The actor's ``MultiAgentMLP`` takes one row per agent of its training scenario; with its
    parameters shared and no centralisation, each row's action depends on that row only, so
    the batch is given to every row and row 0's action is returned.

    Args:
        actor: the actor of :func:`acas_marl.training.mappo.load_policy`.
        arch: its architecture mapping.
        name: how reports name the policy.
    """

    #: The network reads the observations only.
    uses_info = False

    def __init__(self, actor: Any, arch: Mapping[str, Any], name: str = "policy") -> None:
        self.actor = actor.eval()
        self.arch = dict(arch)
        self.name = name
        self.n_agents = int(arch["n_agents"])

    @property
    def obs_dim(self) -> int:
        return int(self.arch["obs_dim"])

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        x = torch.as_tensor(np.ascontiguousarray(obs, dtype=np.float32))
        B = x.shape[0]
        td = TensorDict({G: TensorDict({"observation": x.unsqueeze(1).expand(
            B, self.n_agents, x.shape[1])}, batch_size=(B, self.n_agents))}, batch_size=(B,))
        with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
            self.actor(td)
        a = td.get((G, "action"))[:, 0, 0].numpy().astype(np.float64)
        return np.clip(a, -1.0, 1.0)


def load_mappo_controller(path: str | Path, scenario: Scenario | None = None) -> MappoController:
    """The controller of the MAPPO / IPPO policy file ``path`` (loaded without unpickling).

    Raises:
        UserError: not a loadable policy file, or its observations do not fit ``scenario``.
    """
    torch.set_num_threads(1)
    arch, actor, _critic = load_policy(path)
    ctrl = MappoController(actor, arch, name=str(path))
    if scenario is not None and ctrl.obs_dim != observation_size(scenario):
        raise UserError(
            f"policy {str(path)!r} expects observations of size {ctrl.obs_dim}, but scenario "
            f"{scenario.name!r} gives {observation_size(scenario)} (heading_encoding="
            f"{scenario.observation.heading_encoding!r}, n_intruders="
            f"{scenario.observation.n_intruders}); evaluate it on the scenario it was "
            "trained on (--scenario)")
    return ctrl

