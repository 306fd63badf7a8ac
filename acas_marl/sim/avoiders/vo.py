"""Velocity obstacle (VO): each step, the free heading nearest the goal bearing.

At speed V the aircraft's possible velocities are V u(theta), u(theta) = (cos theta, sin
theta). Against another aircraft j at relative position r (its position minus ours) with
velocity v_j, heading theta is *blocked* when the relative motion w = V u(theta) - v_j brings
it within the protected radius R during the look-ahead T:

    miss(theta) = min over t in [0, T] of |r - w t| < R

(the collision cone of r and R, truncated at T: Fiorini & Shiller 1998, "Motion planning in
dynamic environments using velocity obstacles"). A heading is *free* when no aircraft blocks
it. The target heading is the free one nearest the goal bearing; it is found exactly, not on
a grid: the goal bearing if free, else one of the boundaries of the blocked sets, which are
the headings where w runs along a cone edge (V sin(theta - phi_e) = e x v_j for the two edge
directions e) or ends on the disc at T (|V u(theta) - v_j - r / T| = R / T), each tried
``1e-6`` rad either side. Ties go to the heading nearer the current one. Where nothing is
free (inside the protected zone, or surrounded), the target is the heading with the largest
smallest miss, tried also on a 5-degree grid. The aircraft turns towards the target at most
at ``a_lat_max`` (the heading loop of :mod:`acas_marl.sim.avoiders.common`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit

from acas_marl.sim.avoiders.common import Avoider, heading_action, wrap_pi
from acas_marl.sim.core import ACTIVE
from acas_marl.sim.scenario import AircraftSpec, Scenario

_EPS = 1e-6  # rad: how far beyond a blocked set's boundary a candidate lies
_GRID = 72  # headings tried where no boundary candidate is free
_TIE = 1e-3  # weight of the turn from the current heading in the choice among free headings


@njit(cache=True, error_model="numpy")
def miss(rx: float, ry: float, wx: float, wy: float, t_la: float) -> float:
    """Smallest distance over [0, t_la] of relative position ``r - w t``."""
    w2 = wx * wx + wy * wy
    t = (rx * wx + ry * wy) / w2 if w2 > 0.0 else 0.0
    t = min(max(t, 0.0), t_la)
    ex = rx - wx * t
    ey = ry - wy * t
    return math.sqrt(ex * ex + ey * ey)


@njit(cache=True, error_model="numpy")
def _worst_miss(
    theta: float, v: float, rx: np.ndarray, ry: np.ndarray, vjx: np.ndarray, vjy: np.ndarray,
    rad: np.ndarray, n: int, t_la: float,
) -> float:
    """min over the ``n`` intruders of miss - R (>= 0: the heading is free)."""
    ux = v * math.cos(theta)
    uy = v * math.sin(theta)
    worst = math.inf
    for k in range(n):
        m = miss(rx[k], ry[k], ux - vjx[k], uy - vjy[k], t_la) - rad[k]
        worst = min(worst, m)
    return worst


@njit(cache=True, error_model="numpy")
def _boundaries(
    rx: float, ry: float, vjx: float, vjy: float, v: float, r: float, t_la: float,
    cand: np.ndarray, n: int,
) -> int:
    """Append the boundary headings of one intruder's blocked set to ``cand[n:]``."""
    d = math.sqrt(rx * rx + ry * ry)
    if d > r:  # the two edges of the collision cone
        alpha = math.asin(r / d)
        phi_r = math.atan2(ry, rx)
        for s in (-1.0, 1.0):
            phi_e = phi_r + s * alpha
            c = math.cos(phi_e) * vjy - math.sin(phi_e) * vjx  # e x v_j
            k = c / v
            if -1.0 <= k <= 1.0:
                a = math.asin(k)
                cand[n] = phi_e + a
                cand[n + 1] = phi_e + math.pi - a
                n += 2
    qx = vjx + rx / t_la  # the disc at the look-ahead: |V u - q| = r / t_la
    qy = vjy + ry / t_la
    qn = math.sqrt(qx * qx + qy * qy)
    if qn > 0.0:
        k = (v * v + qn * qn - (r / t_la) ** 2) / (2.0 * v * qn)
        if -1.0 <= k <= 1.0:
            a = math.acos(k)
            phi_q = math.atan2(qy, qx)
            cand[n] = phi_q + a
            cand[n + 1] = phi_q - a
            n += 2
    return n


@njit(cache=True, error_model="numpy")
def vo_target(
    psi: float, phi: float, v: float, rx: np.ndarray, ry: np.ndarray, vjx: np.ndarray,
    vjy: np.ndarray, rad: np.ndarray, n: int, t_la: float, cand: np.ndarray,
) -> tuple[float, bool]:
    """The target heading (rad) and whether it is free, against ``n`` intruders."""
    if n == 0 or _worst_miss(phi, v, rx, ry, vjx, vjy, rad, n, t_la) >= 0.0:
        return phi, True
    m = 0
    for k in range(n):
        m = _boundaries(rx[k], ry[k], vjx[k], vjy[k], v, rad[k], t_la, cand, m)
    best = phi
    best_cost = math.inf
    for c in range(m):
        for s in (-_EPS, _EPS):
            th = cand[c] + s
            if _worst_miss(th, v, rx, ry, vjx, vjy, rad, n, t_la) >= 0.0:
                cost = abs(wrap_pi(th - phi)) + _TIE * abs(wrap_pi(th - psi))
                if cost < best_cost:
                    best_cost = cost
                    best = th
    if best_cost < math.inf:
        return best, True
    # nothing free: the largest smallest miss, over the candidates and a grid
    best_m = -math.inf
    for c in range(m + _GRID + 2):
        if c < m:
            th = cand[c]
        elif c < m + _GRID:
            th = 2.0 * math.pi * (c - m) / _GRID
        elif c == m + _GRID:
            th = psi
        else:
            th = phi
        w = _worst_miss(th, v, rx, ry, vjx, vjy, rad, n, t_la)
        cost = abs(wrap_pi(th - phi)) + _TIE * abs(wrap_pi(th - psi))
        if w > best_m + 1e-9 or (abs(w - best_m) <= 1e-9 and cost < best_cost):
            best_m = w
            best_cost = cost
            best = th
    return best, False


@njit(cache=True, error_model="numpy")
def vo_kernel(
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
    radius: np.ndarray,
    t_la: float,
    out: np.ndarray,
    target: np.ndarray,
    free: np.ndarray,
) -> None:
    """Actions of aircraft ``own`` in every row, with the target headings (rad) and whether
    each is free. ``radius[j]``: protected radius against aircraft j."""
    B, N = tx.shape
    v = speeds[own]
    rx = np.empty(N)
    ry = np.empty(N)
    vjx = np.empty(N)
    vjy = np.empty(N)
    rad = np.empty(N)
    cand = np.empty(6 * N + 2)
    for b in range(B):
        psi = math.radians(psi_deg[b])
        phi = math.radians(phi_deg[b])
        n = 0
        for j in range(N):
            if j == own or tstatus[b, j] != ACTIVE:
                continue
            dx = tx[b, j] - x[b]
            dy = ty[b, j] - y[b]
            # out of reach within the look-ahead: blocks nothing
            if math.sqrt(dx * dx + dy * dy) > (v + speeds[j]) * t_la + radius[j]:
                continue
            pj = math.radians(tpsi_deg[b, j])
            rx[n] = dx
            ry[n] = dy
            vjx[n] = speeds[j] * math.cos(pj)
            vjy[n] = speeds[j] * math.sin(pj)
            rad[n] = radius[j]
            n += 1
        th, ok = vo_target(psi, phi, v, rx, ry, vjx, vjy, rad, n, t_la, cand)
        target[b] = th
        free[b] = ok
        out[b] = heading_action(psi, th, v, a_max, tau)


class VO(Avoider):
    """Velocity-obstacle avoider (module docstring).

    Args:
        radius: protected radius (m); None: the scenario's D_safe of this aircraft
            (``d_safe_factor`` x its ``r_collision``; 38.4 m in the paper).
        t_lookahead: look-ahead T of the truncated collision cones (s).
        tau: time constant of the heading loop (s).
    """

    def __init__(
        self, radius: float | None = None, t_lookahead: float = 3.0, tau: float = 0.1
    ) -> None:
        super().__init__(tau)
        if radius is not None and not radius > 0:
            raise ValueError(f"VO: radius must be positive, got {radius}")
        if not t_lookahead > 0:
            raise ValueError(f"VO: t_lookahead must be positive, got {t_lookahead}")
        self.radius = radius
        self.t_lookahead = t_lookahead

    def bind(self, aircraft: AircraftSpec, scenario: Scenario) -> None:
        super().bind(aircraft, scenario)
        r = self.d_safe if self.radius is None else self.radius
        self.radius_of = np.full(len(scenario.aircraft), float(r))

    def targets(self, info: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
        """Actions (B,), target headings (rad, (B,)) and whether each target is free (B,)."""
        assert self.aircraft is not None, "VO.act called before bind()"
        x, y, psi, phi = self.own(info)
        tx, ty, tpsi, tst = self.traffic(info)
        B = x.shape[0]
        out = np.empty(B)
        target = np.empty(B)
        free = np.empty(B, dtype=np.bool_)
        vo_kernel(x, y, psi, phi, tx, ty, tpsi, tst, self.speeds, self.index,
                  self.aircraft.a_lat_max, self.tau_eff, self.radius_of, self.t_lookahead,
                  out, target, free)
        return out, target, free

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.targets(info)[0]
