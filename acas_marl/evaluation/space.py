"""The encounter space of the rare-event estimator: encounters as a function of ``(u, k)``.

Every :class:`~acas_marl.sim.scenario.Uniform` value of a start (of every option of a
:class:`~acas_marl.sim.scenario.StartChoice`; x, y, psi of a start state, t_cpa, d_cpa,
approach_angle of a start relative to an earlier aircraft) and every drawn turn rate of a
:class:`~acas_marl.sim.scenario.Turns` manoeuvre is one coordinate ``u_j`` in [0, 1]
(value = ``low + u_j (high - low)``); every choice is one categorical coordinate ``k_c``
(:class:`EncounterSpace`). :class:`Proposal` is the family the cross-entropy method adapts over
that space (docs/rare_events.md).

**Relative starts.** The scenario redraws a relative start until it lies inside the airspace
and clear of the aircraft placed before it (:class:`~acas_marl.sim.scenario.RelativeStart`),
so its values have the density ``p(v) 1_A(v, s) / Z(s)`` given the earlier aircraft's states
``s``, with ``Z(s) = P(A | s)`` the acceptance probability of one draw. The encounter density in
``(u, k)`` is then the product of the uniforms and the choices times ``1_A / Z`` for every
relative start (:meth:`EncounterSpace.log_target`); ``Z(s)`` is computed for each encounter by
quadrature over :data:`Z_POINTS` scrambled Sobol points of the start's box (fixed seed: the same
points every time), an acceptance test of geometry only, with no episode flown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from scipy import stats
from scipy.stats import qmc

from acas_marl.sim.scenario import (
    RelativeStart,
    Scenario,
    StartChoice,
    StartOption,
    Uniform,
)

_STATE_FIELDS = ("x", "y", "psi")
_RELATIVE_FIELDS = ("t_cpa", "d_cpa", "approach_angle")
#: Quadrature points of each acceptance probability Z(s) of a relative start (a power of 2).
Z_POINTS = 4096


@dataclass(frozen=True)
class Coordinate:
    """One continuous coordinate: ``field`` of ``aircraft``'s start (option ``option`` of its
    choice, or -1 without a choice), ``low + u (high - low)``."""

    aircraft: int
    option: int
    field: str
    low: float
    high: float

    @property
    def label(self) -> str:
        opt = "" if self.option < 0 else f"[{self.option}]"
        return f"a{self.aircraft}{opt}.{self.field}"


@dataclass(frozen=True)
class Choice:
    """One categorical coordinate: which option of ``aircraft``'s start choice, with the
    nominal probabilities ``probs``."""

    aircraft: int
    probs: tuple[float, ...]

    @property
    def label(self) -> str:
        return f"a{self.aircraft}.choice"


class EncounterSpace:
    """The encounters of ``scenario`` as a function of ``(u, k)``: ``u`` (n, d) in [0, 1],
    ``k`` (n, c) integer choices.

    Args:
        scenario: a scenario whose starts are start states, starts relative to an earlier
            aircraft, or choices of them; its aircraft may fly a ``turns`` manoeuvre.

    Raises:
        ValueError: a drawn speed or a traffic count (not parametrised), or a relative start
            whose reference is not listed before it.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        if scenario.traffic_count is not None or any(isinstance(a.speed, Uniform)
                                                     for a in scenario.aircraft):
            raise ValueError("drawn speeds and traffic counts are not supported by the "
                             "rare-event estimator; fix the speeds and the traffic")
        coords: list[Coordinate] = []
        choices: list[Choice] = []
        self._options: list[tuple[StartOption, ...]] = []
        self._choice_of: list[int] = []  # aircraft -> choice column, or -1
        for i, ac in enumerate(scenario.aircraft):
            start = ac.start
            opts = start.options if isinstance(start, StartChoice) else (start,)
            self._options.append(tuple(opts))
            if isinstance(start, StartChoice):
                n = len(opts)
                w = np.ones(n) if start.weights is None else np.asarray(start.weights, float)
                self._choice_of.append(len(choices))
                choices.append(Choice(i, tuple(float(p) for p in w / w.sum())))
            else:
                self._choice_of.append(-1)
            for k, s in enumerate(opts):
                if isinstance(s, RelativeStart) and scenario.index(s.reference) >= i:
                    raise ValueError(f"aircraft {ac.name!r}: relative_to {s.reference!r} must "
                                     "name an aircraft listed before it")
                for f in _fields(s):
                    v = getattr(s, f)
                    if isinstance(v, Uniform):
                        opt = k if isinstance(start, StartChoice) else -1
                        coords.append(Coordinate(i, opt, f, float(v.low), float(v.high)))
            if ac.turns is not None and ac.turns.rates is None:
                r = float(ac.turns.max_rate)
                coords += [Coordinate(i, -1, f"turn[{m}]", -r, r)
                           for m in range(ac.turns.segments(scenario.t_episode))]
        self.coords = tuple(coords)
        self.choices = tuple(choices)
        self.relative = any(isinstance(o, RelativeStart) for opts in self._options for o in opts)
        self._z_unit = qmc.Sobol(2, scramble=True, seed=20261216).random(Z_POINTS)

    @property
    def d(self) -> int:
        """Continuous coordinates."""
        return len(self.coords)

    @property
    def c(self) -> int:
        """Categorical coordinates."""
        return len(self.choices)

    def labels(self) -> list[str]:
        return [c.label for c in self.coords] + [c.label for c in self.choices]

    def option_of(self, k: np.ndarray, aircraft: int) -> np.ndarray:
        """The option each row flies for ``aircraft`` (0 without a choice), shape (n,)."""
        col = self._choice_of[aircraft]
        return np.zeros(k.shape[0], dtype=np.int64) if col < 0 else k[:, col].astype(np.int64)

    def used(self, k: np.ndarray) -> np.ndarray:
        """Which continuous coordinates each row's encounter depends on, shape (n, d) bool
        (a coordinate of an option not chosen is drawn but unused)."""
        out = np.ones((k.shape[0], self.d), dtype=bool)
        for j, co in enumerate(self.coords):
            if co.option >= 0:
                out[:, j] = self.option_of(k, co.aircraft) == co.option
        return out

    def states(self, u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Initial states (n, N, C) as :meth:`Scenario.sample_encounter` builds them: x, y (m),
        psi (deg in [0, 360)), and where C > 3 the speed, 1 (flies) and the turn rates (deg/s).
        A relative start that the scenario would redraw (:meth:`place`) is placed anyway."""
        return self.place(u, k)[0]

    def place(self, u: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`states` and whether each row is an encounter the scenario accepts (every
        relative start inside the airspace and clear of the aircraft before it), shape (n,)."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        k = np.asarray(k, dtype=np.int64).reshape(u.shape[0], self.c)
        n = u.shape[0]
        sc = self.scenario
        out = np.zeros((n, len(sc.aircraft), sc.encounter_columns))
        ok = np.ones(n, dtype=bool)
        col = {(co.aircraft, co.option, co.field): j for j, co in enumerate(self.coords)}
        for i, ac in enumerate(sc.aircraft):
            opt = self.option_of(k, i)
            choice = self._choice_of[i] >= 0
            for o, s in enumerate(self._options[i]):
                rows = opt == o
                if not rows.any():
                    continue
                vals = []
                for f in _fields(s):
                    v = getattr(s, f)
                    if isinstance(v, Uniform):
                        j = col[(i, o if choice else -1, f)]
                        vals.append(v.low + u[rows, j] * (v.high - v.low))
                    else:
                        vals.append(np.full(int(rows.sum()), float(v)))
                if isinstance(s, RelativeStart):
                    x, y, psi, acc = self._relative(i, s, out[rows], *vals)
                    ok[rows] &= acc
                else:
                    x, y, psi = vals
                    if s.psi_relative_to_goal:
                        if ac.goal is None:
                            raise ValueError(f"aircraft {ac.name!r}: psi_relative_to_goal "
                                             "needs a goal")
                        psi = psi + np.degrees(np.arctan2(ac.goal.y - y, ac.goal.x - x))
                out[rows, i, :3] = np.stack([x, y, psi % 360.0], axis=1)
            if out.shape[2] > 3:
                out[:, i, 3] = ac.speed_fixed
                out[:, i, 4] = 1.0
            if ac.turns is not None:
                if ac.turns.rates is not None:
                    out[:, i, 5 : 5 + len(ac.turns.rates)] = np.asarray(ac.turns.rates)
                else:
                    for m in range(ac.turns.segments(sc.t_episode)):
                        co = self.coords[col[(i, -1, f"turn[{m}]")]]
                        out[:, i, 5 + m] = co.low + u[:, col[(i, -1, f"turn[{m}]")]] * (
                            co.high - co.low)
        return out, ok

    def _relative(self, i: int, s: RelativeStart, placed: np.ndarray, t_cpa: np.ndarray,
                  d_cpa: np.ndarray, angle: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Aircraft ``i``'s start relative to its reference in ``placed`` (rows, N, C; the
        aircraft before ``i`` filled), as :meth:`Scenario._relative_start` places it, and
        whether the scenario accepts it. Broadcasts: ``t_cpa`` etc. may be (rows, M)."""
        sc = self.scenario
        j = sc.index(s.reference)
        shape = np.broadcast_shapes(t_cpa.shape, d_cpa.shape, angle.shape)
        ex = (slice(None),) + (None,) * (len(shape) - 1)
        xr, yr, psir = placed[:, j, 0][ex], placed[:, j, 1][ex], placed[:, j, 2][ex]
        vr, v = sc.aircraft[j].speed_fixed, sc.aircraft[i].speed_fixed
        vrx, vry = vr * np.cos(np.radians(psir)), vr * np.sin(np.radians(psir))
        psi = (psir + angle) % 360.0
        vx, vy = v * np.cos(np.radians(psi)), v * np.sin(np.radians(psi))
        ux, uy = vrx - vx, vry - vy
        v_rel = np.hypot(ux, uy)
        ok = v_rel >= 1e-9
        safe = np.where(ok, v_rel, 1.0)
        x = xr + d_cpa * -(uy / safe) + ux * t_cpa
        y = yr + d_cpa * (ux / safe) + uy * t_cpa
        ok &= (x >= 0.0) & (x <= sc.airspace.width) & (y >= 0.0) & (y <= sc.airspace.height)
        r_i = sc.aircraft[i].r_collision
        for m in range(i):
            d = np.hypot(x - placed[:, m, 0][ex], y - placed[:, m, 1][ex])
            ok &= d >= r_i + sc.aircraft[m].r_collision
        full = np.broadcast(x, y, psi, ok).shape
        return (np.broadcast_to(x, full), np.broadcast_to(y, full),
                np.broadcast_to(psi, full), np.broadcast_to(ok, full))

    def log_z(self, init: np.ndarray, k: np.ndarray, chunk: int = 4096) -> np.ndarray:
        """Sum over the relative starts of log Z(s): the log acceptance probability of one
        draw of each, given the earlier aircraft's states in ``init`` (n, N, C); 0 without
        relative starts.

        For fixed (t_cpa, approach_angle) the start moves along a line as d_cpa varies, so the
        accepted d_cpa form an interval (the airspace) less one interval per earlier aircraft
        (its collision disc): their length is exact. The remaining 2-D integral over
        (t_cpa, approach_angle) is a quadrature over :data:`Z_POINTS` fixed scrambled Sobol
        points (docs/rare_events.md#relative-starts gives its accuracy)."""
        sc = self.scenario
        out = np.zeros(init.shape[0])
        if not self.relative:
            return out
        for i in range(len(sc.aircraft)):
            opt = self.option_of(k, i)
            for o, s in enumerate(self._options[i]):
                if isinstance(s, RelativeStart):
                    rows = np.flatnonzero(opt == o)
                    for lo in range(0, rows.shape[0], chunk):
                        r = rows[lo : lo + chunk]
                        z = self._z(i, s, init[r])
                        out[r] += np.log(np.maximum(z, 1e-300))
        return out

    def _z(self, i: int, s: RelativeStart, placed: np.ndarray) -> np.ndarray:
        """Z(s) of aircraft ``i``'s relative start ``s`` for each row of ``placed``, (rows,)."""
        sc = self.scenario
        j = sc.index(s.reference)
        t = _quantile(s.t_cpa, self._z_unit[:, 0])
        a = np.radians(_quantile(s.approach_angle, self._z_unit[:, 1]))
        vr, v = sc.aircraft[j].speed_fixed, sc.aircraft[i].speed_fixed
        ux, uy = vr - v * np.cos(a), -v * np.sin(a)  # in the reference's body frame
        d_lo, d_hi = ((float(s.d_cpa.low), float(s.d_cpa.high)) if isinstance(s.d_cpa, Uniform)
                      else (float(s.d_cpa),) * 2)
        radii = np.array([sc.aircraft[i].r_collision + sc.aircraft[m].r_collision
                          for m in range(i)], dtype=float)
        out = np.empty(placed.shape[0])
        _z_kernel(np.ascontiguousarray(placed[:, j, :3]),
                  np.ascontiguousarray(placed[:, :i, :2]), radii, ux * t, uy * t, ux, uy,
                  d_lo, d_hi, float(sc.airspace.width), float(sc.airspace.height), out)
        return out

    def log_target(self, u: np.ndarray, k: np.ndarray, init: np.ndarray,
                   accepted: np.ndarray) -> np.ndarray:
        """Log density of the scenario's encounter distribution at (u, k): the product density
        (:meth:`log_nominal`) minus :meth:`log_z`, and -inf where the scenario would redraw."""
        lp = self.log_nominal(u, k)
        if not self.relative:
            return lp
        out = np.full(lp.shape[0], -np.inf)
        a = np.flatnonzero(accepted)
        out[a] = lp[a] - self.log_z(init[a], k[a])
        return out

    def nominal(self) -> Proposal:
        """The nominal distribution as a proposal (U(0, 1) and the scenario's weights)."""
        return Proposal(np.full(self.d, _U_MEAN), np.full(self.d, np.inf),
                        [np.asarray(c.probs) for c in self.choices], defensive=0.0, space=self)

    def log_nominal(self, u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Log density of the product distribution in (u, k) coordinates (u uniform: the
        choices only): the scenario's own where it has no relative start (else
        :meth:`log_target`)."""
        out = np.zeros(np.asarray(u).shape[0])
        for c, ch in enumerate(self.choices):
            out += np.log(np.asarray(ch.probs))[k[:, c]]
        return out


# --- the proposal ---------------------------------------------------------------------------
#: Mean and standard deviation of U(0, 1): where a uniform coordinate's fit starts from.
_U_MEAN, _U_SD = 0.5, math.sqrt(1.0 / 12.0)


@dataclass
class Proposal:
    """Independent truncated normals on [0, 1] (mean ``mu_j``, scale ``sigma_j``; ``sigma_j =
    inf`` is U(0, 1)) per continuous coordinate and categorical ``probs[c]`` per choice, mixed
    with the nominal distribution: q = defensive p + (1 - defensive) q_adapted.

    A truncated normal keeps its density where a failure region meets the edge of a range (a
    Beta with a shape above 1 vanishes there, which starves the edge of samples and biases the
    estimate low). The defensive component bounds every importance weight by 1 / defensive.
    """

    mu: np.ndarray
    sigma: np.ndarray
    probs: list[np.ndarray]
    defensive: float
    space: EncounterSpace

    def _bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        fin = np.isfinite(self.sigma)
        sig = np.where(fin, self.sigma, 1.0)
        return fin, (0.0 - self.mu) / sig, (1.0 - self.mu) / sig

    def sample(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` draws: u (n, d), k (n, c)."""
        sp = self.space
        nominal = rng.random(n) < self.defensive
        u = rng.random((n, sp.d))
        fin, lo, hi = self._bounds()
        for j in np.flatnonzero(fin):
            u[:, j] = stats.truncnorm.rvs(lo[j], hi[j], loc=self.mu[j], scale=self.sigma[j],
                                          size=n, random_state=rng)
        u[nominal] = rng.random((int(nominal.sum()), sp.d))
        k = np.empty((n, sp.c), dtype=np.int64)
        for c, ch in enumerate(sp.choices):
            k[:, c] = rng.choice(len(ch.probs), size=n, p=self.probs[c])
            k[nominal, c] = rng.choice(len(ch.probs), size=int(nominal.sum()), p=ch.probs)
        return np.clip(u, 0.0, 1.0), k

    def log_adapted(self, u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Log density of the adapted component over the coordinates each row uses."""
        used = self.space.used(k)
        lp = np.zeros_like(u)
        fin, lo, hi = self._bounds()
        for j in np.flatnonzero(fin):
            lp[:, j] = stats.truncnorm.logpdf(u[:, j], lo[j], hi[j], loc=self.mu[j],
                                              scale=self.sigma[j])
        out = np.where(used, lp, 0.0).sum(axis=1)
        for c in range(self.space.c):
            out += np.log(self.probs[c])[k[:, c]]
        return np.asarray(out)

    def log_density(self, u: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Log density of the mixture (the coordinates not used integrate out of both parts)."""
        la = self.log_adapted(u, k)
        ln = self.space.log_nominal(u, k)
        if self.defensive <= 0.0:
            return la
        return np.logaddexp(math.log(self.defensive) + ln, math.log1p(-self.defensive) + la)

    def widened(self, factor: float) -> Proposal:
        """The same proposal with every adapted standard deviation times ``factor``."""
        return Proposal(self.mu.copy(), self.sigma * factor, [p.copy() for p in self.probs],
                        self.defensive, self.space)

    def describe(self) -> dict[str, Any]:
        sp = self.space
        return {
            "family": "truncated normal on [0, 1] per coordinate, categorical per choice",
            "defensive": self.defensive,
            "continuous": [
                {"coordinate": co.label, "mu": float(self.mu[j]),
                 "sigma": float(self.sigma[j]) if np.isfinite(self.sigma[j]) else None,
                 "mu_value": co.low + float(self.mu[j]) * (co.high - co.low),
                 "sigma_value": float(self.sigma[j]) * (co.high - co.low)
                 if np.isfinite(self.sigma[j]) else None}
                for j, co in enumerate(sp.coords)
            ],
            "choices": [{"coordinate": ch.label, "probs": [float(p) for p in self.probs[c]]}
                        for c, ch in enumerate(sp.choices)],
        }


def fit(prop: Proposal, u: np.ndarray, k: np.ndarray, w: np.ndarray,
         smoothing: float) -> Proposal:
    """Weighted mean and standard deviation of the elite rows (each coordinate over the rows
    that use it), smoothed with the previous ones; weighted choice frequencies likewise."""
    sp = prop.space
    used = sp.used(k)
    mu, sigma = prop.mu.copy(), prop.sigma.copy()
    for j in range(sp.d):
        ww = w * used[:, j]
        if ww.sum() <= 0:
            continue
        ww = ww / ww.sum()
        m = float(np.sum(ww * u[:, j]))
        sd = math.sqrt(float(np.sum(ww * (u[:, j] - m) ** 2)))
        m0, sd0 = (mu[j], sigma[j]) if np.isfinite(sigma[j]) else (_U_MEAN, _U_SD)
        mu[j] = smoothing * m + (1 - smoothing) * m0
        sigma[j] = max(smoothing * sd + (1 - smoothing) * sd0, 1e-7)
    probs = []
    for c, ch in enumerate(sp.choices):
        f = np.bincount(k[:, c], weights=w, minlength=len(ch.probs))
        f = f / f.sum() if f.sum() > 0 else prop.probs[c]
        p = smoothing * f + (1 - smoothing) * prop.probs[c]
        p = 0.98 * p + 0.02 * np.asarray(ch.probs)  # every option keeps some mass
        probs.append(p / p.sum())
    return Proposal(mu, sigma, probs, prop.defensive, sp)


def _fields(s: StartOption) -> tuple[str, ...]:
    return _RELATIVE_FIELDS if isinstance(s, RelativeStart) else _STATE_FIELDS


def _quantile(v: float | Uniform, q: np.ndarray) -> np.ndarray:
    if isinstance(v, Uniform):
        return v.low + q * (v.high - v.low)
    return np.full(q.shape, float(v))


@numba.njit(cache=True)
def _z_kernel(ref: np.ndarray, others: np.ndarray, radii: np.ndarray, p0bx: np.ndarray,
              p0by: np.ndarray, ubx: np.ndarray, uby: np.ndarray, d_lo: float, d_hi: float,
              width: float, height: float, out: np.ndarray) -> None:
    """out[e]: the mean over the points q of the accepted share of [d_lo, d_hi] for a start at
    ref[e] + R(psi_ref) (p0b_q + d nb_q) (nb_q the unit normal of the relative velocity ub_q):
    inside [0, width] x [0, height] and outside every disc (others[e, m], radii[m])."""
    n, M, K = ref.shape[0], p0bx.shape[0], radii.shape[0]
    cut_a = np.empty(K)
    cut_b = np.empty(K)
    fixed = d_hi == d_lo
    for e in range(n):
        c = math.cos(math.radians(ref[e, 2]))
        sn = math.sin(math.radians(ref[e, 2]))
        total = 0.0
        for q in range(M):
            v_rel = math.hypot(ubx[q], uby[q])
            if v_rel < 1e-9:
                continue
            nbx, nby = -uby[q] / v_rel, ubx[q] / v_rel
            px = ref[e, 0] + c * p0bx[q] - sn * p0by[q]
            py = ref[e, 1] + sn * p0bx[q] + c * p0by[q]
            nx, ny = c * nbx - sn * nby, sn * nbx + c * nby
            lo, hi = d_lo, d_hi
            for p0, nn, top in ((px, nx, width), (py, ny, height)):
                if abs(nn) < 1e-12:
                    if not 0.0 <= p0 <= top:
                        hi = -math.inf
                else:
                    e1, e2 = -p0 / nn, (top - p0) / nn
                    lo = max(lo, min(e1, e2))
                    hi = min(hi, max(e1, e2))
            if hi < lo:
                continue
            k = 0
            for m in range(K):  # the disc of aircraft m: an interval of d
                dx, dy = px - others[e, m, 0], py - others[e, m, 1]
                b = nx * dx + ny * dy
                disc = b * b - (dx * dx + dy * dy - radii[m] * radii[m])
                if disc > 0.0:
                    root = math.sqrt(disc)
                    a1, a2 = max(-b - root, lo), min(-b + root, hi)
                    if fixed:
                        if -b - root < d_lo < -b + root:
                            hi = -math.inf
                    elif a2 > a1:
                        pos = k  # insertion sort by start
                        while pos > 0 and cut_a[pos - 1] > a1:
                            cut_a[pos] = cut_a[pos - 1]
                            cut_b[pos] = cut_b[pos - 1]
                            pos -= 1
                        cut_a[pos] = a1
                        cut_b[pos] = a2
                        k += 1
            if fixed:
                total += 1.0 if hi >= lo else 0.0
                continue
            length = hi - lo
            reach = lo
            for m in range(k):  # minus the union of the cuts
                length -= max(0.0, cut_b[m] - max(cut_a[m], reach))
                reach = max(reach, cut_b[m])
            total += length / (d_hi - d_lo)
        out[e] = total / M
