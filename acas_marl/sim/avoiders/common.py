"""What the avoiders share: the aircraft they fly, the traffic they see, the heading loop, and
when they decide.

**Decisions.** By default an avoider decides every step (a target heading, or "fly to the
goal"; the MDP logic an advisory). With a *decision period* (``period`` seconds, a whole number
of the scenario's steps ``dt``) it decides once per period and holds the decision in between,
as the operational logics do: BlueSky runs conflict detection and resolution every ``asas_dt``
(1 s by default) and its autopilot follows the resolution in between; ACAS Xu advises at 1 Hz.
Each logic plans on the assumption that the other aircraft keep their velocities, so a held
decision is dropped, and a new one made at once, the step any other aircraft's heading or
status differs from what it was at the decision: against straight traffic the period holds,
against an aircraft that avoids too (a cooperative pair) the logic decides every step while the
other turns. The decision times are those of each encounter's own clock (steps 0, k, 2k, ...
with ``k`` = period / dt, unless an intruder changed), so an encounter flies the same alone as
in a batch; the memory is kept per encounter slot (the ``slot`` field of
:meth:`acas_marl.sim.core.Core.policy_input`). docs/baselines.md ("Decision period") measures
what a period changes.

**Heading loop.** The aircraft turns towards its target every step through the same heading
loop as :class:`acas_marl.sim.policies.FlyToGoal`, ``a_lat = V (target - psi) / tau``,
clipped to ``a_lat_max``; with ``tau`` at most the step ``dt`` the loop is dead-beat (the
target is reached in one step where the limit allows).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit

from acas_marl.sim.core import ACTIVE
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


#: What :func:`decisions` remembers of an aircraft that is not flying (no heading is this).
GONE = -1.0e9


def period_steps(period: float | None, dt: float, who: str) -> int:
    """The decision period in steps of ``dt``: ``period / dt``, which must be a whole number
    (to 1e-6); None: one step.

    Raises:
        ValueError: a ``period`` below ``dt`` or not a multiple of it.
    """
    if period is None:
        return 1
    k = period / dt
    n = round(k)
    if n < 1 or abs(n - k) > 1e-6 * max(1.0, k):
        raise ValueError(f"{who}: period {period:g} s must be a whole number (>= 1) of the "
                         f"scenario's time step dt = {dt:g} s")
    return int(n)


@njit(cache=True, error_model="numpy")
def decisions(
    t: np.ndarray,
    inv_dt: float,
    k: int,
    slot: np.ndarray,
    own: int,
    tpsi_deg: np.ndarray,
    tstatus: np.ndarray,
    nxt: np.ndarray,
    seen: np.ndarray,
    due: np.ndarray,
) -> None:
    """Which rows decide now (module docstring); the slots' memory is updated for them.

    Args:
        t: each row's time (s), shape (B,); ``inv_dt``: 1 / dt; ``k``: the period in steps.
        slot: each row's encounter slot, shape (B,), indices of ``nxt`` and ``seen``.
        own: the deciding aircraft's index.
        tpsi_deg, tstatus: every aircraft's heading (deg) and status, shape (B, N).
        nxt: each slot's next decision step, shape (S,).
        seen: each slot's record of the other aircraft's headings at its last decision
            (:data:`GONE` for one not flying), shape (S, N).
        due: written: whether each row decides, shape (B,): its aircraft flies and its episode
            is at step 0, at or past ``nxt[s]``, or another aircraft's heading or status
            differs from ``seen[s]``. For those rows ``nxt[s]`` moves ``k`` steps on and
            ``seen[s]`` is renewed.
    """
    B, N = tstatus.shape
    for b in range(B):
        if tstatus[b, own] != ACTIVE:
            due[b] = False
            continue
        s = slot[b]
        step = int(t[b] * inv_dt + 0.5)
        d = step == 0 or step >= nxt[s]
        if not d:
            for j in range(N):
                if j != own:
                    h = tpsi_deg[b, j] if tstatus[b, j] == ACTIVE else GONE
                    if h != seen[s, j]:
                        d = True
                        break
        if d:
            nxt[s] = step + k
            for j in range(N):
                seen[s, j] = tpsi_deg[b, j] if tstatus[b, j] == ACTIVE else GONE
        due[b] = d


def grown(a: np.ndarray, n: int, fill: float) -> np.ndarray:
    """``a`` extended to ``n`` rows with ``fill`` (``a`` itself where long enough)."""
    if a.shape[0] >= n:
        return a
    out = np.full((n, *a.shape[1:]), fill, dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


class Avoider(FlyToGoal):
    """Base class of the scripted avoiders: a goal to return to and the scenario's aircraft.

    Args:
        tau: time constant (s) of the heading loop; values below the scenario's ``dt`` act as
            ``dt`` (dead-beat).
        period: decision period (s), a whole number of the scenario's ``dt`` (module
            docstring); None: every step.

    After :meth:`bind`: ``index`` (the aircraft's index in the scenario), ``speeds``,
    ``a_lat_max`` and ``r_collision`` of every aircraft (arrays of shape (N,)), ``d_safe``
    (the scenario's D_safe for this aircraft, m), ``tau_eff`` (``max(tau, dt)``) and
    ``period_steps`` (the decision period in steps).

    Raises:
        ValueError: a ``period`` that is not a positive number (at construction), or not a
            whole number of the scenario's ``dt`` (at :meth:`bind`).
    """

    def __init__(self, tau: float = 0.1, period: float | None = None) -> None:
        super().__init__(tau)
        if period is not None and not (math.isfinite(period) and period > 0):
            raise ValueError(f"{type(self).__name__}: period must be positive, got {period}")
        self.period = period
        self._next = np.zeros(0, dtype=np.int64)
        self._seen = np.zeros((0, 0))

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
        self.period_steps = period_steps(self.period, scenario.dt, type(self).__name__)
        self._next = np.zeros(0, dtype=np.int64)
        self._seen = np.zeros((0, len(scenario.aircraft)))

    def slots(self, info: Mapping[str, np.ndarray], n: int) -> np.ndarray:
        """Each row's encounter slot (``info["slot"]``, else the row numbers), with the memory
        of the slots (:meth:`grow`) grown to hold them.

        Raises:
            ValueError: a negative slot.
        """
        if "slot" in info:
            slot = np.ascontiguousarray(info["slot"], dtype=np.int64)
            if slot.size and int(slot.min()) < 0:
                raise ValueError(f"{type(self).__name__}: info['slot'] must hold encounter "
                                 f"slots >= 0, found {int(slot.min())}")
        else:
            slot = np.arange(n, dtype=np.int64)
        need = int(slot.max()) + 1 if slot.size else 0
        if need > self._next.size:
            self.grow(need)
        return slot

    def grow(self, n: int) -> None:
        """Make the per-slot memory hold ``n`` slots, keeping what it holds; subclasses with
        more memory extend it (:func:`grown`)."""
        self._next = grown(self._next, n, 0)
        self._seen = grown(self._seen, n, GONE)

    def due(self, info: Mapping[str, np.ndarray], slot: np.ndarray) -> np.ndarray:
        """Which rows decide now (:func:`decisions`), shape (B,); the memory is updated. Every
        row where the period is one step (the kernels skip the rows not flying)."""
        if self.period_steps == 1:
            return np.ones(slot.shape[0], dtype=np.bool_)
        due = np.empty(slot.shape[0], dtype=np.bool_)
        decisions(self.clock(info), 1.0 / self.dt, self.period_steps, slot, self.index,
                  np.asarray(info["traffic_psi"], dtype=np.float64),
                  np.asarray(info["traffic_status"]), self._next, self._seen, due)
        return due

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
        """The aircraft's ``x``, ``y``, ``psi`` (deg) and goal bearing ``phi_goal`` (deg), (B,):
        float64 views as they come (the kernels read strided arrays), no copies per step."""
        return tuple(np.asarray(info[k], dtype=np.float64) for k in ("x", "y", "psi", "phi_goal"))

    def clock(self, info: Mapping[str, np.ndarray]) -> np.ndarray:
        """Each row's time ``t`` (s), (B,), a float64 view as it comes."""
        return np.asarray(info["t"], dtype=np.float64)
