"""Hand-written baselines of the paper scenario's dynamics, for the benchmark's ratios.

* :class:`MinimalEnv`: the smallest reasonable parallel env of these dynamics, in plain Python
  and ``math``: dicts in, dicts out, two aircraft, no infos, no checks. It is the yardstick
  (planned at ~140,000 steps/s) for "how fast can a Python env of this be".
* :class:`NumpyBatch`: the same dynamics vectorised with plain numpy over arrays of encounters
  (planned at ~4,700,000 encounter-steps/s at 4,096 encounters).

Both do the work the core does each step for the paper scenario: exact-arc kinematics (eqs.
1-3), collision by the minimum separation within the step, goal, timeout, relative geometry
(eqs. 7-15), the reward (eqs. 23-30 as intended) and both aircraft's normalised observation
(eq. 21). Parameters are read from :func:`acas_marl.paper`; the physics is written out here
again on purpose, and :func:`check_against_core` confirms that it agrees with the core.
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np

import acas_marl

TWO_PI = 2.0 * math.pi


class _Params:
    def __init__(self) -> None:
        sc = acas_marl.paper()
        own, traffic = sc.aircraft
        assert own.goal is not None and traffic.goal is None
        self.v = own.speed
        self.v_t = traffic.speed
        self.a_max = own.a_lat_max
        self.a_max_t = traffic.a_lat_max
        self.r_sum = own.r_collision + traffic.r_collision
        self.gx, self.gy, self.r_goal = own.goal.x, own.goal.y, own.goal.radius
        self.d_safe = sc.reward.d_safe_factor * own.r_collision
        self.r = sc.reward
        self.dt = sc.dt
        self.T = sc.t_episode
        self.max_steps = sc.max_steps
        self.D = sc.airspace.diagonal
        self.vmax = max(own.speed, traffic.speed)
        self.d_sep_norm = self.D + 2.0 * self.vmax * self.T


class MinimalEnv:
    """The paper's two-aircraft airspace as a minimal dict-in, dict-out parallel env."""

    possible_agents = ("ownship", "traffic_0")

    def __init__(self) -> None:
        self.p = _Params()
        self.rng = random.Random()
        self.agents: list[str] = []

    def reset(
        self, seed: int | None = None, init: Any = None
    ) -> tuple[dict[str, list[float]], dict[str, dict[str, Any]]]:
        if seed is not None:
            self.rng.seed(seed)
        if init is None:
            u = self.rng.uniform
            own_psi = u(-3.0, 3.0)  # the goal lies due East of the ownship's start
            if self.rng.random() < 0.5:
                init = ((9.6, 100.0, own_psi), (310.4, 190.4, u(185.0, 245.0)))
            else:
                init = ((9.6, 100.0, own_psi), (310.4, 9.6, u(115.0, 175.0)))
        (x0, y0, p0), (x1, y1, p1) = init
        self.x = [float(x0), float(x1)]
        self.y = [float(y0), float(y1)]
        self.psi = [math.radians(p0) % TWO_PI, math.radians(p1) % TWO_PI]
        self.x_start, self.y_start = self.x[0], self.y[0]
        d0 = math.hypot(self.p.gx - self.x[0], self.p.gy - self.y[0])
        self.d_devmax = 0.5 * d0
        self.d_goalmax = d0 + self.p.v * self.p.T
        self.steps = 0
        self.agents = list(self.possible_agents)
        obs, _ = self._observe()
        return obs, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, Any], ...]:
        p = self.p
        dt = p.dt
        old_x = list(self.x)
        old_y = list(self.y)
        for i, (agent, v, a_max) in enumerate(
            (("ownship", p.v, p.a_max), ("traffic_0", p.v_t, p.a_max_t))
        ):
            a = min(1.0, max(-1.0, float(actions[agent][0])))
            half = 0.5 * a * a_max / v * dt
            sinc = 1.0 - half * half / 6.0 if abs(half) < 1e-9 else math.sin(half) / half
            chord = v * dt * sinc
            mid = self.psi[i] + half
            self.x[i] += chord * math.cos(mid)
            self.y[i] += chord * math.sin(mid)
            self.psi[i] = (self.psi[i] + 2.0 * half) % TWO_PI
        self.steps += 1
        # collision: minimum separation while both fly their chords
        rx0 = old_x[0] - old_x[1]
        ry0 = old_y[0] - old_y[1]
        drx = (self.x[0] - self.x[1]) - rx0
        dry = (self.y[0] - self.y[1]) - ry0
        dd = drx * drx + dry * dry
        s = min(1.0, max(0.0, -(rx0 * drx + ry0 * dry) / dd)) if dd > 0.0 else 0.0
        collision = math.hypot(rx0 + s * drx, ry0 + s * dry) < p.r_sum
        goal = not collision and math.hypot(self.x[0] - p.gx, self.y[0] - p.gy) < p.r_goal
        timeout = not (collision or goal) and self.steps >= p.max_steps
        obs, r_step = self._observe()
        d_t = max(0.0, 1.0 - self.steps * dt / p.T)
        r_term = p.r.r_goal if goal else (p.r.r_collision if collision else 0.0)
        rewards = {"ownship": d_t * r_step + r_term, "traffic_0": 0.0}
        done = collision or goal or timeout
        terms = {"ownship": collision or goal, "traffic_0": collision}
        truncs = {"ownship": timeout, "traffic_0": done and not collision}
        if done:
            self.agents = []
        return obs, rewards, terms, truncs, {"ownship": {}, "traffic_0": {}}

    def _observe(self) -> tuple[dict[str, list[float]], float]:
        p = self.p
        t = self.steps * p.dt
        x0, y0, psi0 = self.x[0], self.y[0], self.psi[0]
        x1, y1, psi1 = self.x[1], self.y[1], self.psi[1]
        rx = x1 - x0
        ry = y1 - y0
        d_sep = math.hypot(rx, ry)
        vx = p.v * math.cos(psi0) - p.v_t * math.cos(psi1)
        vy = p.v * math.sin(psi0) - p.v_t * math.sin(psi1)
        v_rel = math.hypot(vx, vy)
        d_cpa = (vx * ry - vy * rx) / v_rel if v_rel > 1e-12 else d_sep
        v_cl = -(vx * rx + vy * ry) / d_sep if d_sep > 0.0 else 0.0
        gx = p.gx - x0
        gy = p.gy - y0
        d_goal = math.hypot(gx, gy)
        phi_goal = math.degrees(math.atan2(gy, gx)) % 360.0
        lx = p.gx - self.x_start
        ly = p.gy - self.y_start
        d_dev = (lx * gy - ly * gx) / math.hypot(lx, ly)
        psi0_deg = math.degrees(psi0)
        err = abs(psi0_deg - phi_goal) % 360.0
        r_phi = (1.0 - min(err, 360.0 - err) / 180.0) ** p.r.k_phi_goal
        if v_cl <= 0.0:
            r_cpa = min(1.0, (abs(d_cpa) / p.d_safe) ** p.r.k_d_cpa)
            a = abs(d_dev)
            r_dev = (1.0 - a / self.d_devmax) ** p.r.k_d_dev if a <= self.d_devmax else 0.0
            r_step = r_phi * r_cpa * r_dev
        else:
            u = 1.0 - d_goal / self.d_goalmax
            r_step = r_phi * (min(1.0, u**p.r.k_d_goal) if u > 0.0 else 0.0)
        tail = [d_sep / p.d_sep_norm, d_cpa / p.D]
        obs = {
            "ownship": [
                t / p.T,
                psi0_deg / 360.0,
                d_dev / (p.v * p.T),
                d_goal / self.d_goalmax,
                phi_goal / 360.0,
                *tail,
                v_cl / (p.v + p.vmax),
            ],
            "traffic_0": [
                t / p.T,
                math.degrees(psi1) / 360.0,
                0.0,
                0.0,
                0.0,
                *tail,
                v_cl / (p.v_t + p.vmax),
            ],
        }
        return obs, r_step


class NumpyBatch:
    """The same dynamics as :class:`MinimalEnv`, vectorised with numpy over ``n`` encounters."""

    def __init__(self, n: int) -> None:
        self.p = _Params()
        self.n = n
        p = self.p
        self.v = np.array([p.v, p.v_t])
        self.a_max = np.array([p.a_max, p.a_max_t])
        self.obs = np.zeros((n, 2, 8), dtype=np.float32)
        self.reward = np.zeros(n)

    def reset(self, init: np.ndarray) -> None:
        """Start every encounter from ``init`` (n, 2, 3): x, y, psi (deg)."""
        p = self.p
        self.x = init[:, :, 0].copy()
        self.y = init[:, :, 1].copy()
        self.psi = np.radians(init[:, :, 2]) % TWO_PI
        self.x_start = self.x[:, 0].copy()
        self.y_start = self.y[:, 0].copy()
        d0 = np.hypot(p.gx - self.x_start, p.gy - self.y_start)
        self.d_devmax = 0.5 * d0
        self.d_goalmax = d0 + p.v * p.T
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.active = np.ones(self.n, dtype=bool)
        self.status = np.zeros(self.n, dtype=np.int64)

    def step(self, actions: np.ndarray) -> None:
        """Advance the active encounters; ``actions`` (n, 2) in [-1, 1]."""
        p = self.p
        dt = p.dt
        m = self.active
        mm = m[:, None]
        half = 0.5 * np.clip(actions, -1.0, 1.0) * self.a_max / self.v * dt
        small = np.abs(half) < 1e-9
        sinc = np.where(small, 1.0 - half * half / 6.0, np.sin(half) / np.where(small, 1.0, half))
        chord = self.v * dt * sinc
        mid = self.psi + half
        old_x, old_y = self.x, self.y
        self.x = np.where(mm, old_x + chord * np.cos(mid), old_x)
        self.y = np.where(mm, old_y + chord * np.sin(mid), old_y)
        psi = self.psi + 2.0 * half  # |2 half| < 2 pi: one wrap at most, cheaper than %
        psi = np.where(psi >= TWO_PI, psi - TWO_PI, np.where(psi < 0.0, psi + TWO_PI, psi))
        self.psi = np.where(mm, psi, self.psi)
        self.steps += m
        # collision: minimum separation within the step
        rx0 = old_x[:, 0] - old_x[:, 1]
        ry0 = old_y[:, 0] - old_y[:, 1]
        drx = (self.x[:, 0] - self.x[:, 1]) - rx0
        dry = (self.y[:, 0] - self.y[:, 1]) - ry0
        dd = drx * drx + dry * dry
        s = np.clip(-(rx0 * drx + ry0 * dry) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
        collision = m & (np.hypot(rx0 + s * drx, ry0 + s * dry) < p.r_sum)
        x0, y0 = self.x[:, 0], self.y[:, 0]
        gx = p.gx - x0
        gy = p.gy - y0
        d_goal = np.hypot(gx, gy)
        goal = m & ~collision & (d_goal < p.r_goal)
        timeout = m & ~collision & ~goal & (self.steps >= p.max_steps)
        # geometry (eqs. 7-15)
        c = np.cos(self.psi)
        sn = np.sin(self.psi)
        rx = self.x[:, 1] - x0
        ry = self.y[:, 1] - y0
        d_sep = np.hypot(rx, ry)
        vx = p.v * c[:, 0] - p.v_t * c[:, 1]
        vy = p.v * sn[:, 0] - p.v_t * sn[:, 1]
        v_rel = np.hypot(vx, vy)
        d_cpa = np.where(v_rel > 1e-12, (vx * ry - vy * rx) / np.maximum(v_rel, 1e-12), d_sep)
        v_cl = -(vx * rx + vy * ry) / np.maximum(d_sep, 1e-300)
        phi_goal = np.degrees(np.arctan2(gy, gx))
        phi_goal = np.where(phi_goal < 0.0, phi_goal + 360.0, phi_goal)
        lx = p.gx - self.x_start
        ly = p.gy - self.y_start
        d_dev = (lx * gy - ly * gx) / np.hypot(lx, ly)
        psi_deg = np.degrees(self.psi)
        err = np.abs(psi_deg[:, 0] - phi_goal)  # both in [0, 360)
        r_phi = (1.0 - np.minimum(err, 360.0 - err) / 180.0) ** p.r.k_phi_goal
        r_cpa = np.minimum(1.0, (np.abs(d_cpa) / p.d_safe) ** p.r.k_d_cpa)
        a = np.abs(d_dev)
        r_dev = np.where(
            a <= self.d_devmax, np.maximum(1.0 - a / self.d_devmax, 0.0) ** p.r.k_d_dev, 0.0
        )
        u = 1.0 - d_goal / self.d_goalmax
        r_goal = np.where(u > 0.0, np.minimum(1.0, np.maximum(u, 0.0) ** p.r.k_d_goal), 0.0)
        r_step = np.where(v_cl <= 0.0, r_phi * r_cpa * r_dev, r_phi * r_goal)
        d_t = np.maximum(0.0, 1.0 - self.steps * dt / p.T)
        r_term = np.where(goal, p.r.r_goal, np.where(collision, p.r.r_collision, 0.0))
        self.reward = np.where(m, d_t * r_step + r_term, self.reward)
        # observations (eq. 21), normalised
        obs = self.obs
        t = (self.steps * dt / p.T)[:, None]
        obs[:, :, 0] = np.where(mm, t, obs[:, :, 0])
        obs[:, :, 1] = np.where(mm, psi_deg / 360.0, obs[:, :, 1])
        obs[:, 0, 2] = np.where(m, d_dev / (p.v * p.T), obs[:, 0, 2])
        obs[:, 0, 3] = np.where(m, d_goal / self.d_goalmax, obs[:, 0, 3])
        obs[:, 0, 4] = np.where(m, phi_goal / 360.0, obs[:, 0, 4])
        obs[:, :, 5] = np.where(mm, (d_sep / p.d_sep_norm)[:, None], obs[:, :, 5])
        obs[:, :, 6] = np.where(mm, (d_cpa / p.D)[:, None], obs[:, :, 6])
        obs[:, :, 7] = np.where(mm, v_cl[:, None] / (self.v + p.vmax), obs[:, :, 7])
        self.status = np.where(goal, 1, np.where(collision, 2, np.where(timeout, 3, self.status)))
        self.active = m & ~(collision | goal | timeout)


def check_against_core(n: int = 64, steps: int = 700, seed: int = 0) -> float:
    """Fly ``n`` encounters straight through the core and both baselines; the largest
    difference of an observation or reward (raises if they disagree beyond rounding)."""
    from gymnasium.utils import seeding

    from acas_marl.sim.core import O_REWARD, Core

    sc = acas_marl.paper()
    init = np.stack([sc.sample_encounter(seeding.np_random(seed + k)[0]) for k in range(n)])
    core = Core(sc, n)
    core.reset(init)
    batch = NumpyBatch(n)
    batch.reset(init)
    envs = [MinimalEnv() for _ in range(n)]
    for k in range(n):
        envs[k].reset(init=init[k].tolist())
    zeros = np.zeros((n, 2))
    act = {"ownship": (0.0,), "traffic_0": (0.0,)}
    worst = 0.0
    for _ in range(steps):
        live = core.status[:, 0] == 0
        if not live.any():
            break
        core.step(zeros)
        batch.step(zeros)
        for k in np.flatnonzero(live).tolist():
            obs, rew, term, trunc, _ = envs[k].step(act)
            mine = np.array([obs["ownship"], obs["traffic_0"]])
            worst = max(worst, float(np.max(np.abs(mine - core.obs[k]))))
            worst = max(worst, abs(rew["ownship"] - core.O[k, 0, O_REWARD]))
            status = int(core.status[k, 0])
            if term["ownship"] != (status in (1, 2)) or trunc["ownship"] != (status == 3):
                raise AssertionError("minimal env and core disagree on episode ends")
        worst = max(worst, float(np.max(np.abs(batch.obs[live] - core.obs[live]))))
        worst = max(worst, float(np.max(np.abs(batch.reward[live] - core.O[live, 0, O_REWARD]))))
        if not np.array_equal(batch.status, core.status[:, 0]):
            raise AssertionError("numpy baseline and core disagree on episode outcomes")
    if worst > 1e-4:
        raise AssertionError(f"baselines disagree with the core by {worst:g}")
    return worst
