"""The ``mdp`` avoider: an ACAS Xu / HorizontalCAS-style logic flown from a solved cost table.

At each decision (every step, or every ``period``: :mod:`acas_marl.sim.avoiders.common`), for
every other active aircraft j within the table's range, the logic computes the
relative state (range, bearing and heading of j in this aircraft's frame) and interpolates the
table of that pair of aircraft (:mod:`acas_marl.sim.avoiders.mdp_table`: same speeds, limits
and NMAC radius) to get C_j(s, a), the expected cost after each advisory a. Several intruders
are combined by the **worst cost**: the cost of advisory a is ``k(p, a) + max_j C_j(s_j, a)``
with ``k(p, a)`` the alerting, reversal and strengthening cost after the previous advisory p;
the advisory is the cheapest (ties: the first of COC, weak left, weak right, strong left,
strong right). With no intruder in range the advisory is COC.

Under COC the aircraft flies to its goal (the heading loop of
:class:`acas_marl.sim.policies.FlyToGoal`); under an advisory it turns at the advisory's
fraction of ``a_lat_max``; the advisory holds until the next decision. The previous advisory
is the only memory: it is kept per encounter slot (the ``slot`` field of
:meth:`acas_marl.sim.core.Core.policy_input`) and starts at COC where ``t`` is 0, so the
logic is a deterministic function of the table, the state and the previous advisory, and
gives the same episodes one encounter at a time as in a batch.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from acas_marl.sim.avoiders.common import Avoider, grown, heading_action
from acas_marl.sim.avoiders.mdp_table import COC, MDPParams, MDPTable, get_table, interp_max
from acas_marl.sim.core import ACTIVE
from acas_marl.sim.scenario import AircraftSpec, Scenario


@njit(cache=True, error_model="numpy")
def mdp_kernel(
    x: np.ndarray,
    y: np.ndarray,
    psi_deg: np.ndarray,
    phi_deg: np.ndarray,
    t: np.ndarray,
    slot: np.ndarray,
    tx: np.ndarray,
    ty: np.ndarray,
    tpsi_deg: np.ndarray,
    tstatus: np.ndarray,
    own: int,
    v: float,
    a_max: float,
    tau: float,
    tables: np.ndarray,
    table_of: np.ndarray,
    r_grid: np.ndarray,
    k_switch: np.ndarray,
    fractions: np.ndarray,
    due: np.ndarray,
    prev: np.ndarray,
    out: np.ndarray,
    advisory: np.ndarray,
) -> None:
    """Advisories and actions of aircraft ``own`` in every row; ``prev[slot]`` is updated.

    Rows with ``due[b]`` decide (:func:`acas_marl.sim.avoiders.common.decisions`); in the
    others the slot's advisory holds. A row whose aircraft is not flying gets action 0 and
    advisory COC."""
    B, N = tx.shape
    n_a = k_switch.shape[0]
    worst = np.empty(n_a)
    r_max = r_grid[r_grid.shape[0] - 1]
    for b in range(B):
        if tstatus[b, own] != ACTIVE:
            out[b] = 0.0
            advisory[b] = COC
            continue
        s = slot[b]
        psi = math.radians(psi_deg[b])
        if not due[b]:  # between decisions: the advisory holds
            best = prev[s]
            advisory[b] = best
            if best == COC:
                out[b] = heading_action(psi, math.radians(phi_deg[b]), v, a_max, tau)
            else:
                out[b] = fractions[best]
            continue
        p = COC if t[b] == 0.0 else prev[s]
        c = math.cos(psi)
        sn = math.sin(psi)
        for a in range(n_a):
            worst[a] = 0.0
        for j in range(N):
            if j == own or tstatus[b, j] != ACTIVE:
                continue
            dx = tx[b, j] - x[b]
            dy = ty[b, j] - y[b]
            r = math.sqrt(dx * dx + dy * dy)
            if r >= r_max:
                continue
            th = math.atan2(-sn * dx + c * dy, c * dx + sn * dy)
            ps = math.radians(tpsi_deg[b, j]) - psi
            interp_max(tables[table_of[j]], r_grid, r, th, ps, worst)
        best = 0
        best_q = math.inf
        for a in range(n_a):
            q = k_switch[p, a] + worst[a]
            if q < best_q:
                best_q = q
                best = a
        prev[s] = best
        advisory[b] = best
        if best == COC:
            out[b] = heading_action(psi, math.radians(phi_deg[b]), v, a_max, tau)
        else:
            out[b] = fractions[best]


def pair_params(scenario: Scenario, own: int, other: int,
                overrides: Mapping[str, Any] | None = None) -> MDPParams:
    """The model of aircraft ``own`` against aircraft ``other`` of ``scenario``: their speeds,
    limits and NMAC radius, the other settings from ``overrides`` or the defaults."""
    a, b = scenario.aircraft[own], scenario.aircraft[other]
    return MDPParams(v_own=a.speed_fixed, v_int=b.speed_fixed, a_max_own=a.a_lat_max,
                     a_max_int=b.a_lat_max, r_nmac=a.r_collision + b.r_collision,
                     **dict(overrides or {}))


def scenario_params(scenario: Scenario,
                    overrides: Mapping[str, Any] | None = None) -> list[MDPParams]:
    """The distinct models any aircraft of ``scenario`` flying ``mdp`` needs."""
    out: dict[str, MDPParams] = {}
    n = len(scenario.aircraft)
    for i in range(n):
        for j in range(n):
            if i != j:
                p = pair_params(scenario, i, j, overrides)
                out.setdefault(p.key(), p)
    return list(out.values())


class MDP(Avoider):
    """ACAS Xu-style advisories from a solved MDP cost table (see the module docstring).

    Args:
        params: model settings other than the aircraft pair's speeds, limits and NMAC radius,
            which come from the scenario (a mapping of :class:`MDPParams` fields, e.g.
            ``{"c_reversal": 0.02}``); None: the defaults.
        cache: the folder of cached tables (default :func:`mdp_table.cache_dir`).
        build: solve and cache a missing table when bound (seconds to a minute); False:
            raise ``FileNotFoundError`` instead.
        progress: called with (sweep, residual) while a table is solved.
        tau: time constant of the heading loop under COC (s).
        period: decision period (s; :class:`acas_marl.sim.avoiders.common.Avoider`).

    After :meth:`bind`, ``tables`` holds the :class:`MDPTable` of each kind of intruder.
    """

    #: Each row's advisory depends on that row and its slot's previous advisory alone, and a
    #: finished row (no aircraft flying) costs the kernel almost nothing: the engine's last
    #: batch is passed whole, not copied (no slot is reused in it).
    whole_batch = True

    def __init__(
        self,
        params: Mapping[str, Any] | None = None,
        cache: str | Path | None = None,
        build: bool = True,
        progress: Callable[[int, float], None] | None = None,
        tau: float = 0.1,
        period: float | None = None,
    ) -> None:
        super().__init__(tau, period)
        self.overrides = dict(params or {})
        fixed = {"v_own", "v_int", "a_max_own", "a_max_int", "r_nmac"} & set(self.overrides)
        if fixed:
            raise ValueError(f"MDP: {sorted(fixed)} come from the scenario's aircraft")
        MDPParams(**self.overrides)  # check them now
        self.cache = None if cache is None else Path(cache)
        self.build = build
        self.progress = progress
        self._prev = np.zeros(0, dtype=np.int64)

    def bind(self, aircraft: AircraftSpec, scenario: Scenario) -> None:
        super().bind(aircraft, scenario)
        self._prev = np.zeros(0, dtype=np.int64)
        keys: dict[str, int] = {}
        tables: list[MDPTable] = []
        table_of = np.zeros(len(scenario.aircraft), dtype=np.int64)
        for j in range(len(scenario.aircraft)):
            if j == self.index:
                continue
            p = pair_params(scenario, self.index, j, self.overrides)
            if p.key() not in keys:
                keys[p.key()] = len(tables)
                tables.append(get_table(p, self.cache, self.build, self.progress))
            table_of[j] = keys[p.key()]
        if not tables:  # alone in the airspace: a table is never read
            tables.append(MDPTable(MDPParams(**self.overrides),
                                   np.zeros((2, 8, 8, 5), np.float32), 0, 0.0))
        grids = {t.params.r_grid for t in tables}
        shapes = {t.C.shape for t in tables}
        assert len(grids) == 1 and len(shapes) == 1, "one grid for every table"
        self.tables = tables
        self.table_of = table_of
        self._C = np.ascontiguousarray(np.stack([t.C for t in tables]))
        p0 = dataclasses.replace(tables[0].params)
        self._r_grid = np.asarray(p0.r_grid, dtype=np.float64)
        self._k = p0.switch_costs()
        self._fractions = np.asarray(p0.advisories, dtype=np.float64)

    def advise(self, info: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Actions (B,) and advisories (B,: 0 COC, 1 weak left, 2 weak right, 3 strong left,
        4 strong right); remembers them as the previous advisories of the rows' slots."""
        assert self.aircraft is not None, "MDP.act called before bind()"
        x, y, psi, phi = self.own(info)
        tx, ty, tpsi, tst = self.traffic(info)
        t = self.clock(info)
        B = x.shape[0]
        slot = self.slots(info, B)
        due = self.due(info, slot)
        out = np.empty(B)
        adv = np.empty(B, dtype=np.int64)
        mdp_kernel(x, y, psi, phi, t, slot, tx, ty, tpsi, tst, self.index,
                   self.aircraft.speed_fixed, self.aircraft.a_lat_max, self.tau_eff, self._C,
                   self.table_of, self._r_grid, self._k, self._fractions, due,
                   self._prev, out, adv)
        return out, adv

    def grow(self, n: int) -> None:
        super().grow(n)
        self._prev = grown(self._prev, n, COC)

    def act(self, obs: np.ndarray, info: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.advise(info)[0]
