"""The one simulation core: state arrays of shape (encounters, aircraft) and one compiled step.

Every consumer steps encounters through :class:`Core`: the PettingZoo env with one encounter,
the batched Monte-Carlo engine and vector envs with thousands. Kinematics and geometry come from
:mod:`acas_marl.sim.physics`; outcomes (collision, then goal, then timeout), the reward (eqs. 23-30
as intended, docs/model.md#reading-the-paper), the safety cost, the observation (eq. 21) and
per-episode accumulators are computed here, once, inside the compiled loop.

The kernels are numba functions written in the subset of Python that numba compiles; with
``NUMBA_DISABLE_JIT=1`` the same source runs as plain Python (slowly) with the same results.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from acas_marl.errors import ScenarioError
from acas_marl.sim.limits import MAX_STEPS
from acas_marl.sim.observation import ObservationLayout
from acas_marl.sim.outcome import Outcome
from acas_marl.sim.physics import (
    advance,
    goal_geometry,
    heading_error_deg,
    min_distance_in_step,
    power,
    relative_geometry,
    turn_rate,
)
from acas_marl.sim.scenario import Scenario

# --- status codes (ST array): acas_marl.sim.outcome.Outcome, as plain ints for the kernels -----
IDLE = int(Outcome.IDLE)
ACTIVE = int(Outcome.ACTIVE)
GOAL = int(Outcome.GOAL)
COLLISION = int(Outcome.COLLISION)
TIMEOUT = int(Outcome.TIMEOUT)

# --- state fields S[e, i, :] ------------------------------------------------------------------
S_X, S_Y, S_PSI, S_COS, S_SIN, S_X0, S_Y0, S_DGOAL0, S_DDEVMAX, S_DGOALMAX = range(10)
# per-episode accumulators
A_PATH, A_MIN_DSEP, A_MIN_DCPA, A_T_THREAT, A_COST, A_RETURN, A_T_END = range(10, 17)
S_ALAT = 17  # the lateral acceleration of the last action (m/s^2)
#: the aircraft's speed in this encounter (m/s): its scenario speed, or the one drawn
S_V = 18
NS = 19

# --- aircraft parameters P[i, :] --------------------------------------------------------------
P_V, P_AMAX, P_RCOL, P_HAS_GOAL, P_GX, P_GY, P_RGOAL, P_TEAM = range(8)
#: 1: the aircraft's observation is written each step; 0: not (no policy reads it)
P_OBSERVE = 8
#: 1: some policy reads the aircraft's goal geometry (d_goal, d_dev, phi_goal); 0: nobody
#: does and, without rewards, it is not computed (NaN)
P_READ = 9
NP = 10

# --- global parameters G[:] -------------------------------------------------------------------
(
    G_DT,
    G_T,
    G_MAX_STEPS,
    G_R_GOAL,
    G_R_COL,
    G_DSAFE_F,
    G_K_PHI,
    G_K_CPA,
    G_K_DEV,
    G_K_GOAL,
    G_TIME_DISC,
    G_SHARED,
    G_NORMALISE,
    G_SINCOS,
    G_N_INTR,
    G_DIAG,
    G_VMAX,
    G_DDEVMAX,
    # the authors' code's departures from the paper, acas_marl.sim.authors_code.AuthorsCode
    G_AC_TURN,
    G_AC_EULER,
    G_AC_END,
    G_AC_TFIRST,
    G_AC_CLOCK,
    G_AC_ARCTAN,
    G_AC_LOOK,
    G_R_TIMEOUT,
    # observation.intruder_features == "relative": bearing, heading and speed per intruder
    G_INTR_REL,
    # 1: step rewards, terminal rewards and returns computed; 0: not (NaN)
    G_REWARDS,
    # observation.heading_encoding == "ego": no heading, the goal's bearing from the nose
    G_EGO,
) = range(29)
NG = 29

# --- outputs O[e, i, :]: raw SI values, the source of infos and metrics ------------------------
(
    O_T,
    O_X,
    O_Y,
    O_PSI,
    O_D_GOAL,
    O_D_DEV,
    O_PHI_GOAL,
    O_D_SEP,
    O_D_CPA,
    O_V_CLOSING,
    O_R_PHI,
    O_R_CPA,
    O_R_DEV,
    O_R_DGOAL,
    O_R_STEP,
    O_D_T,
    O_R_TERM,
    O_REWARD,
    O_COST,
    O_INTRUDER,
) = range(20)
NO = 20

#: Names of the output fields, in order (``psi`` and ``phi_goal`` in degrees).
OUTPUT_FIELDS: tuple[str, ...] = (
    "t",
    "x",
    "y",
    "psi",
    "d_goal",
    "d_dev",
    "phi_goal",
    "d_sep",
    "d_cpa",
    "v_closing",
    "r_phi_goal",
    "r_d_cpa",
    "r_d_dev",
    "r_d_goal",
    "r_step",
    "d_t",
    "r_terminal",
    "reward",
    "cost",
    "intruder",
)

#: Keys of :meth:`Core.policy_input` besides ``OUTPUT_FIELDS``: every aircraft's state, shape
#: (E, N) (``traffic_psi`` in degrees, ``traffic_status`` the status codes), ``slot``, shape
#: (E,), the row's encounter slot in the core, and ``turn_rates``, shape (E, K), the aircraft's
#: turn rates of this encounter (deg/s per interval of its ``turns`` manoeuvre; K =
#: ``Scenario.turn_columns``, at least 1, zeros without a manoeuvre).
TRAFFIC_FIELDS: tuple[str, ...] = (
    "traffic_x", "traffic_y", "traffic_psi", "traffic_status", "slot", "turn_rates",
)

#: Names of the per-episode accumulators, in order.
ACCUMULATOR_FIELDS: tuple[str, ...] = (
    "path_length",
    "min_d_sep",
    "min_abs_d_cpa",
    "time_threat",
    "cost_sum",
    "return",
    "t_end",
)

_FAR = 1e12
Arr = np.ndarray


# --- reward components (eqs. 27-30, as intended) ----------------------------------------------
@njit(cache=True, error_model="numpy")
def r_phi_goal(dphi_deg: float, k: float) -> float:
    """Eq. 27: (1 - Δφ_goal / 180)^k."""
    return power(1.0 - dphi_deg / 180.0, k)


@njit(cache=True, error_model="numpy")
def r_d_cpa(d_cpa: float, d_safe: float, k: float) -> float:
    """Eq. 28: min(1, (|d_cpa| / D_safe)^k)."""
    return min(1.0, power(abs(d_cpa) / d_safe, k))


@njit(cache=True, error_model="numpy")
def r_d_dev(d_dev: float, d_devmax: float, k: float) -> float:
    """Eq. 29 as intended: (1 - |d_dev| / D_devmax)^k if |d_dev| <= D_devmax, else 0."""
    a = abs(d_dev)
    if a > d_devmax:
        return 0.0
    return power(1.0 - a / d_devmax, k)


@njit(cache=True, error_model="numpy")
def r_d_goal(d_goal: float, d_goalmax: float, k: float) -> float:
    """Eq. 30 as intended: min(1, (1 - d_goal / d_goalmax)^k), 0 beyond d_goalmax."""
    u = 1.0 - d_goal / d_goalmax
    if u <= 0.0:
        return 0.0
    return min(1.0, power(u, k))


@njit(cache=True, error_model="numpy", inline="always")
def _put_angle(
    OBS: Arr, e: int, i: int, k: int, deg: float, s: float, c: float, sincos: bool,
    normalise: bool,
) -> int:
    """Write an angle at ``OBS[e, i, k]``: (sin, cos) given, or deg (/ 360); the next index."""
    if sincos:
        OBS[e, i, k] = s
        OBS[e, i, k + 1] = c
        return k + 2
    OBS[e, i, k] = deg / 360.0 if normalise else deg
    return k + 1


# --- kernels ----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _put_relative(OBS: Arr, e: int, i: int, k: int, S: Arr, j: int, normalise: bool,
                  vmax: float) -> None:
    """Intruder ``j`` as aircraft ``i`` sees it (``intruder_features: relative``), at
    ``OBS[e, i, k:k + 5]``: sin and cos of its bearing from ``i``'s nose and of its heading
    relative to ``i``'s (both counter-clockwise), and its speed (/ V_max when normalised)."""
    ci = S[e, i, S_COS]
    si = S[e, i, S_SIN]
    dx = S[e, j, S_X] - S[e, i, S_X]
    dy = S[e, j, S_Y] - S[e, i, S_Y]
    d = math.sqrt(dx * dx + dy * dy)
    if d > 0.0:
        OBS[e, i, k] = (dy * ci - dx * si) / d
        OBS[e, i, k + 1] = (dx * ci + dy * si) / d
    else:  # on top of each other: no bearing
        OBS[e, i, k] = 0.0
        OBS[e, i, k + 1] = 0.0
    cj = S[e, j, S_COS]
    sj = S[e, j, S_SIN]
    OBS[e, i, k + 2] = sj * ci - cj * si
    OBS[e, i, k + 3] = cj * ci + sj * si
    OBS[e, i, k + 4] = S[e, j, S_V] / vmax if normalise else S[e, j, S_V]


@njit(cache=True, error_model="numpy")
def _outputs(
    rows: Arr,
    n_rows: int,
    S: Arr,
    ST: Arr,
    steps: Arr,
    P: Arr,
    G: Arr,
    O: Arr,
    OBS: Arr,
    present: Arr,
    dmin: Arr,
    pair: Arr,
    order: Arr,
    vel: Arr,
) -> None:
    """Geometry, observation and step reward (not the terminal part) of every present aircraft
    of encounters ``rows[:n_rows]``; ``present`` and ``dmin`` have shape (E, N).

    One call per kernel call, not per encounter: each call of a compiled function taking these
    thirteen arrays, inlined or not, counts their references up and down (atomic operations,
    ~100 ns), more than the rest of a two-aircraft encounter's step costs.
    """
    N = S.shape[1]
    dt = G[G_DT]
    T = G[G_T]
    D = G[G_DIAG]
    vmax = G[G_VMAX]
    d_sep_norm = D + 2.0 * vmax * T
    K = int(G[G_N_INTR])
    sincos = G[G_SINCOS] > 0.5
    ego = G[G_EGO] > 0.5
    normalise = G[G_NORMALISE] > 0.5
    arctan = G[G_AC_ARCTAN] > 0.5
    look = G[G_AC_LOOK] > 0.5
    relative = G[G_INTR_REL] > 0.5
    rewards = G[G_REWARDS] > 0.5
    clock = G[G_AC_CLOCK] > 0.5
    time_disc = G[G_TIME_DISC] > 0.5
    for r in range(n_rows):
        e = rows[r]
        t = steps[e] * dt
        # the clock the observation and d_t read: the authors' counts observations (one ahead)
        t_obs = (steps[e] + 1) * dt if clock else t
        d_t = 1.0 - t_obs / T if time_disc else 1.0
        if d_t < 0.0 and not clock:
            d_t = 0.0
        # pairwise geometry, once per pair (d_sep, d_cpa and v_closing are symmetric)
        for i in range(N):
            if present[e, i]:
                c = S[e, i, S_V]
                vel[i, 0] = c * S[e, i, S_COS]
                vel[i, 1] = c * S[e, i, S_SIN]
                if look:  # one step ahead, heading turned by (a_lat / V) dt degrees
                    psi1 = S[e, i, S_PSI] + math.radians(S[e, i, S_ALAT] / c * dt)
                    vel[i, 2] = c * math.cos(psi1)
                    vel[i, 3] = c * math.sin(psi1)
                    vel[i, 4] = S[e, i, S_X] + vel[i, 2] * dt
                    vel[i, 5] = S[e, i, S_Y] + vel[i, 3] * dt
        for i in range(N):
            if not present[e, i]:
                continue
            for j in range(i + 1, N):
                if present[e, j]:
                    ds, dc, vc = relative_geometry(
                        S[e, i, S_X],
                        S[e, i, S_Y],
                        vel[i, 0],
                        vel[i, 1],
                        S[e, j, S_X],
                        S[e, j, S_Y],
                        vel[j, 0],
                        vel[j, 1],
                    )
                    if look:
                        _, _, vc = relative_geometry(
                            vel[i, 4], vel[i, 5], vel[i, 2], vel[i, 3],
                            vel[j, 4], vel[j, 5], vel[j, 2], vel[j, 3],
                        )
                    pair[i, j, 0] = ds
                    pair[i, j, 1] = dc
                    pair[i, j, 2] = vc
                    pair[j, i, 0] = ds
                    pair[j, i, 1] = dc
                    pair[j, i, 2] = vc
                    if arctan:  # eq. 13 with arctan: the sign flips where (v_a - v_t)_x < 0
                        vx = vel[i, 0] - vel[j, 0]
                        if vx < 0.0:
                            pair[i, j, 1] = -dc
                        elif vx > 0.0:
                            pair[j, i, 1] = -dc
        for i in range(N):
            if not present[e, i]:
                continue
            v = S[e, i, S_V]
            psi_deg = math.degrees(S[e, i, S_PSI])
            O[e, i, O_T] = t
            O[e, i, O_X] = S[e, i, S_X]
            O[e, i, O_Y] = S[e, i, S_Y]
            O[e, i, O_PSI] = psi_deg
            # intruders ordered by threat: closing ones (v_closing <= 0) first, each group
            # nearest first
            n_int = 0
            for j in range(N):
                if j != i and present[e, j]:
                    order[n_int] = j
                    n_int += 1
            for a in range(n_int):
                best = a
                for b in range(a + 1, n_int):
                    jb = order[b]
                    jbest = order[best]
                    kb = pair[i, jb, 0] + (_FAR if pair[i, jb, 2] > 0.0 else 0.0)
                    kbest = pair[i, jbest, 0] + (_FAR if pair[i, jbest, 2] > 0.0 else 0.0)
                    if kb < kbest:
                        best = b
                tmp = order[a]
                order[a] = order[best]
                order[best] = tmp
            if n_int > 0:
                j0 = order[0]
                d_sep = pair[i, j0, 0]
                d_cpa = pair[i, j0, 1]
                v_cl = pair[i, j0, 2]
                O[e, i, O_INTRUDER] = j0
            else:
                d_sep = math.inf
                d_cpa = math.inf
                v_cl = math.inf
                O[e, i, O_INTRUDER] = -1.0
            O[e, i, O_D_SEP] = d_sep
            O[e, i, O_D_CPA] = d_cpa
            O[e, i, O_V_CLOSING] = v_cl
            d_safe = G[G_DSAFE_F] * P[i, P_RCOL]
            O[e, i, O_COST] = 1.0 if dmin[e, i] < d_safe else 0.0
            # goal geometry and step reward
            has_goal = P[i, P_HAS_GOAL] > 0.5
            if has_goal and not (rewards or P[i, P_READ] > 0.5 or P[i, P_OBSERVE] > 0.5):
                # nobody reads it (the fly-to-goal baseline of an evaluation): not computed
                d_goal = phi_goal = d_dev = math.nan
                rphi = rcpa = rdev = rgoal = r_step = math.nan
            elif has_goal:
                d_goal, phi_goal, d_dev = goal_geometry(
                    S[e, i, S_X], S[e, i, S_Y], S[e, i, S_X0], S[e, i, S_Y0], P[i, P_GX], P[i, P_GY]
                )
                if rewards:
                    rphi = r_phi_goal(heading_error_deg(psi_deg, phi_goal), G[G_K_PHI])
                    rcpa = r_d_cpa(d_cpa, d_safe, G[G_K_CPA]) if n_int > 0 else 1.0
                    rdev = r_d_dev(d_dev, S[e, i, S_DDEVMAX], G[G_K_DEV])
                    rgoal = r_d_goal(d_goal, S[e, i, S_DGOALMAX], G[G_K_GOAL])
                    if n_int > 0 and v_cl <= 0.0:  # eq. 26: threat phase
                        r_step = rphi * rcpa * rdev
                    else:  # resolved phase (or no intruder at all)
                        r_step = rphi * rgoal
                else:  # not asked for: NaN, so that no sum of them passes for a return
                    rphi = rcpa = rdev = rgoal = r_step = math.nan
            else:
                d_goal = 0.0
                phi_goal = 0.0
                d_dev = 0.0
                rphi = 0.0
                rcpa = 0.0
                rdev = 0.0
                rgoal = 0.0
                r_step = 0.0
            O[e, i, O_D_GOAL] = d_goal
            O[e, i, O_D_DEV] = d_dev
            O[e, i, O_PHI_GOAL] = phi_goal
            O[e, i, O_R_PHI] = rphi
            O[e, i, O_R_CPA] = rcpa
            O[e, i, O_R_DEV] = rdev
            O[e, i, O_R_DGOAL] = rgoal
            O[e, i, O_R_STEP] = r_step
            O[e, i, O_D_T] = d_t if has_goal else 0.0
            if P[i, P_OBSERVE] < 0.5:  # no policy reads this aircraft's observation
                continue
            # observation (eq. 21, acas_marl.sim.observation), then K intruder triples
            OBS[e, i, 0] = t_obs / T if normalise else t_obs
            if ego:  # no heading: nothing in the observation depends on the frame
                k = 1
            else:
                k = _put_angle(OBS, e, i, 1, psi_deg, S[e, i, S_SIN], S[e, i, S_COS], sincos,
                               normalise)
            if has_goal:
                OBS[e, i, k] = d_dev / (v * T) if normalise else d_dev
                OBS[e, i, k + 1] = d_goal / S[e, i, S_DGOALMAX] if normalise else d_goal
            else:
                OBS[e, i, k] = 0.0
                OBS[e, i, k + 1] = 0.0
            k += 2
            if has_goal and ego:  # the goal's bearing from the nose, counter-clockwise
                rad = math.radians(phi_goal) - S[e, i, S_PSI]
                k = _put_angle(OBS, e, i, k, 0.0, math.sin(rad), math.cos(rad), True, normalise)
            elif has_goal and sincos:
                rad = math.radians(phi_goal)
                k = _put_angle(OBS, e, i, k, phi_goal, math.sin(rad), math.cos(rad), True,
                               normalise)
            elif has_goal:
                k = _put_angle(OBS, e, i, k, phi_goal, 0.0, 0.0, False, normalise)
            else:  # no goal: zeros in either encoding
                k = _put_angle(OBS, e, i, k, 0.0, 0.0, 0.0, sincos or ego, False)
            v_norm = v + vmax
            for m in range(K):
                if m < n_int:
                    jm = order[m]
                    ds = pair[i, jm, 0]
                    dc = pair[i, jm, 1]
                    vc = pair[i, jm, 2]
                    if normalise:
                        OBS[e, i, k] = ds / d_sep_norm
                        OBS[e, i, k + 1] = dc / D
                        OBS[e, i, k + 2] = vc / v_norm
                    else:
                        OBS[e, i, k] = ds
                        OBS[e, i, k + 1] = dc
                        OBS[e, i, k + 2] = vc
                    if relative:
                        _put_relative(OBS, e, i, k + 3, S, jm, normalise, vmax)
                else:  # padding: far away, wide miss, diverging
                    if normalise:
                        OBS[e, i, k] = 1.0
                        OBS[e, i, k + 1] = 1.0
                        OBS[e, i, k + 2] = 1.0
                    else:
                        OBS[e, i, k] = d_sep_norm
                        OBS[e, i, k + 1] = d_sep_norm
                        OBS[e, i, k + 2] = v_norm
                    if relative:  # no bearing, no heading (off the unit circle), speed 0
                        for f in range(5):
                            OBS[e, i, k + 3 + f] = 0.0
                k += 8 if relative else 3


@njit(cache=True, error_model="numpy")
def reset_kernel(
    S: Arr,
    ST: Arr,
    steps: Arr,
    P: Arr,
    G: Arr,
    O: Arr,
    OBS: Arr,
    init: Arr,
    idx: Arr,
    present: Arr,
    dmin: Arr,
    pair: Arr,
    order: Arr,
    vel: Arr,
) -> None:
    """Start encounters ``idx`` from ``init[k] = (x, y, psi_deg)`` per aircraft, or
    ``(x, y, psi_deg, speed, flies)``: an aircraft with ``flies`` 0 sits the encounter out
    (status ``IDLE``: it never moves, is never observed and never collides)."""
    N = S.shape[1]
    T = G[G_T]
    wide = init.shape[2] >= 5
    for kk in range(idx.shape[0]):
        e = idx[kk]
        steps[e] = 0
        for i in range(N):
            S[e, i, S_X] = init[kk, i, 0]
            S[e, i, S_Y] = init[kk, i, 1]
            psi = math.radians(init[kk, i, 2]) % (2.0 * math.pi)
            S[e, i, S_PSI] = psi
            S[e, i, S_COS] = math.cos(psi)
            S[e, i, S_SIN] = math.sin(psi)
            S[e, i, S_X0] = init[kk, i, 0]
            S[e, i, S_Y0] = init[kk, i, 1]
            S[e, i, S_V] = init[kk, i, 3] if wide else P[i, P_V]
            if P[i, P_HAS_GOAL] > 0.5:
                d0 = math.hypot(P[i, P_GX] - init[kk, i, 0], P[i, P_GY] - init[kk, i, 1])
            else:
                d0 = 0.0
            S[e, i, S_DGOAL0] = d0
            ddm = G[G_DDEVMAX]
            S[e, i, S_DDEVMAX] = ddm if ddm > 0.0 else 0.5 * d0
            if S[e, i, S_DDEVMAX] <= 0.0:
                S[e, i, S_DDEVMAX] = 1e-9
            S[e, i, S_DGOALMAX] = d0 + S[e, i, S_V] * T
            S[e, i, A_PATH] = 0.0
            S[e, i, A_MIN_DSEP] = math.inf
            S[e, i, A_MIN_DCPA] = math.inf
            S[e, i, A_T_THREAT] = 0.0
            S[e, i, A_COST] = 0.0
            S[e, i, A_RETURN] = 0.0
            S[e, i, A_T_END] = 0.0
            S[e, i, S_ALAT] = 0.0
            flies = init[kk, i, 4] > 0.5 if wide else True
            ST[e, i] = ACTIVE if flies else IDLE
            present[e, i] = flies
        for i in range(N):
            dmin[e, i] = math.inf
            for j in range(N):
                if j != i and present[e, i] and present[e, j]:
                    dx = S[e, i, S_X] - S[e, j, S_X]
                    dy = S[e, i, S_Y] - S[e, j, S_Y]
                    d = math.sqrt(dx * dx + dy * dy)
                    dmin[e, i] = min(dmin[e, i], d)
    _outputs(idx, idx.shape[0], S, ST, steps, P, G, O, OBS, present, dmin, pair, order, vel)
    for kk in range(idx.shape[0]):
        e = idx[kk]
        for i in range(N):
            S[e, i, A_MIN_DSEP] = dmin[e, i]
            O[e, i, O_R_STEP] = 0.0
            O[e, i, O_R_TERM] = 0.0
            O[e, i, O_REWARD] = 0.0


@njit(cache=True, error_model="numpy")
def step_kernel(
    S: Arr,
    ST: Arr,
    steps: Arr,
    P: Arr,
    G: Arr,
    actions: Arr,
    O: Arr,
    OBS: Arr,
    present: Arr,
    dmin: Arr,
    pair: Arr,
    order: Arr,
    vel: Arr,
    old: Arr,
    flags: Arr,
    hit: Arr,
    rows: Arr,
) -> None:
    """Advance every live encounter by one step with ``actions[e, i]`` in [-1, 1] (clipped)."""
    E, N = ST.shape
    dt = G[G_DT]
    max_steps = int(G[G_MAX_STEPS])
    turn_deg = G[G_AC_TURN] > 0.5
    euler = G[G_AC_EULER] > 0.5
    end_tests = G[G_AC_END] > 0.5
    tfirst = G[G_AC_TFIRST] > 0.5
    rewards = G[G_REWARDS] > 0.5
    any_goal = False
    for i in range(N):
        if P[i, P_HAS_GOAL] > 0.5:
            any_goal = True
    n_live = 0
    for e in range(E):
        live = False
        for i in range(N):
            present[e, i] = ST[e, i] == ACTIVE
            if present[e, i]:
                live = True
        if not live:
            continue
        rows[n_live] = e
        n_live += 1
        # 1. kinematics (eqs. 1-3)
        for i in range(N):
            old[i, 0] = S[e, i, S_X]
            old[i, 1] = S[e, i, S_Y]
            flags[e, i] = 0
            dmin[e, i] = math.inf
            if present[e, i]:
                a = actions[e, i]
                if a > 1.0:
                    a = 1.0
                elif a < -1.0:
                    a = -1.0
                v = S[e, i, S_V]
                a_lat = a * P[i, P_AMAX]
                S[e, i, S_ALAT] = a_lat
                if turn_deg:  # the authors': a_lat / V degrees per step
                    psi_dot = math.radians(a_lat / v) / dt
                else:
                    psi_dot = turn_rate(a_lat, v)
                if euler:  # the authors': heading first, then straight along the new one
                    psi = (S[e, i, S_PSI] + psi_dot * dt) % (2.0 * math.pi)
                    c = math.cos(psi)
                    s = math.sin(psi)
                    x = S[e, i, S_X] + v * c * dt
                    y = S[e, i, S_Y] + v * s * dt
                else:
                    x, y, psi, c, s = advance(
                        S[e, i, S_X],
                        S[e, i, S_Y],
                        S[e, i, S_PSI],
                        S[e, i, S_COS],
                        S[e, i, S_SIN],
                        v,
                        psi_dot,
                        dt,
                    )
                S[e, i, S_X] = x
                S[e, i, S_Y] = y
                S[e, i, S_PSI] = psi
                S[e, i, S_COS] = c
                S[e, i, S_SIN] = s
                S[e, i, A_PATH] += v * dt
        steps[e] += 1
        # 2. collision: separation below R_i + R_j at any time in the step (the authors':
        # at its end); hit: 1 collided, 2 inside the goal circle
        for i in range(N):
            hit[e, i] = 0
        for i in range(N):
            if not present[e, i]:
                continue
            for j in range(i + 1, N):
                if not present[e, j]:
                    continue
                if end_tests:
                    d = math.hypot(S[e, i, S_X] - S[e, j, S_X], S[e, i, S_Y] - S[e, j, S_Y])
                else:
                    d = min_distance_in_step(
                        old[i, 0],
                        old[i, 1],
                        S[e, i, S_X],
                        S[e, i, S_Y],
                        old[j, 0],
                        old[j, 1],
                        S[e, j, S_X],
                        S[e, j, S_Y],
                    )
                dmin[e, i] = min(dmin[e, i], d)
                dmin[e, j] = min(dmin[e, j], d)
                if d < P[i, P_RCOL] + P[j, P_RCOL]:
                    flags[e, i] = COLLISION
                    flags[e, j] = COLLISION
                    hit[e, i] = 1
                    hit[e, j] = 1
        # 3. goal, 4. timeout (the authors': timeout first)
        timeout = steps[e] >= max_steps
        for i in range(N):
            if present[e, i] and (flags[e, i] == 0 or tfirst):
                if P[i, P_HAS_GOAL] > 0.5:
                    # swept like the collision test: the goal counts when the chord of the
                    # step passes within R_goal of it, so a large dt cannot jump over it
                    gx = P[i, P_GX]
                    gy = P[i, P_GY]
                    if end_tests:
                        dg = math.hypot(S[e, i, S_X] - gx, S[e, i, S_Y] - gy)
                    else:
                        dg = min_distance_in_step(
                            old[i, 0], old[i, 1], S[e, i, S_X], S[e, i, S_Y], gx, gy, gx, gy
                        )
                    if dg < P[i, P_RGOAL]:
                        hit[e, i] += 2
                        if flags[e, i] == 0:
                            flags[e, i] = GOAL
                if timeout and (flags[e, i] == 0 or tfirst):
                    flags[e, i] = TIMEOUT
        # an aircraft without a goal stops when no aircraft with a goal flies any more
        if any_goal:
            goal_left = False
            for i in range(N):
                if present[e, i] and flags[e, i] == 0 and P[i, P_HAS_GOAL] > 0.5:
                    goal_left = True
            if not goal_left:
                for i in range(N):
                    if present[e, i] and flags[e, i] == 0:
                        flags[e, i] = TIMEOUT
    # 5. geometry, observation and step reward at the new state
    _outputs(rows, n_live, S, ST, steps, P, G, O, OBS, present, dmin, pair, order, vel)
    for r in range(n_live):
        e = rows[r]
        t = steps[e] * dt
        # 6. terminal reward (eq. 25), total reward (eq. 23), accumulators
        for i in range(N):
            if not present[e, i]:
                continue
            r_term = 0.0
            if P[i, P_HAS_GOAL] > 0.5 and tfirst:  # the authors': apart from the outcome
                if hit[e, i] & 1:
                    r_term += G[G_R_COL]
                if hit[e, i] & 2:
                    r_term += G[G_R_GOAL]
            elif P[i, P_HAS_GOAL] > 0.5:
                if flags[e, i] == GOAL:
                    r_term = G[G_R_GOAL]
                elif flags[e, i] == COLLISION:
                    r_term = G[G_R_COL]
                elif flags[e, i] == TIMEOUT:
                    r_term = G[G_R_TIMEOUT]
            if not rewards:
                r_term = math.nan
            O[e, i, O_R_TERM] = r_term
            O[e, i, O_REWARD] = O[e, i, O_D_T] * O[e, i, O_R_STEP] + r_term
            S[e, i, A_MIN_DSEP] = min(S[e, i, A_MIN_DSEP], dmin[e, i])
            vc = O[e, i, O_V_CLOSING]
            if vc <= 0.0:
                S[e, i, A_MIN_DCPA] = min(S[e, i, A_MIN_DCPA], abs(O[e, i, O_D_CPA]))
            if vc < 0.0:
                S[e, i, A_T_THREAT] += dt
            S[e, i, A_COST] += O[e, i, O_COST]
        if G[G_SHARED] > 0.5:  # shared mode: each team member gets the team's mean reward
            total = 0.0
            n_team = 0
            for i in range(N):
                if present[e, i] and P[i, P_TEAM] > 0.5:
                    total += O[e, i, O_REWARD]
                    n_team += 1
            if n_team > 0:
                for i in range(N):
                    if present[e, i] and P[i, P_TEAM] > 0.5:
                        O[e, i, O_REWARD] = total / n_team
        for i in range(N):
            if present[e, i]:
                S[e, i, A_RETURN] += O[e, i, O_REWARD]
                if flags[e, i] != 0:
                    ST[e, i] = flags[e, i]
                    S[e, i, A_T_END] = t


# --- the Python face of the core --------------------------------------------------------------
@dataclass(frozen=True)
class _Packed:
    P: np.ndarray
    G: np.ndarray


def pack(scenario: Scenario) -> _Packed:
    """Scenario -> the parameter arrays the kernels read.

    Raises:
        ScenarioError: a step limit above ``MAX_STEPS`` or a parameter that is not finite (a
            scenario that skipped :func:`acas_marl.sim.scenario_io.validate_scenario`; the
            kernels store the step limit as a float and cast it, and would run on silently).
    """
    sc = scenario
    if not 1 <= sc.max_steps <= MAX_STEPS:
        raise ScenarioError(
            f"scenario {sc.name!r}: t_episode / dt = {sc.max_steps} steps; expected 1 to "
            f"{MAX_STEPS} (validate_scenario checks every limit)"
        )
    N = len(sc.aircraft)
    P = np.zeros((N, NP))
    team = sc.reward_mode == "shared"
    for i, ac in enumerate(sc.aircraft):
        P[i, P_V] = ac.speed_max  # the speed of a 3-column init (fixed speeds only)
        P[i, P_AMAX] = ac.a_lat_max
        P[i, P_RCOL] = ac.r_collision
        if ac.goal is not None:
            P[i, P_HAS_GOAL] = 1.0
            P[i, P_GX] = ac.goal.x
            P[i, P_GY] = ac.goal.y
            P[i, P_RGOAL] = ac.goal.radius
        P[i, P_TEAM] = 1.0 if (team and ac.control == "learn" and ac.goal is not None) else 0.0
        P[i, P_OBSERVE] = 1.0
        P[i, P_READ] = 1.0
    r = sc.reward
    G = np.zeros(NG)
    G[G_DT] = sc.dt
    G[G_T] = sc.t_episode
    G[G_MAX_STEPS] = sc.max_steps
    G[G_R_GOAL] = r.r_goal
    G[G_R_COL] = r.r_collision
    G[G_DSAFE_F] = r.d_safe_factor
    G[G_K_PHI] = r.k_phi_goal
    G[G_K_CPA] = r.k_d_cpa
    G[G_K_DEV] = r.k_d_dev
    G[G_K_GOAL] = r.k_d_goal
    G[G_TIME_DISC] = 1.0 if r.time_discount else 0.0
    G[G_SHARED] = 1.0 if team else 0.0
    layout = ObservationLayout.of(sc)
    G[G_NORMALISE] = 1.0 if layout.normalise else 0.0
    G[G_SINCOS] = 1.0 if layout.sincos else 0.0
    G[G_EGO] = 1.0 if layout.ego else 0.0
    G[G_N_INTR] = layout.n_intruders
    G[G_DIAG] = sc.length_scale
    G[G_VMAX] = sc.speed_scale
    G[G_DDEVMAX] = r.d_devmax if r.d_devmax is not None else -1.0
    code = sc.authors_code
    for k, on in ((G_AC_TURN, code.turn_rate), (G_AC_EULER, code.euler),
                  (G_AC_END, code.end_of_step_tests), (G_AC_TFIRST, code.timeout_first),
                  (G_AC_CLOCK, code.step_counter), (G_AC_ARCTAN, code.d_cpa_arctan),
                  (G_AC_LOOK, code.v_closing_lookahead)):
        G[k] = 1.0 if on else 0.0
    G[G_R_TIMEOUT] = r.r_timeout
    G[G_INTR_REL] = 1.0 if layout.relative else 0.0
    G[G_REWARDS] = 1.0
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(G))):
        raise ScenarioError(
            f"scenario {sc.name!r}: a parameter is not finite; expected finite numbers "
            "(validate_scenario names which)"
        )
    return _Packed(P=P, G=G)


class Core:
    """``n_encounters`` encounters of one scenario, stepped together by the compiled kernels.

    Arrays (read them, do not write them):
        S: state and accumulators, shape (E, N, NS); ``S[..., S_PSI]`` in radians.
        status: per aircraft, ``IDLE``, ``ACTIVE``, ``GOAL``, ``COLLISION`` or ``TIMEOUT``.
        steps: steps taken in each encounter's current episode.
        O: raw outputs of the last step or reset, shape (E, N, NO), fields ``OUTPUT_FIELDS``.
        obs: observations, shape (E, N, obs_dim), float32.

    Args:
        scenario: the scenario.
        n_encounters: encounters stepped together (E).
        rewards: compute the rewards (off: the reward outputs and ``return`` are NaN).
        observe: the aircraft whose observations are written (default: all); the others'
            rows of :attr:`obs` stay 0.
        read: the aircraft whose goal geometry (``d_goal``, ``d_dev``, ``phi_goal``) some
            policy reads (default: all). Without rewards, an aircraft in neither ``observe``
            nor ``read`` does not compute it and those outputs are NaN; nothing else changes.
    """

    def __init__(
        self,
        scenario: Scenario,
        n_encounters: int = 1,
        rewards: bool = True,
        observe: Sequence[int] | None = None,
        read: Sequence[int] | None = None,
    ) -> None:
        if n_encounters < 1:
            raise ValueError(f"n_encounters must be >= 1, got {n_encounters}")
        self.scenario = scenario
        packed = pack(scenario)
        self.P = packed.P
        self.G = packed.G
        E, N = n_encounters, len(scenario.aircraft)
        self.G[G_REWARDS] = 1.0 if rewards else 0.0
        for name, col, which in (("observe", P_OBSERVE, observe), ("read", P_READ, read)):
            if which is None:
                continue
            bad = [i for i in which if not 0 <= int(i) < N]
            if bad:
                raise ValueError(f"{name}: aircraft {bad} not in 0..{N - 1}")
            self.P[:, col] = 0.0
            for i in which:
                self.P[int(i), col] = 1.0
        #: the aircraft whose observations :attr:`obs` holds (the others' rows stay 0)
        self.observed = tuple(int(i) for i in np.flatnonzero(self.P[:, P_OBSERVE] > 0.5))
        self.n_encounters = E
        self.n_aircraft = N
        self.layout = ObservationLayout.of(scenario)
        self.obs_dim = self.layout.size
        self.S = np.zeros((E, N, NS))
        self.status = np.full((E, N), IDLE, dtype=np.int64)
        self.steps = np.zeros(E, dtype=np.int64)
        self.O = np.zeros((E, N, NO))
        self.obs = np.zeros((E, N, self.obs_dim), dtype=np.float32)
        # per-encounter scratch of the kernels (E, N), and the rows they step
        self._present = np.zeros((E, N), dtype=np.bool_)
        self._dmin = np.zeros((E, N))
        self._pair = np.zeros((N, N, 3))
        self._order = np.zeros(max(N, 1), dtype=np.int64)
        self._old = np.zeros((N, 2))
        self._vel = np.zeros((N, 6))
        self._flags = np.zeros((E, N), dtype=np.int64)
        self._hit = np.zeros((E, N), dtype=np.int64)
        self._rows = np.zeros(E, dtype=np.int64)
        self._policy_inputs: dict[int, dict[str, np.ndarray]] = {}
        #: each encounter's turn rates (deg/s), columns 5 on of its initial-state row
        self.turn_rates = np.zeros((E, N, max(1, scenario.turn_columns)))

    def reset(self, init: np.ndarray, idx: np.ndarray | None = None) -> None:
        """Start encounters ``idx`` (default: all) from ``init`` of shape (len(idx), N, C):
        C = 3 (x, y, psi) or 5 (x, y, psi, speed, flies), the rows of
        :meth:`Scenario.sample_encounter`; 5 where the scenario draws speeds, 5 + K where an
        aircraft manoeuvres (K turn rates, kept in :attr:`turn_rates`)."""
        if idx is None:
            idx = np.arange(self.n_encounters, dtype=np.int64)
        idx = np.asarray(idx, dtype=np.int64)
        init = np.asarray(init, dtype=np.float64)
        C = self.scenario.encounter_columns
        cols = (C,) if C >= 5 else (3, 5)
        if init.ndim != 3 or init.shape[:2] != (idx.shape[0], self.n_aircraft) or (
            init.shape[2] not in cols
        ):
            want = " or ".join(str((idx.shape[0], self.n_aircraft, c)) for c in cols)
            raise ValueError(f"init must have shape {want}, got {init.shape}")
        reset_kernel(
            self.S,
            self.status,
            self.steps,
            self.P,
            self.G,
            self.O,
            self.obs,
            init,
            idx,
            self._present,
            self._dmin,
            self._pair,
            self._order,
            self._vel,
        )
        if C > 5:
            self.turn_rates[idx] = init[:, :, 5:]

    def step(self, actions: np.ndarray) -> None:
        """Advance every live encounter; ``actions`` has shape (E, N), values in [-1, 1]."""
        step_kernel(
            self.S,
            self.status,
            self.steps,
            self.P,
            self.G,
            actions,
            self.O,
            self.obs,
            self._present,
            self._dmin,
            self._pair,
            self._order,
            self._vel,
            self._old,
            self._flags,
            self._hit,
            self._rows,
        )

    @property
    def done(self) -> np.ndarray:
        """Encounters with no active aircraft, shape (E,)."""
        return np.all(self.status != ACTIVE, axis=1)

    def accumulators(self) -> np.ndarray:
        """Per-episode accumulators, shape (E, N, len(ACCUMULATOR_FIELDS)) (a copy)."""
        return self.S[:, :, A_PATH : A_T_END + 1].copy()

    def policy_input(self, index: int) -> dict[str, np.ndarray]:
        """Views of aircraft ``index``'s raw outputs, name -> array of shape (E,), for policies,
        and the :data:`TRAFFIC_FIELDS`: every aircraft's ``x``, ``y``, ``psi`` (deg) and status,
        shape (E, N), each row's encounter slot, shape (E,), and the aircraft's turn rates of
        the encounter, ``turn_rates`` (E, K) (``control: turns``; the scripted avoiders of
        :mod:`acas_marl.sim.avoiders` need the other aircraft's states; a policy that remembers
        across steps keys its memory by slot and starts afresh where ``t`` is 0).

        The views stay valid: the core updates its arrays in place, so they are built once.
        """
        views = self._policy_inputs.get(index)
        if views is None:
            views = {name: self.O[:, index, k] for k, name in enumerate(OUTPUT_FIELDS)}
            views["traffic_x"] = self.O[:, :, O_X]
            views["traffic_y"] = self.O[:, :, O_Y]
            views["traffic_psi"] = self.O[:, :, O_PSI]
            views["traffic_status"] = self.status
            views["slot"] = np.arange(self.n_encounters, dtype=np.int64)
            views["turn_rates"] = self.turn_rates[:, index, :]
            self._policy_inputs[index] = views
        return views
