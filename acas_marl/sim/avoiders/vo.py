"""Velocity obstacle (VO): each step (or each decision period), the free heading nearest the goal
bearing.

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
at ``a_lat_max`` (the heading loop of :mod:`acas_marl.sim.avoiders.common`). With a decision
``period`` (:mod:`acas_marl.sim.avoiders.common`) the target is held in between; a goal
bearing found free is held as "fly to the goal".
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit

from acas_marl.sim.avoiders.common import Avoider, grown, heading_action
from acas_marl.sim.core import ACTIVE
from acas_marl.sim.scenario import AircraftSpec, Scenario

_EPS = 1e-6  # rad: how far beyond a blocked set's boundary a candidate lies
_GRID = 72  # headings tried where no boundary candidate is free
_TIE = 1e-6  # weight of the turn from the current heading: it only breaks ties
_INSIDE = 1.0 - 1e-3  # inside the protected zone, the radius is this times the separation
# goal parts of two costs further apart than this are in the order of the full costs: the tie
# term lies in [0, 2 _TIE] up to rounding (unit vectors), the rest of the rounding is ~1e-16
_MARGIN = 3.0 * _TIE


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
    vjy: np.ndarray, rad: np.ndarray, o: int, n: int, t_la: float,
) -> float:
    """min over the ``n`` intruders at ``o, o + 1, ...`` of miss - R for the heading of unit
    vector ``u`` (>= 0: the heading is free)."""
    worst = math.inf
    for k in range(o, o + n):
        m = miss(rx[k], ry[k], v * ux - vjx[k], v * uy - vjy[k], t_la) - rad[k]
        worst = min(worst, m)
    return worst


@njit(cache=True, error_model="numpy")
def _real(ux: float, uy: float, v: float, rx: float, ry: float, vjx: float, vjy: float,
          t_la: float, edge: bool) -> bool:
    """Whether heading u is a real boundary: on a cone edge, the tangent point is ahead and
    within the look-ahead; on the disc at T, the closest approach is at T or later."""
    wx = v * ux - vjx
    wy = v * uy - vjy
    w2 = wx * wx + wy * wy
    wr = wx * rx + wy * ry
    if w2 <= 0.0:
        return False
    t = wr / w2
    slack = 1e-9 * (1.0 + t_la)
    return (edge and wr > 0.0 and t <= t_la + slack) or (not edge and t >= t_la - slack)


@njit(cache=True, error_model="numpy")
def _edge(rx: float, ry: float, vjx: float, vjy: float, v: float, d: float, ca: float,
          sa: float, s: float, t_la: float
          ) -> tuple[float, float, bool, float, float, bool]:
    """The two headings whose relative velocity runs along the cone edge e (r / d rotated by
    ``s asin(r / d)``), each with whether it is a real boundary."""
    ex = (rx * ca - s * ry * sa) / d
    ey = (ry * ca + s * rx * sa) / d
    k = (ex * vjy - ey * vjx) / v  # (e x v_j) / V = sin(theta - phi_e)
    if not -1.0 <= k <= 1.0:
        return 0.0, 0.0, False, 0.0, 0.0, False
    ck = math.sqrt(1.0 - k * k)
    # theta = phi_e + asin(k) and phi_e + pi - asin(k)
    ax, ay = ex * ck - ey * k, ey * ck + ex * k
    bx, by = -ex * ck - ey * k, -ey * ck + ex * k
    return (ax, ay, _real(ax, ay, v, rx, ry, vjx, vjy, t_la, True),
            bx, by, _real(bx, by, v, rx, ry, vjx, vjy, t_la, True))


@njit(cache=True, error_model="numpy")
def _boundaries(
    rx: float, ry: float, vjx: float, vjy: float, v: float, r: float, t_la: float,
) -> tuple[tuple[float, ...], tuple[float, ...], tuple[bool, ...]]:
    """The unit vectors (cosines, sines) of the six candidate boundary headings of one
    intruder's blocked set and which of them are real (no trigonometry: the geometry gives
    them), in a fixed order: the two edges of the collision cone, then the disc at T. Scalars
    only (see :func:`vo_targets`)."""
    ax = ay = bx = by = cx = cy = dx = dy = 0.0
    ka = kb = kc = kd = False
    d = math.sqrt(rx * rx + ry * ry)
    if d > r:  # the two edges of the collision cone
        sa = r / d
        ca = math.sqrt(1.0 - sa * sa)
        ax, ay, ka, bx, by, kb = _edge(rx, ry, vjx, vjy, v, d, ca, sa, -1.0, t_la)
        cx, cy, kc, dx, dy, kd = _edge(rx, ry, vjx, vjy, v, d, ca, sa, 1.0, t_la)
    ex = ey = fx = fy = 0.0
    ke = kf = False
    qx = vjx + rx / t_la  # the disc at the look-ahead: |V u - q| = r / t_la
    qy = vjy + ry / t_la
    qn = math.sqrt(qx * qx + qy * qy)
    if qn > 0.0:
        k = (v * v + qn * qn - (r / t_la) ** 2) / (2.0 * v * qn)  # cos(theta - phi_q)
        if -1.0 <= k <= 1.0:
            sk = math.sqrt(1.0 - k * k)
            ux = qx / qn
            uy = qy / qn
            ex, ey = ux * k - uy * sk, uy * k + ux * sk
            ke = _real(ex, ey, v, rx, ry, vjx, vjy, t_la, False)
            fx, fy = ux * k + uy * sk, uy * k - ux * sk
            kf = _real(fx, fy, v, rx, ry, vjx, vjy, t_la, False)
    return (ax, bx, cx, dx, ex, fx), (ay, by, cy, dy, ey, fy), (ka, kb, kc, kd, ke, kf)


_CE = math.cos(_EPS)
_SE = math.sin(_EPS)


@njit(cache=True, error_model="numpy")
def _cost(ux: float, uy: float, gx: float, gy: float, hx: float, hy: float) -> float:
    """How far heading u is from the goal direction g, ``1 - cos``, which orders headings as
    the angle does; a tie goes to the heading nearer the current one h."""
    return 1.0 - (ux * gx + uy * gy) + _TIE * (1.0 - (ux * hx + uy * hy))


@njit(cache=True, error_model="numpy")
def _argmin(a: np.ndarray, m: int) -> int:
    """``np.argmin(a[:m])`` without the slice: the first smallest, or the first NaN."""
    best = a[0]
    if best != best:
        return 0
    c = 0
    for i in range(1, m):
        x = a[i]
        if x != x:
            return i
        if x < best:
            best = x
            c = i
    return c


@njit(cache=True, error_model="numpy")
def vo_targets(
    psi: np.ndarray, phi: np.ndarray, v: float, rx: np.ndarray, ry: np.ndarray,
    vjx: np.ndarray, vjy: np.ndarray, rad: np.ndarray, n_of: np.ndarray, stride: int,
    t_la: float, cx: np.ndarray, cy: np.ndarray, cost: np.ndarray, target: np.ndarray,
    free: np.ndarray,
) -> None:
    """The target heading (rad) of every row ``b`` and whether it is free, against its
    ``n_of[b]`` intruders, stored at ``b * stride, b * stride + 1, ...`` of ``rx`` ... ``rad``
    (``cx``, ``cy``, ``cost``: work arrays of 6 per intruder, + 2). A row with ``n_of[b]``
    below 0 is skipped (its ``target`` and ``free`` are left as they are).

    One function for all rows: a function taking the arrays per row would, in numba,
    increment and decrement their reference counts on every call, which cost more than the
    geometry. The boundaries are tried in the order of :func:`_cost`. Its tie term (at most
    2 ``_TIE``) needs the current heading's cosine and sine; they are computed only where two
    untried boundaries' goal parts ``1 - cos`` lie within ``_MARGIN`` of each other
    (elsewhere the goal parts alone give the same order), so the order, and the heading, are
    those of sorting by the full cost.
    """
    for b in range(psi.shape[0]):
        n = n_of[b]
        if n < 0:
            continue
        o = b * stride
        p = phi[b]
        if n == 0:
            target[b] = p
            free[b] = True
            continue
        gx = math.cos(p)
        gy = math.sin(p)
        if _worst_miss(gx, gy, v, rx, ry, vjx, vjy, rad, o, n, t_la) >= 0.0:
            target[b] = p
            free[b] = True
            continue
        m = 0
        for k in range(o, o + n):
            ux6, uy6, real6 = _boundaries(rx[k], ry[k], vjx[k], vjy[k], v, rad[k], t_la)
            for i in range(6):
                if real6[i]:
                    cx[m] = ux6[i]
                    cy[m] = uy6[i]
                    m += 1
        # each boundary, nearest the goal first, either side of it: the first free one wins
        tie = False  # whether cost holds the full costs (else the goal parts only)
        hx = hy = 0.0
        for c in range(m):
            a = 1.0 - (cx[c] * gx + cy[c] * gy)
            cost[c] = a
            if not abs(a) < math.inf:  # not finite: no margin argument, the full costs now
                tie = True
        if tie:
            hx = math.cos(psi[b])
            hy = math.sin(psi[b])
            for c in range(m):
                cost[c] = _cost(cx[c], cy[c], gx, gy, hx, hy)
        found = False
        tgt = p
        for _ in range(m):
            c = _argmin(cost, m)
            if not tie:
                # tried boundaries hold inf; c is the full costs' argmin as well if every
                # other goal part is more than _MARGIN above its own
                lim = cost[c] + _MARGIN
                for i in range(m):
                    if i != c and not cost[i] > lim:
                        tie = True
                        break
                if tie:
                    hx = math.cos(psi[b])
                    hy = math.sin(psi[b])
                    for i in range(m):
                        if cost[i] != math.inf:
                            cost[i] = _cost(cx[i], cy[i], gx, gy, hx, hy)
                    c = _argmin(cost, m)
            ca, sa = cx[c], cy[c]
            s = 1.0 if ca * gy - sa * gx > 0.0 else -1.0  # the side towards the goal first
            for side in (s, -s):
                ux = ca * _CE - side * sa * _SE
                uy = sa * _CE + side * ca * _SE
                if _worst_miss(ux, uy, v, rx, ry, vjx, vjy, rad, o, n, t_la) >= 0.0:
                    tgt = math.atan2(uy, ux)
                    found = True
                    break
            if found:
                break
            cost[c] = math.inf
        if found:
            target[b] = tgt
            free[b] = True
            continue
        if not tie:
            hx = math.cos(psi[b])
            hy = math.sin(psi[b])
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
            w = _worst_miss(ux, uy, v, rx, ry, vjx, vjy, rad, o, n, t_la)
            cc = _cost(ux, uy, gx, gy, hx, hy)
            if w > best_m + 1e-9 or (abs(w - best_m) <= 1e-9 and cc < best_cost):
                best_m = w
                best_cost = cc
                bx, by = ux, uy
        target[b] = math.atan2(by, bx)
        free[b] = False


def vo_target(
    psi: float, phi: float, v: float, rx: np.ndarray, ry: np.ndarray, vjx: np.ndarray,
    vjy: np.ndarray, rad: np.ndarray, n: int, t_la: float,
) -> tuple[float, bool]:
    """The target heading (rad) and whether it is free, for one aircraft against ``n``
    intruders (:func:`vo_targets` for one row)."""
    k = 6 * n + 2
    target = np.empty(1)
    free = np.empty(1, dtype=np.bool_)
    vo_targets(np.array([psi]), np.array([phi]), v, np.asarray(rx, dtype=np.float64),
               np.asarray(ry, dtype=np.float64), np.asarray(vjx, dtype=np.float64),
               np.asarray(vjy, dtype=np.float64), np.asarray(rad, dtype=np.float64),
               np.array([n], dtype=np.int64), 0, t_la, np.empty(k), np.empty(k), np.empty(k),
               target, free)
    return float(target[0]), bool(free[0])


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
    slot: np.ndarray,
    memo_deg: np.ndarray,
    memo_cos: np.ndarray,
    memo_sin: np.ndarray,
    due: np.ndarray,
    held: np.ndarray,
    held_free: np.ndarray,
) -> None:
    """Actions of aircraft ``own`` in every row, with the target headings (rad) and whether
    each is free. ``radius[j]``: protected radius against aircraft j.

    Rows with ``due[b]`` choose a target (:func:`acas_marl.sim.avoiders.common.decisions`)
    and store it per slot, ``held[s]`` (rad; NaN: the goal bearing) and ``held_free[s]``
    (whether it was free); the others fly the held one. A row whose aircraft is not flying
    gets action 0 (its target: the goal bearing).

    ``memo_deg``, ``memo_cos``, ``memo_sin`` (S, N): the cosine and sine of the heading
    ``memo_deg[s, j]`` (deg) last seen for aircraft j in slot ``s = slot[b]``; reused where the
    heading is the same number (a straight intruder's), computed and stored otherwise (rows
    whose slot is beyond the memo's S rows are computed only): the same values as computing
    each.
    """
    B, N = tx.shape
    v = speeds[own]
    rx = np.empty(B * N)
    ry = np.empty(B * N)
    vjx = np.empty(B * N)
    vjy = np.empty(B * N)
    rad = np.empty(B * N)
    n_of = np.empty(B, dtype=np.int64)
    psi = np.empty(B)
    phi = np.empty(B)
    S = memo_deg.shape[0]
    for b in range(B):
        sb = slot[b]
        memo = 0 <= sb < S
        psi[b] = math.radians(psi_deg[b])
        phi[b] = math.radians(phi_deg[b])
        if tstatus[b, own] != ACTIVE:
            n_of[b] = -1
            target[b] = phi[b]
            free[b] = True
            out[b] = 0.0
            continue
        if not due[b]:  # between decisions: the held target
            n_of[b] = -1
            h = held[sb]
            target[b] = phi[b] if h != h else h
            free[b] = held_free[sb]
            out[b] = heading_action(psi[b], target[b], v, a_max, tau)
            continue
        n = b * N
        for j in range(N):
            if j == own or tstatus[b, j] != ACTIVE:
                continue
            dx = tx[b, j] - x[b]
            dy = ty[b, j] - y[b]
            d = math.sqrt(dx * dx + dy * dy)
            if d > (v + speeds[j]) * t_la + radius[j]:  # out of reach: blocks nothing
                continue
            pd = tpsi_deg[b, j]
            if memo and memo_deg[sb, j] == pd:
                cj = memo_cos[sb, j]
                sj = memo_sin[sb, j]
            else:
                pj = math.radians(pd)
                cj = math.cos(pj)
                sj = math.sin(pj)
                if memo:
                    memo_deg[sb, j] = pd
                    memo_cos[sb, j] = cj
                    memo_sin[sb, j] = sj
            rx[n] = dx
            ry[n] = dy
            vjx[n] = speeds[j] * cj
            vjy[n] = speeds[j] * sj
            # inside the protected zone: do not come closer than now
            rad[n] = min(radius[j], _INSIDE * d)
            n += 1
        n_of[b] = n - b * N
    w = 6 * N + 2
    vo_targets(psi, phi, v, rx, ry, vjx, vjy, rad, n_of, N, t_la, np.empty(w), np.empty(w),
               np.empty(w), target, free)
    for b in range(B):
        if n_of[b] >= 0:  # decided now: remember it
            sb = slot[b]
            held[sb] = math.nan if target[b] == phi[b] else target[b]
            held_free[sb] = free[b]
            out[b] = heading_action(psi[b], target[b], v, a_max, tau)


def _empty_memo(rows: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Headings (NaN: none seen yet), cosines and sines for :func:`vo_kernel`'s memo."""
    return np.full((rows, n), np.nan), np.zeros((rows, n)), np.zeros((rows, n))


class VO(Avoider):
    """Velocity obstacle: the free heading nearest the goal bearing (see the module docstring).

    Args:
        radius: protected radius (m); None: the scenario's D_safe of this aircraft
            (``d_safe_factor`` x its ``r_collision``; 38.4 m in the paper).
        t_lookahead: look-ahead T of the truncated collision cones (s).
        tau: time constant of the heading loop (s).
        period: decision period (s; :class:`acas_marl.sim.avoiders.common.Avoider`).
    """

    #: Each row's action depends on that row and its slot's held target alone, and a finished
    #: row costs the kernel almost nothing: the engine's last batch is passed whole, not copied.
    whole_batch = True

    def __init__(
        self, radius: float | None = None, t_lookahead: float = 3.0, tau: float = 0.1,
        period: float | None = None,
    ) -> None:
        super().__init__(tau, period)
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
        self._memo = _empty_memo(0, len(scenario.aircraft))
        self._held = np.zeros(0)
        self._held_free = np.zeros(0, dtype=np.bool_)

    def grow(self, n: int) -> None:
        super().grow(n)
        self._held = grown(self._held, n, math.nan)
        self._held_free = grown(self._held_free, n, True)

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
        slot = self.slots(info, B)
        due = self.due(info, slot)
        if self._memo[0].shape[0] < B:  # sized by the largest batch seen
            self._memo = _empty_memo(B, tx.shape[1])
        vo_kernel(x, y, psi, phi, tx, ty, tpsi, tst, self.speeds, self.index,
                  self.aircraft.a_lat_max, self.tau_eff, self.radius_of, self.t_lookahead,
                  out, target, free, slot, *self._memo, due, self._held,
                  self._held_free)
        return out, target, free

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.targets(info)[0]
