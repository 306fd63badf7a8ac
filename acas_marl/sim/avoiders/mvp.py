"""Modified Voltage Potential (MVP): BlueSky's horizontal conflict resolution, heading only.

The formulation is BlueSky's (TU Delft, github.com/TUDelft-CNS-ATM/bluesky,
``bluesky/traffic/asas/statebased.py`` and ``mvp.py``; Hoekstra et al. 2002, "Designing for
safety: the free flight air traffic management concept"), rewritten for this 2D airspace:

1. **State-based detection** of every other active aircraft j: with r = p_j - p (its
   relative position) and v_r = v_j - v (its relative velocity), straight-line extrapolation
   gives t_cpa = -r.v_r / |v_r|^2 and the miss distance d_cpa = |r + v_r t_cpa|; a conflict
   is d_cpa < R_pz with the loss of separation starting before the look-ahead,
   ``t_in = t_cpa - sqrt(R_pz^2 - d_cpa^2) / |v_r| < t_lookahead``, and not yet over
   (``t_out > 0``). A loss of separation in progress is a conflict.
2. **Resolution** of each conflict: the velocity change that moves the miss vector
   d = r + v_r t_cpa out to the protected radius R = ``resofach`` R_pz,
   ``dv = (R - |d|) d / (|t_cpa| |d|)``, with BlueSky's correction for an intruder outside
   the zone, ``R / cos(asin(R / |r|) - asin(|d| / |r|))`` in place of R (so the new relative
   track grazes the zone rather than cutting it), and its head-on rule (a miss vector shorter
   than ``head_on`` R_pz is replaced by one of that length perpendicular to r, so that the
   aircraft turns left). The aircraft's own velocity changes by ``-sum(dv)`` over its
   conflicts (each aircraft resolves fully, as BlueSky does without priority rules).
3. **Heading only**: the target heading is the direction of v - sum(dv); the speed stays.
   The aircraft turns towards it at most at ``a_lat_max`` (the heading loop of
   :mod:`acas_marl.sim.avoiders.common`).
4. **Resuming**: BlueSky keeps a resolved pair "active" until it is past its CPA. Here the
   same is decided from the state alone: with no conflict on the current velocity the
   aircraft holds its heading while the velocity towards its goal would be in conflict, and
   flies to the goal once it is not.
5. **Decision period**: BlueSky runs detection and resolution every ``asas_dt`` (1 s) and the
   autopilot follows the resolved heading in between; here the decision (a target heading, or
   "fly to the goal") is made every step, or every ``period`` and held in between
   (:mod:`acas_marl.sim.avoiders.common`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit

from acas_marl.sim.avoiders.common import Avoider, grown, heading_action
from acas_marl.sim.core import ACTIVE
from acas_marl.sim.scenario import AircraftSpec, Scenario


@njit(cache=True, error_model="numpy")
def detect(rx: float, ry: float, vrx: float, vry: float, r_pz: float, t_la: float) -> bool:
    """State-based conflict: relative position ``r`` and velocity ``v_r`` (intruder minus
    own) lose separation ``r_pz`` within ``[0, t_la]`` (or have lost it)."""
    vr2 = max(vrx * vrx + vry * vry, 1e-6)  # BlueSky's lower limit of |v_r|^2
    tcpa = -(rx * vrx + ry * vry) / vr2
    dcpa2 = abs(rx * rx + ry * ry - tcpa * tcpa * vr2)
    r2 = r_pz * r_pz
    if dcpa2 >= r2:
        return False
    dt_in = math.sqrt(r2 - dcpa2) / math.sqrt(vr2)
    return tcpa + dt_in > 0.0 and tcpa - dt_in < t_la


@njit(cache=True, error_model="numpy")
def resolution(
    rx: float, ry: float, vrx: float, vry: float, r_pz: float, resofach: float, head_on: float
) -> tuple[float, float]:
    """MVP's resolution vector dv (m/s) of one conflict, intruder-relative (BlueSky's
    ``dv_mvp``): the aircraft's velocity changes by ``-dv``. Call it only for a conflict."""
    vr2 = max(vrx * vrx + vry * vry, 1e-6)
    tcpa = -(rx * vrx + ry * vry) / vr2
    dist = math.sqrt(rx * rx + ry * ry)
    dcx = rx + vrx * tcpa
    dcy = ry + vry * tcpa
    dabs = math.sqrt(dcx * dcx + dcy * dcy)
    r = r_pz * resofach
    i_h = r - dabs
    d_min = head_on * r_pz
    if dabs <= d_min:  # head-on: a miss vector perpendicular to r (BlueSky's exception)
        dabs = d_min
        dcx = ry / dist * dabs
        dcy = -rx / dist * dabs
    tc = max(abs(tcpa), 1e-9)  # abs: t_cpa is negative inside a loss of separation
    if r < dist and dabs < dist:
        erratum = math.cos(math.asin(r / dist) - math.asin(dabs / dist))
        f = (r / erratum - dabs) / (tc * dabs)
    else:
        f = i_h / (tc * dabs)
    return f * dcx, f * dcy


@njit(cache=True, error_model="numpy")
def mvp_kernel(
    x: np.ndarray,
    y: np.ndarray,
    psi_deg: np.ndarray,
    phi_deg: np.ndarray,
    tx: np.ndarray,
    ty: np.ndarray,
    tpsi_deg: np.ndarray,
    tstatus: np.ndarray,
    speeds: np.ndarray,
    own: int,
    a_max: float,
    tau: float,
    r_pz: np.ndarray,
    resofach: float,
    head_on: float,
    t_la: float,
    due: np.ndarray,
    slot: np.ndarray,
    held: np.ndarray,
    out: np.ndarray,
) -> None:
    """Actions of aircraft ``own`` in every row: MVP in conflict, hold while the goal heading
    would conflict, fly to the goal otherwise. ``r_pz[j]``: protected radius against j.

    Rows with ``due[b]`` decide (:func:`acas_marl.sim.avoiders.common.decisions`) and store
    the target heading in ``held[slot[b]]`` (rad; NaN: fly to the goal); the others fly the
    held one. A row whose aircraft is not flying gets action 0."""
    B, N = tx.shape
    v = speeds[own]
    for b in range(B):
        if tstatus[b, own] != ACTIVE:
            out[b] = 0.0
            continue
        psi = math.radians(psi_deg[b])
        phi = math.radians(phi_deg[b])
        s = slot[b]
        if not due[b]:  # between decisions: the held one
            h = held[s]
            out[b] = heading_action(psi, phi if h != h else h, v, a_max, tau)
            continue
        vx = v * math.cos(psi)
        vy = v * math.sin(psi)
        gx = v * math.cos(phi)
        gy = v * math.sin(phi)
        dvx = 0.0
        dvy = 0.0
        conflict = False
        goal_conflict = False
        for j in range(N):
            if j == own or tstatus[b, j] != ACTIVE:
                continue
            rx = tx[b, j] - x[b]
            ry = ty[b, j] - y[b]
            pj = math.radians(tpsi_deg[b, j])
            wx = speeds[j] * math.cos(pj)
            wy = speeds[j] * math.sin(pj)
            if detect(rx, ry, wx - vx, wy - vy, r_pz[j], t_la):
                conflict = True
                ux, uy = resolution(rx, ry, wx - vx, wy - vy, r_pz[j], resofach, head_on)
                dvx -= ux
                dvy -= uy
            if not goal_conflict:
                goal_conflict = detect(rx, ry, wx - gx, wy - gy, r_pz[j], t_la)
        if conflict:
            target = math.atan2(vy + dvy, vx + dvx)
            held[s] = target
        elif goal_conflict:
            target = psi
            held[s] = target
        else:
            target = phi
            held[s] = math.nan
        out[b] = heading_action(psi, target, v, a_max, tau)


class MVP(Avoider):
    """Modified Voltage Potential conflict resolution, heading only (see the module docstring).

    Args:
        r_pz: protected radius (m); None: the scenario's D_safe of this aircraft
            (``d_safe_factor`` x its ``r_collision``; 38.4 m in the paper).
        t_lookahead: look-ahead of the conflict detection (s).
        resofach: BlueSky's resolution margin factor on the protected radius (its
            ``asas_mar``, 1.01 by default there).
        head_on: a miss distance below ``head_on`` x ``r_pz`` is treated as head-on
            (BlueSky: 10 m for its 5 NM zone, about 0.1 %).
        tau: time constant of the heading loop (s).
        period: decision period (s; :class:`acas_marl.sim.avoiders.common.Avoider`).
    """

    #: Each row's action depends on that row and its slot's held decision alone: the
    #: engine's last batch is passed whole, not copied (a finished row costs nothing).
    whole_batch = True

    def __init__(
        self,
        r_pz: float | None = None,
        t_lookahead: float = 5.0,
        resofach: float = 1.05,
        head_on: float = 1e-3,
        tau: float = 0.1,
        period: float | None = None,
    ) -> None:
        super().__init__(tau, period)
        if r_pz is not None and not r_pz > 0:
            raise ValueError(f"MVP: r_pz must be positive, got {r_pz}")
        if not t_lookahead > 0:
            raise ValueError(f"MVP: t_lookahead must be positive, got {t_lookahead}")
        if not resofach >= 1.0:
            raise ValueError(f"MVP: resofach must be >= 1, got {resofach}")
        if not 0 < head_on < 1:
            raise ValueError(f"MVP: head_on must lie in (0, 1), got {head_on}")
        self.r_pz = r_pz
        self.t_lookahead = t_lookahead
        self.resofach = resofach
        self.head_on = head_on

    def bind(self, aircraft: AircraftSpec, scenario: Scenario) -> None:
        super().bind(aircraft, scenario)
        r = self.d_safe if self.r_pz is None else self.r_pz
        self.r_pz_of = np.full(len(scenario.aircraft), float(r))
        self._held = np.zeros(0)

    def grow(self, n: int) -> None:
        super().grow(n)
        self._held = grown(self._held, n, math.nan)

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        assert self.aircraft is not None, "MVP.act called before bind()"
        x, y, psi, phi = self.own(info)
        tx, ty, tpsi, tst = self.traffic(info)
        B = x.shape[0]
        slot = self.slots(info, B)
        due = self.due(info, slot)
        out = np.empty(B)
        mvp_kernel(x, y, psi, phi, tx, ty, tpsi, tst, self.speeds, self.index,
                   self.aircraft.a_lat_max, self.tau_eff, self.r_pz_of, self.resofach,
                   self.head_on, self.t_lookahead, due, slot, self._held, out)
        return out
