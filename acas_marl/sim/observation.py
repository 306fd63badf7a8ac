"""The observation vector of one aircraft: its features, their order, scaling and bounds.

Eq. 21 of the paper, normalised as its authors did, then ``K`` threat-ordered intruder triples::

    [t, psi, d_dev, d_goal, phi_goal, (d_sep, d_cpa, v_closing) x K]

With ``intruder_features: relative`` each intruder's triple is followed by where it is and
where it goes, in the aircraft's frame: ``sin_bearing, cos_bearing`` (its bearing from the
aircraft's nose, counter-clockwise), ``sin_rel_heading, cos_rel_heading`` (its heading minus
the aircraft's) and ``speed`` (divided by V_max when normalised). The paper's triple says how
close an intruder will pass and on which side, not from where it comes, which is enough for the
paper's one encounter family and not for an intruder from any direction.

With ``heading_encoding: sincos`` each angle is written as its sine and cosine instead of
``angle / 360``, which jumps from 1 to 0 at East, where the paper's ownship flies. With
``heading_encoding: ego`` the heading is left out and the goal is given by its bearing from the
aircraft's nose (sine and cosine, counter-clockwise): with ``intruder_features: relative`` no
feature then depends on the direction the aircraft flies in, so one policy shared by aircraft
flying North, East, South and West faces the same problem for each. Intruders are
ordered by threat (closing ones first, each group nearest first); missing intruders are padded
as far away, with a wide miss, diverging. :class:`ObservationLayout` is the one description the
core writes by and the environments, docs and plots read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acas_marl.sim.scenario import Scenario

#: Own features of the paper's encoding, in order (eq. 21).
PAPER_OWN: tuple[str, ...] = ("t", "psi", "d_dev", "d_goal", "phi_goal")
#: Own features with sin/cos angles, in order.
SINCOS_OWN: tuple[str, ...] = (
    "t", "sin_psi", "cos_psi", "d_dev", "d_goal", "sin_phi_goal", "cos_phi_goal",
)
#: Own features of the ego-centric encoding (``heading_encoding: ego``), in order: no heading,
#: and the goal's bearing from the aircraft's nose.
EGO_OWN: tuple[str, ...] = ("t", "d_dev", "d_goal", "sin_goal_bearing", "cos_goal_bearing")
#: Features of each observed intruder, in order.
INTRUDER: tuple[str, ...] = ("d_sep", "d_cpa", "v_closing")
#: Features of each observed intruder with ``intruder_features: relative``, in order.
INTRUDER_RELATIVE: tuple[str, ...] = (
    *INTRUDER, "sin_bearing", "cos_bearing", "sin_rel_heading", "cos_rel_heading", "speed",
)


@dataclass(frozen=True)
class Feature:
    """One entry of the observation vector.

    Attributes:
        name: feature name (``d_sep_0`` for the first intruder's separation).
        unit: unit of the raw value (``m``, ``s``, ``deg``, ``m/s``, ``1``).
        normaliser: what the raw value is divided by when the observation is normalised,
            as a formula of the scenario's symbols (``1`` for sines and cosines).
        low, high: bounds of the value as observed (normalised or raw).
    """

    name: str
    unit: str
    normaliser: str
    low: float
    high: float


@dataclass(frozen=True)
class ObservationLayout:
    """The observation of the aircraft of a scenario (same layout for every aircraft).

    Attributes:
        sincos: angles as sin/cos pairs (``heading_encoding: sincos``) or ``angle / 360``.
        ego: ``heading_encoding: ego``: no heading; the goal's bearing from the nose (sin,
            cos) in place of phi_goal.
        normalise: features divided by their normalisers (the authors' scaling).
        n_intruders: intruders observed ``K``.
        relative: each intruder's bearing, relative heading and speed follow its triple
            (``intruder_features: relative``).
    """

    sincos: bool
    normalise: bool
    n_intruders: int
    relative: bool = False
    ego: bool = False

    @classmethod
    def of(cls, scenario: Scenario) -> ObservationLayout:
        ob = scenario.observation
        return cls(ob.heading_encoding == "sincos", bool(ob.normalise), int(ob.n_intruders),
                   ob.intruder_features == "relative", ob.heading_encoding == "ego")

    @property
    def intruder_names(self) -> tuple[str, ...]:
        """Features of each intruder, in order."""
        return INTRUDER_RELATIVE if self.relative else INTRUDER

    @property
    def own_names(self) -> tuple[str, ...]:
        if self.ego:
            return EGO_OWN
        return SINCOS_OWN if self.sincos else PAPER_OWN

    @property
    def n_own(self) -> int:
        return len(self.own_names)

    @property
    def names(self) -> tuple[str, ...]:
        """Feature names, in order."""
        tail = [f"{f}_{m}" for m in range(self.n_intruders) for f in self.intruder_names]
        return (*self.own_names, *tail)

    @property
    def size(self) -> int:
        """Length of the vector: 5 (7 with sincos) + 3 K (8 K with relative intruders)."""
        return self.n_own + len(self.intruder_names) * self.n_intruders

    def features(self, scenario: Scenario, index: int) -> tuple[Feature, ...]:
        """Every feature of aircraft ``index`` with its unit, normaliser and bounds.

        The bounds follow from the physics: nobody can be farther than the airspace diagonal
        D plus both aircraft's flight over an episode, |d_dev| cannot exceed V T, and so on.
        They carry no margin (:meth:`bounds` adds one). The normalisers use the scenario's
        ``speed_scale`` and ``length_scale`` (V_max and D unless the observation fixes them),
        the bounds the physical extremes.
        """
        sc = scenario
        ac = sc.aircraft[index]
        T = sc.t_episode
        D = sc.length_scale
        v = ac.speed_max
        vmax_true = max(a.speed_max for a in sc.aircraft)
        d_sep_true = sc.airspace.diagonal + 2.0 * vmax_true * T
        d_sep_norm = D + 2.0 * sc.speed_scale * T
        d_goalmax = sc.airspace.diagonal + v * T if ac.goal is not None else 0.0
        v_true = v + vmax_true
        v_scale = ac.speed_min + sc.speed_scale
        n = self.normalise
        out: list[Feature] = [Feature("t", "s", "T_episode", 0.0, 1.0 if n else T)]

        def angle(name: str) -> None:
            if self.sincos:
                out.append(Feature(f"sin_{name}", "1", "1", -1.0, 1.0))
                out.append(Feature(f"cos_{name}", "1", "1", -1.0, 1.0))
            else:
                out.append(Feature(name, "deg", "360", 0.0, 1.0 if n else 360.0))

        if not self.ego:
            angle("psi")
        out.append(Feature("d_dev", "m", "V T_episode", -1.0 if n else -v * T, 1.0 if n else v * T))
        out.append(Feature("d_goal", "m", "d_goal(0) + V T_episode", 0.0, 1.0 if n else d_goalmax))
        if self.ego:
            out.append(Feature("sin_goal_bearing", "1", "1", -1.0, 1.0))
            out.append(Feature("cos_goal_bearing", "1", "1", -1.0, 1.0))
        else:
            angle("phi_goal")
        # the padding of a missing intruder is (1, 1, 1) normalised, (d_sep_norm, d_sep_norm,
        # V + V_max) raw, which a fixed scale can put beyond the physical extremes
        c = max(1.0, d_sep_true / D) if n else max(d_sep_true, d_sep_norm)
        s_hi = max(1.0, d_sep_true / d_sep_norm) if n else max(d_sep_true, d_sep_norm)
        v_hi = max(1.0, v_true / v_scale) if n else max(v_true, v + sc.speed_scale)
        for m in range(self.n_intruders):
            out.append(Feature(f"d_sep_{m}", "m", "D + 2 V_max T_episode", 0.0, s_hi))
            out.append(Feature(f"d_cpa_{m}", "m", "D", -c, c))
            out.append(Feature(f"v_closing_{m}", "m/s", "V + V_max", -v_hi, v_hi))
            if self.relative:
                for name in ("sin_bearing", "cos_bearing", "sin_rel_heading",
                             "cos_rel_heading"):
                    out.append(Feature(f"{name}_{m}", "1", "1", -1.0, 1.0))
                speed_hi = max(1.0, vmax_true / sc.speed_scale) if n else vmax_true
                out.append(Feature(f"speed_{m}", "m/s", "V_max", 0.0, speed_hi))
        return tuple(out)

    def bounds(self, scenario: Scenario, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) float32 arrays that every observation of aircraft ``index`` lies in,
        with a margin of 1 % of the range for floating-point rounding."""
        feats = self.features(scenario, index)
        low = np.array([f.low for f in feats], dtype=np.float64)
        high = np.array([f.high for f in feats], dtype=np.float64)
        margin = 0.01 * (high - low)
        return (low - margin).astype(np.float32), (high + margin).astype(np.float32)


def observation_size(scenario: Scenario) -> int:
    """Length of an aircraft's observation vector in ``scenario``."""
    return ObservationLayout.of(scenario).size


def observation_names(scenario: Scenario) -> tuple[str, ...]:
    """Feature names of the observation vector, in order."""
    return ObservationLayout.of(scenario).names


def observation_bounds(scenario: Scenario, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of aircraft ``index``'s observations (:meth:`ObservationLayout.bounds`)."""
    return ObservationLayout.of(scenario).bounds(scenario, index)
