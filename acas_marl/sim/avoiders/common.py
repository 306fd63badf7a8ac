"""What the avoiders share: the aircraft they fly, the traffic they see, the heading loop.

An avoider chooses a target heading each step and turns towards it through the same heading
loop as :class:`acas_marl.sim.policies.FlyToGoal`, ``a_lat = V (target - psi) / tau``,
clipped to ``a_lat_max``; with ``tau`` at most the step ``dt`` the loop is dead-beat (the
target is reached in one step where the limit allows).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit

from acas_marl.sim.policies import FlyToGoal
from acas_marl.sim.scenario import AircraftSpec, Scenario

#: The traffic keys of :meth:`acas_marl.sim.core.Core.policy_input` the avoiders read.
TRAFFIC_KEYS = ("traffic_x", "traffic_y", "traffic_psi", "traffic_status")


@njit(cache=True, error_model="numpy")
def wrap_pi(a: float) -> float:
    """An angle (rad) wrapped to [-pi, pi) (up to rounding at the ends)."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@njit(cache=True, error_model="numpy")
def heading_action(psi: float, target: float, speed: float, a_max: float, tau: float) -> float:
    """The action in [-1, 1] that turns from ``psi`` towards ``target`` (rad):
    ``V wrap(target - psi) / tau`` as a fraction of ``a_max``, clipped."""
    a = speed * wrap_pi(target - psi) / tau / a_max
    if a > 1.0:
        return 1.0
    if a < -1.0:
        return -1.0
    return a


class Avoider(FlyToGoal):
    """Base class of the scripted avoiders: a goal to return to and the scenario's aircraft.

    Args:
        tau: time constant (s) of the heading loop; values below the scenario's ``dt`` act as
            ``dt`` (dead-beat).

    After :meth:`bind`: ``index`` (the aircraft's index in the scenario), ``speeds``,
    ``a_lat_max`` and ``r_collision`` of every aircraft (arrays of shape (N,)), ``d_safe``
    (the scenario's D_safe for this aircraft, m) and ``tau_eff`` (``max(tau, dt)``).
    """

    def __init__(self, tau: float = 0.1) -> None:
        super().__init__(tau)

    def bind(self, aircraft: AircraftSpec, scenario: Scenario) -> None:
        super().bind(aircraft, scenario)
        self.scenario = scenario
        self.index = scenario.index(aircraft.name)
        self.speeds = np.array([ac.speed_fixed for ac in scenario.aircraft], dtype=np.float64)
        self.a_lat_max = np.array([ac.a_lat_max for ac in scenario.aircraft], dtype=np.float64)
        self.r_collision = np.array(
            [ac.r_collision for ac in scenario.aircraft], dtype=np.float64
        )
        self.d_safe = scenario.reward.d_safe_factor * aircraft.r_collision
        self.tau_eff = max(self.tau, scenario.dt)

    def traffic(
        self, info: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every aircraft's ``x``, ``y``, ``psi`` (deg) and status, shape (B, N), from ``info``.

        Raises:
            ValueError: ``info`` lacks the traffic fields (it did not come from
                :meth:`acas_marl.sim.core.Core.policy_input`), or they have the wrong shape.
        """
        missing = [k for k in TRAFFIC_KEYS if k not in info]
        if missing:
            raise ValueError(
                f"{type(self).__name__} needs every aircraft's state: the policy input lacks "
                f"{missing} (pass Core.policy_input(i), as the envs and the engine do)"
            )
        out = tuple(np.asarray(info[k]) for k in TRAFFIC_KEYS)
        n = len(self.speeds)
        if any(a.ndim != 2 or a.shape[1] != n for a in out):
            raise ValueError(
                f"{type(self).__name__}: traffic fields must have shape (B, {n}), got "
                f"{[a.shape for a in out]}"
            )
        return out  # type: ignore[return-value]

    def own(self, info: Mapping[str, np.ndarray]) -> tuple[np.ndarray, ...]:
        """The aircraft's ``x``, ``y``, ``psi`` (deg) and goal bearing ``phi_goal`` (deg), (B,)."""
        return tuple(
            np.ascontiguousarray(info[k], dtype=np.float64) for k in ("x", "y", "psi", "phi_goal")
        )
