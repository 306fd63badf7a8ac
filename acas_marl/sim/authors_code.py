"""The authors' code where it differs from the paper's equations: one switch per difference.

The paper's authors published their environment (Christos-14/gym-ACAS2D, a pygame game wrapped
as an old-API Gym env, in pixels at 5 px = 1 m). Where its code differs from the equations of
the paper, acas_marl follows the paper (docs/model.md#reading-the-paper); the switches of
:class:`AuthorsCode` make the core behave like the authors' code instead, each on its own, so
that an ablation can say which difference matters. ``scenarios/paper_authors_code.yaml`` turns
all of them on (with the authors' ±15 deg traffic headings), and
``tests/test_authors_code.py`` checks it against the authors' environment step by step.

Two further differences are not scenario settings: the traffic headings (a start
distribution, in the scenario's aircraft) and the timeout as a plain terminal step with no
bootstrap (a training setting, ``timeout: terminal``). Pixel units make no difference: every
reward term and observation feature is a ratio of lengths (docs/replication.md).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from acas_marl.sim.limits import Fail, check_flag


@dataclass(frozen=True)
class AuthorsCode:
    """Which of the authors' code's departures from the paper's equations the core makes.

    All ``False`` (the default) is the paper. Each switch names the authors' code
    (``gym_ACAS2D/envs/...``) that it reproduces.

    Attributes:
        turn_rate: the heading changes by a_lat / V *degrees* per step (``aircraft.py``,
            ``update_state``: ``psi_dot = a_lat / (V dt)`` added in degrees), not eq. 3's
            a_lat / V rad/s: at 4 g, 40 m/s and dt = 0.01 s, 98.1 deg/s instead of 56.2 deg/s.
        euler: semi-implicit Euler integration: the heading is updated first and the
            aircraft then moves V dt straight along the new heading (``update_state``), instead
            of the exact arc.
        end_of_step_tests: collision (d_sep < R_1 + R_2) and goal (d_goal < R_goal) tested at
            the end of the step only (``game.py``, ``detect_collisions``, ``check_goal``), not
            along the step's chord.
        timeout_first: the outcome tests in the order timeout, collision, goal (``is_done``),
            and the terminal reward computed apart from the outcome (``evaluate``): -1000 when
            the aircraft collides and +1000 when it is inside its goal circle, both added on the
            same step if both hold, also on the step that times out.
        step_counter: the clock counts observations, not steps (``observe`` increments it,
            ``evaluate`` reads it): after step k the observation's time is (k + 1) dt / T and
            the time discount d_t = 1 - (k + 1) dt / T, not clipped at 0 (-0.001 on the
            1000th step); the reset observation's time is dt / T.
        d_cpa_arctan: eq. 13 as printed, with arctan instead of arctan2
            (``kinematics.py``, ``distance_closest_approach``): d_cpa changes sign when the
            x component of the relative velocity is negative. Its magnitude, and so the reward
            (eq. 28 takes its 4th power), is unchanged; the observation's sign is not.
        v_closing_lookahead: v_closing evaluated one step ahead (``closing_speed``): each
            aircraft moved V dt along its heading plus (a_lat / V) dt degrees (a_lat of its
            last action), and eq. 15 applied to those positions and velocities. It decides the
            reward's phase (eq. 26) and is observed.
    """

    turn_rate: bool = False
    euler: bool = False
    end_of_step_tests: bool = False
    timeout_first: bool = False
    step_counter: bool = False
    d_cpa_arctan: bool = False
    v_closing_lookahead: bool = False

    @classmethod
    def all(cls) -> AuthorsCode:
        """Every switch on: the authors' code."""
        return cls(**{name: True for name in SWITCHES})

    @property
    def any(self) -> bool:
        return any(getattr(self, name) for name in SWITCHES)


#: The switches, in order (the keys of a scenario file's ``authors_code`` mapping).
SWITCHES: tuple[str, ...] = tuple(f.name for f in fields(AuthorsCode))


def check_authors_code(fail: Fail, value: Any) -> None:
    """``value`` is an :class:`AuthorsCode` of booleans; ``fail(path, message)`` otherwise."""
    if not isinstance(value, AuthorsCode):
        fail("authors_code", f"expected a mapping of {', '.join(SWITCHES)} to true or false")
    for name in SWITCHES:
        check_flag(fail, f"authors_code.{name}", getattr(value, name))


def as_dict(value: AuthorsCode) -> dict[str, bool]:
    """The switches as plain data (a scenario file's ``authors_code`` mapping)."""
    return {name: bool(getattr(value, name)) for name in SWITCHES}
