"""The ``info`` dict of an aircraft, built from the core's raw outputs: one builder for the
PettingZoo env, the single-agent env and the batched VecEnv, so every consumer sees the same
keys and values.

Keys (SI units, angles in degrees): every field of :data:`acas_marl.sim.core.OUTPUT_FIELDS`
but ``intruder`` and ``reward`` (the geometry ``d_sep``, ``d_cpa``, ``v_closing``, the goal
geometry ``d_goal``, ``d_dev``, ``phi_goal`` (aircraft with a goal only), each reward component,
the safety ``cost``), then ``intruder`` (the name of the most threatening other aircraft, or
None) and ``outcome`` (``"goal"``, ``"collision"``, ``"timeout"``, or None while flying).

With ``numeric=True`` every value is a number, for consumers that stack infos into tensors
(TorchRL's ``PettingZooWrapper``): ``intruder`` is the index of that aircraft in the scenario
(-1 for none) and ``outcome`` the :class:`acas_marl.sim.outcome.Outcome` code (1 while
flying, then 2 goal, 3 collision, 4 timeout), both ``int``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from acas_marl.sim.core import O_INTRUDER, OUTPUT_FIELDS, Core
from acas_marl.sim.outcome import outcome_label
from acas_marl.sim.scenario import Scenario

#: Info keys of every aircraft, in order; an aircraft without a goal lacks ``GOAL_KEYS``.
INFO_KEYS: tuple[str, ...] = tuple(k for k in OUTPUT_FIELDS if k not in ("intruder", "reward"))
#: Keys only an aircraft with a goal has.
GOAL_KEYS: tuple[str, ...] = ("d_goal", "d_dev", "phi_goal")


class InfoBuilder:
    """Builds aircraft ``index``'s infos of ``scenario`` from a :class:`Core`'s arrays."""

    def __init__(self, scenario: Scenario, index: int, numeric: bool = False) -> None:
        self.index = index
        self.numeric = bool(numeric)
        has_goal = scenario.aircraft[index].goal is not None
        self.keys: tuple[str, ...] = (
            INFO_KEYS if has_goal else tuple(k for k in INFO_KEYS if k not in GOAL_KEYS)
        )
        self._cols = np.asarray([OUTPUT_FIELDS.index(k) for k in self.keys], dtype=np.int64)
        self._names: Sequence[str] = scenario.agents

    def one(self, core: Core, e: int) -> dict[str, Any]:
        """The info of encounter ``e``."""
        return self.many(core, np.array([e]))[0]

    def many(self, core: Core, encounters: np.ndarray | None = None) -> list[dict[str, Any]]:
        """The infos of ``encounters`` (default: all), in order."""
        i = self.index
        O = core.O[:, i] if encounters is None else core.O[encounters, i]
        status = core.status[:, i] if encounters is None else core.status[encounters, i]
        rows = O[:, self._cols].tolist()
        intruders = O[:, O_INTRUDER].astype(np.int64).tolist()
        names, keys = self._names, self.keys
        out = []
        if self.numeric:
            for row, j, s in zip(rows, intruders, status.tolist(), strict=True):
                num: dict[str, Any] = dict(zip(keys, row, strict=True))
                num["intruder"] = j if j >= 0 else -1
                num["outcome"] = int(s)
                out.append(num)
            return out
        for row, j, s in zip(rows, intruders, status.tolist(), strict=True):
            info: dict[str, Any] = dict(zip(keys, row, strict=True))
            info["intruder"] = names[j] if j >= 0 else None
            info["outcome"] = outcome_label(s)
            out.append(info)
        return out
