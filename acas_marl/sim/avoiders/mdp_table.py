"""The MDP behind the ``mdp`` avoider: model, value iteration, and the cached cost table.

An ACAS Xu / HorizontalCAS-style model (Kochenderfer & Chryssanthacopoulos 2011; Julian et
al. 2016, "Policy compression for aircraft collision avoidance systems") of one intruder,
horizontal only, at the speeds and limits of one pair of aircraft:

- **State** (in the ownship's frame, x ahead, y to the left): range ``r`` to the intruder,
  its bearing ``theta`` from the ownship's heading, its heading relative to the ownship's
  ``psi``, and the previous advisory. Grid: ``r_grid`` (m, denser near the NMAC radius),
  ``n_theta`` and ``n_psi`` uniform angles; values between nodes interpolate multilinearly.
- **Advisories**: clear of conflict (COC), weak left / right and strong left / right, turns
  at fractions ``advisories`` of ``a_lat_max`` (left is a positive, counter-clockwise turn).
- **Dynamics** over one decision period ``dt``: both aircraft fly exact arcs at constant
  speed. Under an advisory the ownship turns as told; under COC (where the online logic flies
  to its goal) it turns left, straight or right at ``coc_turn`` of its limit; the intruder
  turns left, straight or right at ``int_turn`` of its limit. Side turns have probability
  ``p_turn`` each.
- **Costs**: ``c_nmac`` when the two come closer than ``r_nmac`` at any of ``substeps``
  points of the period (the episode ends there); ``c_alert[a]`` per period under advisory
  a; ``c_init`` for issuing an alert after COC, ``c_reversal`` for a turn to the other side,
  ``c_strengthen`` for weak -> strong on one side. Future costs are discounted by ``gamma``
  per period; an intruder beyond the grid's last range costs nothing more.

Value iteration (numba, parallel over ranges) solves
``V(s, p) = min_a [k(p, a) + C(s, a)]``, ``C(s, a) = E[c_nmac 1{NMAC} + gamma V(s', a)]``
until the largest change of V is below ``tol``; the table stored is C (float32), so that the
online logic's cost of advisory a after advisory p is ``k(p, a) + C(s, a)``. Tables are
cached under :func:`cache_dir` keyed by a hash of every parameter (:meth:`MDPParams.key`);
``acas-marl avoiders table`` builds the ones a scenario needs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit, prange

from acas_marl.sim.physics import min_distance_in_step

G0 = 9.80665
#: Environment variable naming the cache folder (default ``$XDG_CACHE_HOME/acas_marl`` or
#: ``~/.cache/acas_marl``).
CACHE_ENV = "ACAS_MARL_CACHE"
#: Index of clear of conflict among the advisories.
COC = 0

_R_GRID = (
    0, 5, 10, 15, *range(19, 25), 25, 27.5, 30, 32.5, 35, 37.5, *range(40, 60, 5),
    *range(60, 160, 10), *range(160, 300, 20), 300, 325, 350, 375, 400,
)


@dataclass(frozen=True)
class MDPParams:
    """Every number of the model (module docstring); ``key()`` names its table.

    The defaults are the paper's aircraft (40 m/s, 4 g, NMAC at 19.2 m); the costs are chosen
    in docs/baselines.md#the-mdp-logic.
    """

    v_own: float = 40.0
    v_int: float = 40.0
    a_max_own: float = 4.0 * G0
    a_max_int: float = 4.0 * G0
    r_nmac: float = 19.2
    dt: float = 0.5
    advisories: tuple[float, ...] = (0.0, 0.5, -0.5, 1.0, -1.0)
    coc_turn: float = 0.5
    int_turn: float = 0.5
    p_turn: float = 0.25
    c_nmac: float = 1.0
    c_alert: tuple[float, ...] = (0.0, 0.0005, 0.0005, 0.001, 0.001)
    c_init: float = 0.002
    c_reversal: float = 0.01
    c_strengthen: float = 0.0005
    gamma: float = 0.97
    r_grid: tuple[float, ...] = tuple(float(r) for r in _R_GRID)
    n_theta: int = 72
    n_psi: int = 72
    substeps: int = 10
    tol: float = 1e-6
    max_sweeps: int = 3000

    def __post_init__(self) -> None:
        bad = []
        for name in ("v_own", "v_int", "a_max_own", "a_max_int", "r_nmac", "dt", "c_nmac"):
            if not getattr(self, name) > 0:
                bad.append(f"{name} must be positive")
        if len(self.advisories) != 5 or self.advisories[0] != 0.0:
            bad.append("advisories: expected (0, weak left, weak right, strong left, strong right)")
        if len(self.c_alert) != len(self.advisories):
            bad.append("c_alert: one cost per advisory")
        if not 0 <= self.p_turn <= 0.5:
            bad.append("p_turn must lie in [0, 0.5]")
        if not 0 < self.gamma < 1:
            bad.append("gamma must lie in (0, 1)")
        r = np.asarray(self.r_grid)
        if r.size < 2 or r[0] != 0.0 or np.any(np.diff(r) <= 0):
            bad.append("r_grid: increasing, from 0")
        if self.n_theta < 8 or self.n_psi < 8 or self.substeps < 1:
            bad.append("n_theta, n_psi >= 8 and substeps >= 1")
        if bad:
            raise ValueError("MDPParams: " + "; ".join(bad))

    def key(self) -> str:
        """A short hash of every parameter: the table's name in the cache."""
        text = json.dumps(dataclasses.asdict(self), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def switch_costs(self) -> np.ndarray:
        """k(p, a), shape (5, 5): the cost of advisory a after advisory p, per period."""
        adv = np.asarray(self.advisories)
        k = np.zeros((5, 5))
        for p in range(5):
            for a in range(5):
                k[p, a] = self.c_alert[a]
                if a != COC and p == COC:
                    k[p, a] += self.c_init
                if a != COC and p != COC:
                    if adv[a] * adv[p] < 0:
                        k[p, a] += self.c_reversal
                    elif abs(adv[a]) > abs(adv[p]):
                        k[p, a] += self.c_strengthen
        return k

    def own_rates(self) -> tuple[np.ndarray, np.ndarray]:
        """The ownship's turn rates (rad/s) and, per advisory, the probability of each."""
        w = self.a_max_own / self.v_own
        fracs = sorted({*self.advisories, self.coc_turn, -self.coc_turn})
        rates = np.array([f * w for f in fracs])
        dist = np.zeros((5, len(fracs)))
        for a, f in enumerate(self.advisories):
            if a == COC:
                dist[a, fracs.index(self.coc_turn)] += self.p_turn
                dist[a, fracs.index(-self.coc_turn)] += self.p_turn
                dist[a, fracs.index(0.0)] += 1.0 - 2.0 * self.p_turn
            else:
                dist[a, fracs.index(f)] = 1.0
        return rates, dist

    def int_rates(self) -> tuple[np.ndarray, np.ndarray]:
        """The intruder's turn rates (rad/s) and their probabilities."""
        w = self.int_turn * self.a_max_int / self.v_int
        return (np.array([-w, 0.0, w]),
                np.array([self.p_turn, 1.0 - 2.0 * self.p_turn, self.p_turn]))


@dataclass
class MDPTable:
    """A solved model: ``C[ir, itheta, ipsi, a]`` (float32), the expected cost after advisory
    a from each grid state, and how the solution converged."""

    params: MDPParams
    C: np.ndarray
    sweeps: int
    residual: float
    residuals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    build_s: float = 0.0

    @property
    def r_max(self) -> float:
        return float(self.params.r_grid[-1])


# --- the model's kernels ------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _arc(x: float, y: float, h: float, v: float, w: float, t: float) -> tuple[float, float]:
    """Position after ``t`` s of a constant-rate turn ``w`` from (x, y) at heading ``h``."""
    if abs(w) < 1e-12:
        return x + v * t * math.cos(h), y + v * t * math.sin(h)
    return (x + v / w * (math.sin(h + w * t) - math.sin(h)),
            y - v / w * (math.cos(h + w * t) - math.cos(h)))


@njit(cache=True, parallel=True, error_model="numpy")
def transitions(
    r_grid: np.ndarray, n_theta: int, n_psi: int, v_o: float, v_i: float, w_own: np.ndarray,
    w_int: np.ndarray, dt: float, substeps: int, r_nmac: float, nxt: np.ndarray,
    nmac: np.ndarray,
) -> None:
    """Next states ``nxt[ir, it, ip, o, k] = (r, theta, psi)`` and NMAC flags for own rate o
    and intruder rate k from every grid state."""
    h = dt / substeps
    for ir in prange(r_grid.shape[0]):
        r = r_grid[ir]
        for it in range(n_theta):
            th = 2.0 * math.pi * it / n_theta
            for ip in range(n_psi):
                ps = 2.0 * math.pi * ip / n_psi
                for o in range(w_own.shape[0]):
                    wo = w_own[o]
                    for k in range(w_int.shape[0]):
                        wi = w_int[k]
                        xi0 = r * math.cos(th)
                        yi0 = r * math.sin(th)
                        ax, ay = 0.0, 0.0
                        bx, by = xi0, yi0
                        hit = r < r_nmac
                        for s in range(1, substeps + 1):
                            t = s * h
                            nax, nay = _arc(0.0, 0.0, 0.0, v_o, wo, t)
                            nbx, nby = _arc(xi0, yi0, ps, v_i, wi, t)
                            d = min_distance_in_step(ax, ay, nax, nay, bx, by, nbx, nby)
                            if d < r_nmac:
                                hit = True
                            ax, ay, bx, by = nax, nay, nbx, nby
                        ho = wo * dt  # the ownship's new heading: rotate into its frame
                        dx = bx - ax
                        dy = by - ay
                        c = math.cos(ho)
                        sn = math.sin(ho)
                        rx = c * dx + sn * dy
                        ry = -sn * dx + c * dy
                        nxt[ir, it, ip, o, k, 0] = math.sqrt(rx * rx + ry * ry)
                        nxt[ir, it, ip, o, k, 1] = math.atan2(ry, rx)
                        nxt[ir, it, ip, o, k, 2] = ps + (wi - wo) * dt
                        nmac[ir, it, ip, o, k] = hit


@njit(cache=True, error_model="numpy", inline="always")
def interp(
    V: np.ndarray, a: int, r_grid: np.ndarray, r: float, th: float, ps: float
) -> float:
    """``V[..., a]`` at (r, theta, psi) by multilinear interpolation (angles periodic);
    0 beyond the last range."""
    n_r = r_grid.shape[0]
    if r >= r_grid[n_r - 1]:
        return 0.0
    lo = 0
    hi = n_r - 1  # r_grid[lo] <= r < r_grid[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if r_grid[mid] <= r:
            lo = mid
        else:
            hi = mid
    i = lo
    fr = (r - r_grid[i]) / (r_grid[i + 1] - r_grid[i])
    n_t = V.shape[1]
    n_p = V.shape[2]
    u = (th / (2.0 * math.pi)) % 1.0 * n_t
    jt = int(u)
    ft = u - jt
    jt = jt % n_t
    jt1 = (jt + 1) % n_t
    w = (ps / (2.0 * math.pi)) % 1.0 * n_p
    jp = int(w)
    fp = w - jp
    jp = jp % n_p
    jp1 = (jp + 1) % n_p
    v0 = ((1 - ft) * ((1 - fp) * V[i, jt, jp, a] + fp * V[i, jt, jp1, a])
          + ft * ((1 - fp) * V[i, jt1, jp, a] + fp * V[i, jt1, jp1, a]))
    v1 = ((1 - ft) * ((1 - fp) * V[i + 1, jt, jp, a] + fp * V[i + 1, jt, jp1, a])
          + ft * ((1 - fp) * V[i + 1, jt1, jp, a] + fp * V[i + 1, jt1, jp1, a]))
    return (1 - fr) * v0 + fr * v1


@njit(cache=True, error_model="numpy")
def interp_max(
    V: np.ndarray, r_grid: np.ndarray, r: float, th: float, ps: float, out: np.ndarray
) -> None:
    """``out[a] = max(out[a], V[..., a] at (r, theta, psi))`` for every a (the interpolation of
    :func:`interp`, its weights computed once)."""
    n_r = r_grid.shape[0]
    if r >= r_grid[n_r - 1]:
        for a in range(out.shape[0]):
            out[a] = max(out[a], 0.0)
        return
    lo = 0
    hi = n_r - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if r_grid[mid] <= r:
            lo = mid
        else:
            hi = mid
    i = lo
    fr = (r - r_grid[i]) / (r_grid[i + 1] - r_grid[i])
    n_t = V.shape[1]
    n_p = V.shape[2]
    u = (th / (2.0 * math.pi)) % 1.0 * n_t
    jt = int(u)
    ft = u - jt
    jt = jt % n_t
    jt1 = (jt + 1) % n_t
    w = (ps / (2.0 * math.pi)) % 1.0 * n_p
    jp = int(w)
    fp = w - jp
    jp = jp % n_p
    jp1 = (jp + 1) % n_p
    w000 = (1 - fr) * (1 - ft) * (1 - fp)
    w001 = (1 - fr) * (1 - ft) * fp
    w010 = (1 - fr) * ft * (1 - fp)
    w011 = (1 - fr) * ft * fp
    w100 = fr * (1 - ft) * (1 - fp)
    w101 = fr * (1 - ft) * fp
    w110 = fr * ft * (1 - fp)
    w111 = fr * ft * fp
    for a in range(out.shape[0]):
        q = (w000 * V[i, jt, jp, a] + w001 * V[i, jt, jp1, a]
             + w010 * V[i, jt1, jp, a] + w011 * V[i, jt1, jp1, a]
             + w100 * V[i + 1, jt, jp, a] + w101 * V[i + 1, jt, jp1, a]
             + w110 * V[i + 1, jt1, jp, a] + w111 * V[i + 1, jt1, jp1, a])
        if q > out[a]:
            out[a] = q


@njit(cache=True, parallel=True, error_model="numpy")
def sweep(
    V: np.ndarray, Vn: np.ndarray, C: np.ndarray, r_grid: np.ndarray, nxt: np.ndarray,
    nmac: np.ndarray, p_own: np.ndarray, p_int: np.ndarray, k_switch: np.ndarray,
    r_nmac: float, c_nmac: float, gamma: float,
) -> float:
    """One Jacobi sweep: C and V_new from V; returns max |V_new - V|."""
    n_r, n_t, n_p, n_a = V.shape
    n_o = p_own.shape[1]
    n_k = p_int.shape[0]
    res = np.zeros(n_r)
    for ir in prange(n_r):
        worst = 0.0
        for it in range(n_t):
            for ip in range(n_p):
                for a in range(n_a):
                    if r_grid[ir] < r_nmac:
                        C[ir, it, ip, a] = c_nmac
                        continue
                    ev = 0.0
                    for o in range(n_o):
                        po = p_own[a, o]
                        if po == 0.0:
                            continue
                        for k in range(n_k):
                            p = po * p_int[k]
                            if p == 0.0:
                                continue
                            if nmac[ir, it, ip, o, k]:
                                ev += p * c_nmac
                            else:
                                ev += p * gamma * interp(
                                    V, a, r_grid, nxt[ir, it, ip, o, k, 0],
                                    nxt[ir, it, ip, o, k, 1], nxt[ir, it, ip, o, k, 2])
                    C[ir, it, ip, a] = ev
                for prev in range(n_a):
                    best = math.inf
                    for a in range(n_a):
                        q = k_switch[prev, a] + C[ir, it, ip, a]
                        if q < best:
                            best = q
                    if r_grid[ir] < r_nmac:
                        best = c_nmac
                    Vn[ir, it, ip, prev] = best
                    worst = max(worst, abs(best - V[ir, it, ip, prev]))
        res[ir] = worst
    return res.max()


def solve(params: MDPParams, progress: Callable[[int, float], None] | None = None) -> MDPTable:
    """Value iteration on the model of ``params`` (module docstring)."""
    t0 = time.perf_counter()
    p = params
    r_grid = np.asarray(p.r_grid, dtype=np.float64)
    w_own, p_own = p.own_rates()
    w_int, p_int = p.int_rates()
    shape = (r_grid.size, p.n_theta, p.n_psi)
    nxt = np.zeros((*shape, w_own.size, w_int.size, 3), dtype=np.float32)
    nmac = np.zeros((*shape, w_own.size, w_int.size), dtype=np.bool_)
    transitions(r_grid, p.n_theta, p.n_psi, p.v_own, p.v_int, w_own, w_int, p.dt, p.substeps,
                p.r_nmac, nxt, nmac)
    V = np.zeros((*shape, 5))
    Vn = np.zeros_like(V)
    C = np.zeros_like(V)
    k_switch = p.switch_costs()
    residuals = []
    res = math.inf
    n = 0
    while n < p.max_sweeps and res > p.tol:
        res = sweep(V, Vn, C, r_grid, nxt, nmac, p_own, p_int, k_switch, p.r_nmac, p.c_nmac,
                    p.gamma)
        V, Vn = Vn, V
        n += 1
        residuals.append(res)
        if progress is not None:
            progress(n, res)
    # C of the last sweep is consistent with the V it started from; one more makes it match V
    sweep(V, Vn, C, r_grid, nxt, nmac, p_own, p_int, k_switch, p.r_nmac, p.c_nmac, p.gamma)
    return MDPTable(p, C.astype(np.float32), n, float(res), np.asarray(residuals),
                    time.perf_counter() - t0)


# --- the cache ----------------------------------------------------------------------------------
def cache_dir() -> Path:
    """Where tables are cached: ``$ACAS_MARL_CACHE``, else ``$XDG_CACHE_HOME/acas_marl``, else
    ``~/.cache/acas_marl``; tables lie in its ``mdp/`` folder."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "acas_marl"


def table_path(params: MDPParams, folder: Path | None = None) -> Path:
    return (folder or cache_dir()) / "mdp" / f"mdp_{params.key()}.npz"


def save_table(table: MDPTable, path: Path) -> Path:
    """Write ``table`` to ``path`` (an ``.npz``) through a temporary file, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    meta = {"params": dataclasses.asdict(table.params), "sweeps": table.sweeps,
            "residual": table.residual, "build_s": table.build_s}
    try:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, C=table.C, residuals=table.residuals,
                                meta=np.array(json.dumps(meta)))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def load_table(path: Path, params: MDPParams) -> MDPTable | None:
    """The table at ``path`` if it holds ``params`` (else None: a stale or foreign file)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            C = z["C"]
            residuals = z["residuals"]
    except (OSError, ValueError, KeyError):
        return None
    want = json.loads(json.dumps(dataclasses.asdict(params)))
    shape = (len(params.r_grid), params.n_theta, params.n_psi, 5)
    if meta.get("params") != want or C.shape != shape:
        return None
    return MDPTable(params, C, int(meta["sweeps"]), float(meta["residual"]), residuals,
                    float(meta.get("build_s", 0.0)))


def get_table(
    params: MDPParams, folder: Path | None = None, build: bool = True,
    progress: Callable[[int, float], None] | None = None,
) -> MDPTable:
    """The cached table of ``params``, solved and cached first if needed (``build``).

    Raises:
        FileNotFoundError: no cached table and ``build`` is False.
    """
    path = table_path(params, folder)
    table = load_table(path, params) if path.is_file() else None
    if table is not None:
        return table
    if not build:
        raise FileNotFoundError(f"no MDP table for these parameters at {path}")
    table = solve(params, progress)
    save_table(table, path)
    return table
