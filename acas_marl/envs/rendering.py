"""Drawing the airspace with matplotlib (imported only when something is rendered)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acas_marl.sim.core import ACTIVE, COLLISION, GOAL, S_PSI, S_X, S_Y, Core
from acas_marl.sim.outcome import Outcome
from acas_marl.sim.scenario import Scenario

_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown")


class Renderer:
    """Draws one encounter: airspace, goals, aircraft with their collision circles, trails, clock.

    ``rgb_array`` renders off-screen (Agg) and needs no display; ``human`` opens a window.
    """

    def __init__(self, scenario: Scenario, mode: str, width_px: int = 640) -> None:
        import matplotlib
        from matplotlib.figure import Figure

        self.scenario = scenario
        self.mode = mode
        a = scenario.airspace
        margin = 0.08 * max(a.width, a.height)
        self.xlim = (-margin, a.width + margin)
        self.ylim = (-margin, a.height + margin)
        aspect = (self.ylim[1] - self.ylim[0]) / (self.xlim[1] - self.xlim[0])
        dpi = 100
        size = (width_px / dpi, width_px * aspect / dpi)
        self._plt: Any = None
        if mode == "human":
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=size, dpi=dpi)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            self.fig = Figure(figsize=size, dpi=dpi)
            FigureCanvasAgg(self.fig)
        del matplotlib
        self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))

    def draw(self, core: Core, trails: list[list[tuple[float, float]]], names: list[str]) -> Any:
        from matplotlib.patches import Circle, Rectangle

        ax = self.ax
        ax.clear()
        ax.set_xlim(*self.xlim)
        ax.set_ylim(*self.ylim)
        ax.set_aspect("equal")
        ax.set_axis_off()
        a = self.scenario.airspace
        ax.add_patch(Rectangle((0, 0), a.width, a.height, fill=False, lw=1.0, ec="0.4"))
        S = core.S[0]
        status = core.status[0]
        for i, ac in enumerate(self.scenario.aircraft):
            colour = _COLOURS[i % len(_COLOURS)]
            if ac.goal is not None:
                ax.add_patch(
                    Circle((ac.goal.x, ac.goal.y), ac.goal.radius, fill=False, ls="--", ec=colour)
                )
                ax.plot([ac.goal.x], [ac.goal.y], marker="x", color=colour)
            if trails and i < len(trails) and len(trails[i]) > 1:
                tr = np.asarray(trails[i])
                ax.plot(tr[:, 0], tr[:, 1], color=colour, lw=1.0, alpha=0.7)
            x, y, psi = S[i, S_X], S[i, S_Y], S[i, S_PSI]
            st = int(status[i])
            face = {COLLISION: "red", GOAL: "limegreen"}.get(st, "none")
            ax.add_patch(Circle((x, y), ac.r_collision, fc=face, ec=colour, alpha=0.8, lw=1.5))
            length = 2.0 * ac.r_collision
            ax.arrow(
                x,
                y,
                length * math.cos(psi),
                length * math.sin(psi),
                width=0.6,
                head_width=4.0,
                color=colour,
                length_includes_head=True,
            )
            label = names[i] + ("" if st == ACTIVE else f" ({Outcome(st).label})")
            ax.text(x + ac.r_collision, y + ac.r_collision, label, fontsize=8, color=colour)
        t = float(core.steps[0]) * self.scenario.dt
        ax.text(
            self.xlim[0] + 4,
            self.ylim[1] - 4,
            f"t = {t:5.2f} s",
            fontsize=10,
            va="top",
            family="monospace",
        )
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


