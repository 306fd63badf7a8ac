"""Physics of the ACAS 2D airspace: kinematics and relative geometry, and nothing else.

Small scalar functions in SI units (angles in radians unless a name says ``_deg``), compiled
with numba so that :mod:`acas_marl.sim.core` can call them from its batched loops; with
``NUMBA_DISABLE_JIT=1`` they are plain Python and give the same numbers. Equation numbers are
those of the paper; where the code reads the paper in a particular way,
docs/model.md#reading-the-paper says how and why.

Frame: x East, y North; headings counter-clockwise from +x.
"""

from __future__ import annotations

import math

from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, error_model="numpy")
def turn_rate(a_lat: float, speed: float) -> float:
    """Eq. 3: psi_dot = a_lat / V (rad/s)."""
    return a_lat / speed


@njit(cache=True, error_model="numpy")
def advance(
    x: float, y: float, psi: float, c: float, s: float, speed: float, psi_dot: float, dt: float
) -> tuple[float, float, float, float, float]:
    """Integrate eqs. 1-3 over one step of constant ``psi_dot``; exact, not Euler.

    The aircraft flies an arc of angle ``psi_dot * dt``; its chord has length
    ``V dt sinc(psi_dot dt / 2)`` and direction ``psi + psi_dot dt / 2``. Exact integration keeps
    a constant-g turn on a closed circle of radius V^2 / a_lat whatever dt is.

    Args:
        x, y: position (m). psi: heading (rad). c, s: ``cos(psi)``, ``sin(psi)``, carried with
            the state so that straight flight needs no trigonometry.
        speed: V (m/s). psi_dot: turn rate (rad/s), eq. 3. dt: step (s).

    Returns:
        (x, y, psi, cos psi, sin psi) after the step; psi wrapped to [0, 2 pi).
    """
    if psi_dot == 0.0:
        return x + speed * dt * c, y + speed * dt * s, psi, c, s
    half = 0.5 * psi_dot * dt
    sh = math.sin(half)
    ch = math.cos(half)
    sinc = 1.0 - half * half / 6.0 if abs(half) < 1e-6 else sh / half
    chord = speed * dt * sinc
    cm = c * ch - s * sh  # direction of the chord: psi + half
    sm = s * ch + c * sh
    psi_new = psi + 2.0 * half
    if psi_new < 0.0 or psi_new >= TWO_PI:
        psi_new = psi_new % TWO_PI
    return x + chord * cm, y + chord * sm, psi_new, math.cos(psi_new), math.sin(psi_new)


@njit(cache=True, error_model="numpy")
def power(x: float, k: float) -> float:
    """``x ** k`` for x >= 0, with the paper's exponents (4, 0.5, 1) computed exactly and fast."""
    if k == 4.0:
        x2 = x * x
        return x2 * x2
    if k == 0.5:
        return math.sqrt(x)
    if k == 1.0:
        return x
    if k == 2.0:
        return x * x
    return x**k


@njit(cache=True, error_model="numpy")
def wrap_deg(angle: float) -> float:
    """Wrap an angle in degrees to [0, 360)."""
    if 0.0 <= angle < 360.0:
        return angle
    if -360.0 <= angle < 0.0:
        a = angle + 360.0
        return 0.0 if a >= 360.0 else a
    a = angle % 360.0
    return 0.0 if a >= 360.0 else a


@njit(cache=True, error_model="numpy")
def heading_error_deg(psi_deg: float, phi_deg: float) -> float:
    """Eq. 27's Δφ_goal = min(|ψ - φ|, 360 - |ψ - φ|), in [0, 180] degrees."""
    d = abs(psi_deg - phi_deg)
    if d >= 360.0:
        d = d % 360.0
    return min(d, 360.0 - d)


@njit(cache=True, error_model="numpy")
def goal_geometry(
    x: float, y: float, x0: float, y0: float, xg: float, yg: float
) -> tuple[float, float, float]:
    """Geometry to the goal of an aircraft at (x, y) that started at (x0, y0).

    Returns:
        d_goal (m): eq. 7, ``|p - p_g|``.
        phi_goal (deg, [0, 360)): eq. 9, the bearing of the goal, ``atan2(y_g - y, x_g - x)``.
        d_dev (m): eq. 11 generalised (docs/model.md#reading-the-paper) to the signed
            perpendicular distance from the start-goal line, ``d_goal sin(phi_goal - theta_0)``
            with theta_0 the line's bearing.
            It reduces to eq. 11 when start and goal share y. Positive to the right of the line
            (south of it for the paper's eastbound ownship), as eq. 11's sign gives.
    """
    gx = xg - x
    gy = yg - y
    d_goal = math.sqrt(gx * gx + gy * gy)
    phi = math.atan2(gy, gx)
    lx = xg - x0
    ly = yg - y0
    length = math.sqrt(lx * lx + ly * ly)
    if length > 0.0:
        # d_goal * sin(phi - theta_0) = cross(u, p_g - p) with u the unit start->goal vector.
        d_dev = (lx * gy - ly * gx) / length
    else:
        d_dev = 0.0
    return d_goal, wrap_deg(math.degrees(phi)), d_dev


@njit(cache=True, error_model="numpy")
def relative_geometry(
    xa: float,
    ya: float,
    vxa: float,
    vya: float,
    xt: float,
    yt: float,
    vxt: float,
    vyt: float,
) -> tuple[float, float, float]:
    """Separation, miss distance and closing speed of aircraft a with respect to intruder t.

    Args:
        xa, ya, xt, yt: positions (m).
        vxa, vya, vxt, vyt: velocities (m/s), ``V (cos psi, sin psi)`` (eqs. 1-2).

    Returns:
        d_sep (m): eq. 8, ``|p_a - p_t|``.
        d_cpa (m): eq. 14, ``d_sep sin(phi_t - phi_at)``, with eq. 13 read as arctan2
            (docs/model.md#reading-the-paper), computed as the equivalent cross product
            ``(V_at x r) / |V_at|``, r = p_t - p_a.
            Its magnitude is the miss distance of the straight-line relative motion; it is
            positive when the intruder will pass on the left of a's relative track, and the same
            seen from either aircraft. With no relative motion (V_at = 0) the separation never
            changes and d_cpa = d_sep.
        v_closing (m/s): eq. 15, ``(v_a - v_t) . (p_a - p_t) / d_sep``; negative while closing.
    """
    rx = xt - xa
    ry = yt - ya
    d_sep = math.sqrt(rx * rx + ry * ry)
    vx = vxa - vxt  # eq. 12
    vy = vya - vyt
    v_rel = math.sqrt(vx * vx + vy * vy)
    d_cpa = (vx * ry - vy * rx) / v_rel if v_rel > 1e-12 else d_sep
    v_closing = -(vx * rx + vy * ry) / d_sep if d_sep > 0.0 else 0.0
    return d_sep, d_cpa, v_closing


@njit(cache=True, error_model="numpy")
def min_distance_in_step(
    ax0: float,
    ay0: float,
    ax1: float,
    ay1: float,
    bx0: float,
    by0: float,
    bx1: float,
    by1: float,
) -> float:
    """Smallest separation of two aircraft during one step, each moving on its chord.

    Catches a pass-through that the end-of-step separation misses at large dt.
    """
    rx0 = ax0 - bx0
    ry0 = ay0 - by0
    drx = (ax1 - bx1) - rx0
    dry = (ay1 - by1) - ry0
    dd = drx * drx + dry * dry
    s = 0.0
    if dd > 0.0:
        s = -(rx0 * drx + ry0 * dry) / dd
        s = min(1.0, max(0.0, s))
    ex = rx0 + s * drx
    ey = ry0 + s * dry
    return math.sqrt(ex * ex + ey * ey)


@njit(cache=True)
def norm(x: float, y: float) -> float:
    """sqrt(x^2 + y^2) in plain IEEE arithmetic: unlike ``math.hypot`` (CPython's own algorithm,
    or the C library's) the same on every platform and in compiled code, so the encounters a
    scenario draws do not depend on either (acas_marl.sim.sampling)."""
    return math.sqrt(x * x + y * y)
