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
``1e-6`` rad either side. Ties go to the heading nearer the current one. Inside another
aircraft's protected zone its radius shrinks to 0.999 times the separation (no heading can
leave the zone at once; a free one then does not come closer within T). Where nothing is
free (surrounded), the target is the heading with the largest smallest miss, tried also on a
5-degree grid. The aircraft turns towards the target at most
at ``a_lat_max`` (the heading loop of :mod:`acas_marl.sim.avoiders.common`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit

from acas_marl.sim.avoiders.common import Avoider, heading_action
from acas_marl.sim.core import ACTIVE
from acas_marl.sim.scenario import AircraftSpec, Scenario

_EPS = 1e-6  # rad: how far beyond a blocked set's boundary a candidate lies
_GRID = 72  # headings tried where no boundary candidate is free
_TIE = 1e-6  # weight of the turn from the current heading: it only breaks ties
_INSIDE = 1.0 - 1e-3  # inside the protected zone, the radius is this times the separation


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
    ux: float, uy: float, v: float, rx: np.ndarray, ry: np.ndarray, vjx: np.ndarray,
    vjy: np.ndarray, rad: np.ndarray, n: int, t_la: float,
) -> float:
    """min over the ``n`` intruders of miss - R for the heading of unit vector ``u`` (>= 0:
    the heading is free)."""
    worst = math.inf
    for k in range(n):
        m = miss(rx[k], ry[k], v * ux - vjx[k], v * uy - vjy[k], t_la) - rad[k]
        worst = min(worst, m)
    return worst


@njit(cache=True, error_model="numpy", inline="always")
def _add(cx: np.ndarray, cy: np.ndarray, n: int, ux: float, uy: float, v: float, rx: float,
         ry: float, vjx: float, vjy: float, t_la: float, edge: bool) -> int:
    """Store heading u at ``n`` if it is a real boundary: on a cone edge, the tangent point is
    ahead and within the look-ahead; on the disc at T, the closest approach is at T or later."""
    wx = v * ux - vjx
    wy = v * uy - vjy
    w2 = wx * wx + wy * wy
    wr = wx * rx + wy * ry
    if w2 <= 0.0:
        return n
    t = wr / w2
    slack = 1e-9 * (1.0 + t_la)
    if (edge and wr > 0.0 and t <= t_la + slack) or (not edge and t >= t_la - slack):
        cx[n] = ux
        cy[n] = uy
        return n + 1
    return n


@njit(cache=True, error_model="numpy")
def _boundaries(
    rx: float, ry: float, vjx: float, vjy: float, v: float, r: float, t_la: float,
    cx: np.ndarray, cy: np.ndarray, n: int,
) -> int:
    """Append the unit vectors of the boundary headings of one intruder's blocked set at
    index ``n`` (no trigonometry: the geometry gives their cosines and sines)."""
    d = math.sqrt(rx * rx + ry * ry)
    if d > r:  # the two edges of the collision cone
        sa = r / d
        ca = math.sqrt(1.0 - sa * sa)
        for s in (-1.0, 1.0):
            ex = (rx * ca - s * ry * sa) / d  # e: r / d rotated by s asin(r / d)
            ey = (ry * ca + s * rx * sa) / d
            k = (ex * vjy - ey * vjx) / v  # (e x v_j) / V = sin(theta - phi_e)
            if -1.0 <= k <= 1.0:
                ck = math.sqrt(1.0 - k * k)
                # theta = phi_e + asin(k) and phi_e + pi - asin(k)
                n = _add(cx, cy, n, ex * ck - ey * k, ey * ck + ex * k, v, rx, ry, vjx, vjy,
                         t_la, True)
                n = _add(cx, cy, n, -ex * ck - ey * k, -ey * ck + ex * k, v, rx, ry, vjx,
                         vjy, t_la, True)
    qx = vjx + rx / t_la  # the disc at the look-ahead: |V u - q| = r / t_la
    qy = vjy + ry / t_la
    qn = math.sqrt(qx * qx + qy * qy)
    if qn > 0.0:
        k = (v * v + qn * qn - (r / t_la) ** 2) / (2.0 * v * qn)  # cos(theta - phi_q)
        if -1.0 <= k <= 1.0:
            sk = math.sqrt(1.0 - k * k)
            ux = qx / qn
            uy = qy / qn
            n = _add(cx, cy, n, ux * k - uy * sk, uy * k + ux * sk, v, rx, ry, vjx, vjy, t_la,
                     False)
            n = _add(cx, cy, n, ux * k + uy * sk, uy * k - ux * sk, v, rx, ry, vjx, vjy, t_la,
                     False)
    return n


_CE = math.cos(_EPS)
_SE = math.sin(_EPS)


@njit(cache=True, error_model="numpy", inline="always")
def _cost(ux: float, uy: float, gx: float, gy: float, hx: float, hy: float) -> float:
    """How far heading u is from the goal direction g, ``1 - cos``, which orders headings as
    the angle does; a tie goes to the heading nearer the current one h."""
    return 1.0 - (ux * gx + uy * gy) + _TIE * (1.0 - (ux * hx + uy * hy))


@njit(cache=True, error_model="numpy")
def vo_target(
    psi: float, phi: float, v: float, rx: np.ndarray, ry: np.ndarray, vjx: np.ndarray,
    vjy: np.ndarray, rad: np.ndarray, n: int, t_la: float, cx: np.ndarray, cy: np.ndarray,
    cost: np.ndarray,
) -> tuple[float, bool]:
    """The target heading (rad) and whether it is free, against ``n`` intruders (``cx``,
    ``cy``, ``cost``: work arrays of 6 per intruder)."""
    gx = math.cos(phi)
    gy = math.sin(phi)
    if n == 0 or _worst_miss(gx, gy, v, rx, ry, vjx, vjy, rad, n, t_la) >= 0.0:
        return phi, True
    hx = math.cos(psi)
    hy = math.sin(psi)
    m = 0
    for k in range(n):
        m = _boundaries(rx[k], ry[k], vjx[k], vjy[k], v, rad[k], t_la, cx, cy, m)
    # each boundary, nearest the goal first, either side of it: the first free one wins
    for c in range(m):
        cost[c] = _cost(cx[c], cy[c], gx, gy, hx, hy)
    for _ in range(m):
        c = int(np.argmin(cost[:m]))
        ca, sa = cx[c], cy[c]
        s = 1.0 if ca * gy - sa * gx > 0.0 else -1.0  # the side towards the goal first
        for side in (s, -s):
            ux = ca * _CE - side * sa * _SE
            uy = sa * _CE + side * ca * _SE
            if _worst_miss(ux, uy, v, rx, ry, vjx, vjy, rad, n, t_la) >= 0.0:
                return math.atan2(uy, ux), True
        cost[c] = math.inf
    # nothing free: the largest smallest miss, over the boundaries and a grid
    bx, by = gx, gy
    best_cost = math.inf
    best_m = -math.inf
    for c in range(m + _GRID + 1):
        if c < m:
            ux, uy = cx[c], cy[c]
        elif c < m + _GRID:
            a = 2.0 * math.pi * (c - m) / _GRID
            ux = math.cos(a)
            uy = math.sin(a)
        else:
            ux, uy = hx, hy
        w = _worst_miss(ux, uy, v, rx, ry, vjx, vjy, rad, n, t_la)
        cc = _cost(ux, uy, gx, gy, hx, hy)
        if w > best_m + 1e-9 or (abs(w - best_m) <= 1e-9 and cc < best_cost):
            best_m = w
            best_cost = cc
            bx, by = ux, uy
    return math.atan2(by, bx), False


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
    cx = np.empty(6 * N + 2)
    cy = np.empty(6 * N + 2)
    cost = np.empty(6 * N + 2)
    for b in range(B):
        psi = math.radians(psi_deg[b])
        phi = math.radians(phi_deg[b])
        n = 0
        for j in range(N):
            if j == own or tstatus[b, j] != ACTIVE:
                continue
            dx = tx[b, j] - x[b]
            dy = ty[b, j] - y[b]
            d = math.sqrt(dx * dx + dy * dy)
            if d > (v + speeds[j]) * t_la + radius[j]:  # out of reach: blocks nothing
                continue
            pj = math.radians(tpsi_deg[b, j])
            rx[n] = dx
            ry[n] = dy
            vjx[n] = speeds[j] * math.cos(pj)
            vjy[n] = speeds[j] * math.sin(pj)
            # inside the protected zone: do not come closer than now
            rad[n] = min(radius[j], _INSIDE * d)
            n += 1
        tgt, ok = vo_target(psi, phi, v, rx, ry, vjx, vjy, rad, n, t_la, cx, cy, cost)
        target[b] = tgt
        free[b] = ok
        out[b] = heading_action(psi, tgt, v, a_max, tau)


class VO(Avoider):
    """Velocity obstacle: the free heading nearest the goal bearing (see the module docstring).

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
