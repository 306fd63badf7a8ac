"""The limits every scenario meets, however it is made, and the number checks behind them.

A scenario read from a file, built in Python, changed by overrides (``parallel_env(dt=...)``,
``gym.make(..., **kw)``, ``Scenario.with_overrides``) or by a hyperparameter file's
``env_kwargs`` is checked against these limits by
:func:`acas_marl.sim.scenario_limits.check_limits`, so the compiled core only ever sees
finite values whose products and sums stay finite, a step count that fits, and steps short
enough for its swept NMAC and goal tests. docs/scenarios.md#limits explains each one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NoReturn

import numpy as np

#: Standard gravity (m/s^2).
G0 = 9.80665

#: Airspeed V (m/s): at least 0.1 m/s (the turn rate is a_lat / V and the normalised
#: observation divides by V T_episode) and at most 1000 m/s (about Mach 3, faster than any
#: aircraft this model describes).
SPEED_MIN, SPEED_MAX = 0.1, 1000.0
#: Lateral-acceleration limit (m/s^2): positive and at most 100 g.
A_LAT_MAX = 100.0 * G0
#: Airspace sides (m): from 1 m (observations divide by the diagonal) to 1000 km; radii,
#: distances and D_devmax are at most LENGTH_MAX too.
AIRSPACE_MIN, LENGTH_MAX = 1.0, 1.0e6
#: Step dt (s): from 0.1 ms to 10 s, and short enough for the swept tests (:func:`max_dt`).
DT_MIN, DT_MAX = 1.0e-4, 10.0
#: Steps in an episode, t_episode / dt: a whole number, at most this many.
MAX_STEPS = 10**7
#: A full-rate turn over one step may bend the path at most this fraction of the aircraft's
#: smallest radius (collision or goal) away from the straight chord the NMAC and goal tests sweep.
SAGITTA_FRACTION = 0.25
#: Angles (deg) of start states and relative starts: at most ten turns either way.
ANGLE_MAX = 3600.0
#: Time to the closest point of approach of a relative start (s).
T_CPA_MAX = 1.0e6
#: Terminal rewards: |r| at most this, so returns over MAX_STEPS steps and team means stay finite.
REWARD_MAX = 1.0e9
#: Reward exponents (eqs. 27-30) and the D_safe factor (times r_collision).
EXPONENT_MAX, D_SAFE_FACTOR_MAX = 100.0, 1000.0
#: Aircraft in a scenario, intruders observed, and options of one start choice: the core's
#: arrays grow as aircraft^2 and the static separation check as (aircraft x options)^2.
MAX_AIRCRAFT, MAX_INTRUDERS, MAX_CHOICES = 32, 31, 16

#: ``fail(key_path, message)``: raises the error of whoever runs the checks.
Fail = Callable[[str, str], NoReturn]


def is_number(v: Any) -> bool:
    """A real number (int, float or a numpy scalar), not a bool."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(
        v, (bool, np.bool_)
    )


def is_int(v: Any) -> bool:
    """An integer (int or a numpy integer), not a bool."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def finite(v: Any) -> bool:
    """A finite number; an int too large for a float is not."""
    try:
        return math.isfinite(v)
    except (OverflowError, TypeError):
        return False


def show(v: Any) -> str:
    """A short text for a found value (a huge integer by its number of digits)."""
    if v is None:
        return "null"
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if is_int(v) and int(v).bit_length() > 200:  # over 60 digits
        return f"an integer of about {int(int(v).bit_length() * math.log10(2)) + 1} digits"
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def check_number(
    fail: Fail, path: str, v: Any, unit: str = "", low: float = -math.inf,
    high: float = math.inf, why: str = "", positive: bool = False,
) -> None:
    """``v`` is a finite number in ``[low, high]`` (and > 0 with ``positive``)."""
    u = f" ({unit})" if unit else ""
    if not is_number(v):
        fail(path, f"expected a number{u}, found {show(v)}")
    if not finite(v):
        fail(path, f"expected a finite number{u}, found {show(v)}")
    if positive and not v > 0:
        fail(path, f"expected a positive number{u}, found {show(v)}")
    unit_why = (f" {unit}" if unit else "") + (f" ({why})" if why else "")
    if v < low:
        fail(path, f"expected at least {low:g}{unit_why}, found {show(v)}")
    if v > high:
        fail(path, f"expected at most {high:g}{unit_why}, found {show(v)}")


def check_type(fail: Fail, path: str, v: Any, cls: type | tuple[type, ...], what: str) -> None:
    """``v`` is an instance of ``cls`` (``what`` names it in the message)."""
    if not isinstance(v, cls):
        fail(path, f"expected {what}, found {show(v)}")


def check_flag(fail: Fail, path: str, v: Any) -> None:
    """``v`` is true or false."""
    if not isinstance(v, (bool, np.bool_)):
        fail(path, f"expected true or false, found {show(v)}")


def max_dt(speed: float, a_lat_max: float, radius: float) -> float:
    """The longest step (s, at most ``DT_MAX``) in which a turn at ``a_lat_max`` bends the path
    of an aircraft flying at ``speed`` at most ``SAGITTA_FRACTION * radius`` from its chord.

    The core integrates turns exactly, but tests NMAC and goal along the straight chord of each
    step; the arc strays from it by the sagitta ``R (1 - cos(turn / 2))``, ``R = V^2 / a``
    (about ``a dt^2 / 8``). The paper's aircraft (4 g, 40 m/s, 9.6 m): 0.70 s.
    """
    turn_radius = speed * speed / a_lat_max
    u = SAGITTA_FRACTION * radius / turn_radius
    if u >= 2.0:
        return DT_MAX
    return min(DT_MAX, 2.0 * math.acos(1.0 - u) * speed / a_lat_max)


def check_steps(fail: Fail, dt: Any, t_episode: Any) -> None:
    """``dt`` and ``t_episode`` (s): a step within [DT_MIN, DT_MAX], at most ``t_episode``, and
    a whole number of at most ``MAX_STEPS`` steps in an episode (the core counts steps in an
    integer; a fraction would end episodes early or late)."""
    check_number(fail, "dt", dt, "s", DT_MIN, DT_MAX, "steps from 0.1 ms to 10 s", positive=True)
    check_number(fail, "t_episode", t_episode, "s", positive=True)
    if dt > t_episode:
        fail("dt", f"expected dt <= t_episode = {t_episode!r} s, found {dt!r}")
    steps = t_episode / dt
    if steps > MAX_STEPS:
        fail("t_episode", f"expected at most {MAX_STEPS} steps of dt = {dt!r} s (t_episode <= "
             f"{MAX_STEPS * dt:g} s), found {t_episode!r} s")
    if abs(steps - round(steps)) > 1e-6 * steps:
        fail("t_episode", f"expected a whole number of steps of dt = {dt!r} s, found "
             f"{t_episode!r} s = {steps:.6g} steps")


def check_reward(fail: Fail, r: Any) -> None:
    """The reward parameters (a ``RewardParams``): finite terminal rewards within
    ``REWARD_MAX``, exponents in [0, EXPONENT_MAX], D_safe factor and D_devmax positive."""
    for key in ("r_goal", "r_collision", "r_timeout"):
        check_number(fail, f"reward.{key}", getattr(r, key), "", -REWARD_MAX, REWARD_MAX)
    check_number(fail, "reward.d_safe_factor", r.d_safe_factor, "times r_collision",
                 high=D_SAFE_FACTOR_MAX, positive=True)
    for key in ("k_phi_goal", "k_d_cpa", "k_d_dev", "k_d_goal"):
        k = getattr(r, key)
        if not (is_number(k) and finite(k) and k >= 0):
            fail(f"reward.{key}", f"expected an exponent >= 0, found {show(k)}")
        check_number(fail, f"reward.{key}", k, "", high=EXPONENT_MAX)
    if r.d_devmax is not None:
        check_number(fail, "reward.d_devmax", r.d_devmax, "m, or null for d_goal(0) / 2",
                     high=LENGTH_MAX, positive=True)
    check_flag(fail, "reward.time_discount", r.time_discount)
