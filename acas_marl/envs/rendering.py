"""Drawing the airspace with matplotlib (imported only when something is rendered)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acas_marl.sim.core import ACTIVE, COLLISION, GOAL, S_PSI, S_X, S_Y, TIMEOUT, Core
from acas_marl.sim.outcome import Outcome
from acas_marl.sim.scenario import Scenario

_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown")


class Renderer:
    """Draws one encounter: airspace, goals, aircraft with their trails, heading arrows, the NMAC
    ring (radius R_i + R_j: no other aircraft's centre may enter it) and the D_safe ring of
    every aircraft with a goal, a legend with each aircraft's outcome, and the clock.

    ``rgb_array`` renders off-screen (Agg) and needs no display; ``human`` opens a window.

    Args:
        scenario: the scenario drawn.
        mode: ``"rgb_array"`` or ``"human"``.
        width_px: frame width in pixels.
        title: first title line (e.g. scenario, policy and seed); the clock is the second.
    """

    def __init__(
        self, scenario: Scenario, mode: str, width_px: int = 640, title: str | None = None
    ) -> None:
        import matplotlib
        from matplotlib.figure import Figure

        self.scenario = scenario
        self.mode = mode
        self.title = title if title is not None else f"scenario {scenario.name!r}"
        a = scenario.airspace
        margin = 0.06 * max(a.width, a.height)
        self.xlim = (-margin, a.width + margin)
        self.ylim = (-margin, a.height + margin)
        aspect = (self.ylim[1] - self.ylim[0]) / (self.xlim[1] - self.xlim[0])
        dpi = 100
        # room around the map: axes labels left and below, title above, legend on the right
        w_in = width_px / dpi
        map_w = 0.62 * w_in
        h_in = map_w * aspect + 1.15
        self._plt: Any = None
        if mode == "human":
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=(w_in, h_in), dpi=dpi)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            self.fig = Figure(figsize=(w_in, h_in), dpi=dpi)
            FigureCanvasAgg(self.fig)
        del matplotlib
        left, bottom = 0.6 / w_in, 0.45 / h_in
        self.ax = self.fig.add_axes((left, bottom, map_w / w_in, map_w * aspect / h_in))
        n = len(scenario.aircraft)
        # the NMAC distance of aircraft i: its radius plus the largest other one
        self._r_nmac = [
            ac.r_collision + max((o.r_collision for j, o in enumerate(scenario.aircraft) if j != i),
                                 default=0.0)
            for i, ac in enumerate(scenario.aircraft)
        ]
        self._d_safe = [scenario.reward.d_safe_factor * ac.r_collision for ac in scenario.aircraft]
        self._n = n

    def _label(self, i: int, status: int) -> str:
        ac = self.scenario.aircraft[i]
        name = ac.name
        if status == ACTIVE or status < 0:
            return name
        if status == TIMEOUT and ac.goal is None:
            # an aircraft without a goal stops when no aircraft with a goal flies any more
            return f"{name} (done)"
        return f"{name} ({Outcome(status).label})"

    def draw(self, core: Core, trails: list[list[tuple[float, float]]], names: list[str]) -> Any:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Circle, Rectangle

        ax = self.ax
        ax.clear()
        ax.set_xlim(*self.xlim)
        ax.set_ylim(*self.ylim)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, East)", fontsize=8)
        ax.set_ylabel("y (m, North)", fontsize=8)
        ax.tick_params(labelsize=7)
        a = self.scenario.airspace
        ax.add_patch(Rectangle((0, 0), a.width, a.height, fill=False, lw=1.0, ec="0.4"))
        S = core.S[0]
        status = core.status[0]
        handles: list[Any] = []
        for i, ac in enumerate(self.scenario.aircraft):
            colour = _COLOURS[i % len(_COLOURS)]
            st = int(status[i])
            if ac.goal is not None:
                ax.add_patch(
                    Circle((ac.goal.x, ac.goal.y), ac.goal.radius, fill=False, ls="--", ec=colour)
                )
                ax.plot([ac.goal.x], [ac.goal.y], marker="x", color=colour, ms=5)
            if trails and i < len(trails) and len(trails[i]) > 1:
                tr = np.asarray(trails[i])
                ax.plot(tr[:, 0], tr[:, 1], color=colour, lw=1.0, alpha=0.7)
            x, y, psi = S[i, S_X], S[i, S_Y], S[i, S_PSI]
            face = {COLLISION: "red", GOAL: "limegreen"}.get(st, colour)
            ax.add_patch(Circle((x, y), ac.r_collision, fc=face, ec=colour, alpha=0.5, lw=1.0))
            if ac.goal is not None and self._n > 1:
                ax.add_patch(Circle((x, y), self._r_nmac[i], fill=False, ec="red", lw=0.8))
                ax.add_patch(Circle((x, y), self._d_safe[i], fill=False, ec="orange", lw=0.8,
                                    ls=":"))
            length = 2.0 * ac.r_collision
            ax.arrow(x, y, length * math.cos(psi), length * math.sin(psi), width=0.6,
                     head_width=4.0, color=colour, length_includes_head=True)
            handles.append(Line2D([], [], color=colour, lw=2, label=self._label(i, st)))
        handles += [
            Line2D([], [], color="0.3", ls="--", label="goal circle"),
            Line2D([], [], color="red", lw=0.8, label="NMAC ring (R_i + R_j)"),
            Line2D([], [], color="orange", lw=0.8, ls=":", label="D_safe ring"),
        ]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7,
                  frameon=False, borderaxespad=0.0)
        t = float(core.steps[0]) * self.scenario.dt
        ax.set_title(f"{self.title}\nt = {t:5.2f} s", fontsize=8, loc="left")
        if self.mode == "human":
            assert self._plt is not None
            self._plt.pause(1.0 / 60.0)
            return None
        self.fig.canvas.draw()
        buf = np.asarray(self.fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
        return np.ascontiguousarray(buf[:, :, :3])

    def close(self) -> None:
        if self._plt is not None:
            self._plt.close(self.fig)
