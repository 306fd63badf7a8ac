"""Kinematics and geometry against hand-computed cases (eqs. 1-15)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acas_marl.sim.core import COLLISION, O_D_SEP, Core
from acas_marl.sim.physics import (
    advance,
    goal_geometry,
    heading_error_deg,
    min_distance_in_step,
    power,
    relative_geometry,
    turn_rate,
    wrap_deg,
)
from acas_marl.sim.scenario import G0, AircraftSpec, Scenario, StartState

V = 40.0
A_MAX = 4.0 * G0


def _step(x, y, psi, psi_dot, dt, v=V):
    return advance(x, y, psi, math.cos(psi), math.sin(psi), v, psi_dot, dt)


def _vel(psi_deg, v=V):
    p = math.radians(psi_deg)
    return v * math.cos(p), v * math.sin(p)


def test_straight_flight_keeps_speed_and_heading():
    x, y, psi = 0.0, 0.0, math.radians(30.0)
    c, s = math.cos(psi), math.sin(psi)
    for _ in range(1000):
        x, y, psi, c, s = advance(x, y, psi, c, s, V, 0.0, 0.01)
    assert psi == pytest.approx(math.radians(30.0), abs=1e-15)
    assert math.hypot(x, y) == pytest.approx(V * 10.0, rel=1e-12)
    assert math.atan2(y, x) == pytest.approx(math.radians(30.0), abs=1e-12)


def test_four_g_turn_rate_and_circle():
    omega = turn_rate(A_MAX, V)
    assert math.degrees(omega) == pytest.approx(56.2, abs=0.05)  # 56.19 deg/s
    radius = V**2 / A_MAX
    assert radius == pytest.approx(40.8, abs=0.05)
    dt = 0.01
    x, y, psi = 0.0, 0.0, 0.0
    c, s = 1.0, 0.0
    n = round(2 * math.pi / (omega * dt))
    centre = (0.0, radius)  # a left turn from heading East curves North
    far = 0.0
    for _ in range(n):
        x, y, psi, c, s = advance(x, y, psi, c, s, V, omega, dt)
        far = max(far, abs(math.hypot(x - centre[0], y - centre[1]) - radius))
    assert far < 1e-9  # exact integration: every point lies on the circle
    # n steps of dt cover 2 pi up to the rounding of n: the circle closes
    leftover = 2 * math.pi - n * omega * dt
    assert math.hypot(x, y) == pytest.approx(abs(leftover) * radius, abs=1e-6)


def test_four_g_turn_through_the_core():
    """The env's action +1 is +4 g: the heading turns 56.2 deg/s, counter-clockwise."""
    import acas_marl

    env = acas_marl.parallel_env()
    _, infos = env.reset(seed=3)
    psi0 = infos["ownship"]["psi"]
    for k in range(100):
        _, _, _, _, infos = env.step({"ownship": np.ones(1), "traffic_0": np.zeros(1)})
        assert infos["ownship"]["outcome"] is None, f"the encounter ended at step {k + 1}"
    assert (infos["ownship"]["psi"] - psi0) % 360 == pytest.approx(56.19, abs=0.01)


def test_head_on():
    vxa, vya = _vel(0.0)
    vxt, vyt = _vel(180.0)
    d_sep, d_cpa, v_closing = relative_geometry(0.0, 0.0, vxa, vya, 100.0, 0.0, vxt, vyt)
    assert d_sep == pytest.approx(100.0)
    assert d_cpa == pytest.approx(0.0, abs=1e-9)
    assert v_closing == pytest.approx(-80.0)


def test_head_on_offset_sign():
    """Traffic 20 m north of an eastbound ownship passes on its left: d_cpa = +20."""
    vxa, vya = _vel(0.0)
    vxt, vyt = _vel(180.0)
    _, d_cpa, v_closing = relative_geometry(0.0, 0.0, vxa, vya, 100.0, 20.0, vxt, vyt)
    assert d_cpa == pytest.approx(20.0)
    assert v_closing < 0
    _, d_cpa_s, _ = relative_geometry(0.0, 0.0, vxa, vya, 100.0, -20.0, vxt, vyt)
    assert d_cpa_s == pytest.approx(-20.0)
    # seen from the traffic the miss distance is the same
    _, d_cpa_t, v_cl_t = relative_geometry(100.0, 20.0, vxt, vyt, 0.0, 0.0, vxa, vya)
    assert d_cpa_t == pytest.approx(20.0)
    assert v_cl_t == pytest.approx(v_closing)


def test_crossing_90_degrees():
    # ownship East from the origin, traffic North from (100, -100): both reach (100, 0) at 2.5 s
    vxa, vya = _vel(0.0)
    vxt, vyt = _vel(90.0)
    d_sep, d_cpa, v_closing = relative_geometry(0.0, 0.0, vxa, vya, 100.0, -100.0, vxt, vyt)
    assert d_sep == pytest.approx(math.hypot(100, 100))
    assert d_cpa == pytest.approx(0.0, abs=1e-9)
    assert v_closing == pytest.approx(-8000.0 / math.hypot(100, 100))
    # traffic 40 m later: relative motion (40, -40) from r = (100, -140); miss = |cross| / |V|
    _, d_cpa2, _ = relative_geometry(0.0, 0.0, vxa, vya, 100.0, -140.0, vxt, vyt)
    assert abs(d_cpa2) == pytest.approx(abs(40 * -140 - (-40) * 100) / math.hypot(40, 40))


def test_diverging():
    vxa, vya = _vel(0.0)
    vxt, vyt = _vel(180.0)
    _, _, v_closing = relative_geometry(0.0, 0.0, vxa, vya, -100.0, 0.0, vxt, vyt)
    assert v_closing == pytest.approx(80.0)


def test_no_relative_motion():
    vx, vy = _vel(45.0)
    d_sep, d_cpa, v_closing = relative_geometry(0.0, 0.0, vx, vy, 30.0, 40.0, vx, vy)
    assert (d_sep, d_cpa, v_closing) == pytest.approx((50.0, 50.0, 0.0))


def test_goal_geometry_and_d_dev_sign():
    start, goal = (9.6, 100.0), (291.2, 100.0)
    # North of the start-goal line: eq. 11 gives d_goal sin(phi_g) < 0
    d_goal, phi, d_dev = goal_geometry(100.0, 110.0, *start, *goal)
    assert d_goal == pytest.approx(math.hypot(191.2, 10.0))
    assert phi == pytest.approx(360.0 + math.degrees(math.atan2(-10.0, 191.2)))
    assert d_dev == pytest.approx(-10.0)
    assert d_dev == pytest.approx(d_goal * math.sin(math.radians(phi)))  # eq. 11 itself
    _, _, d_dev_s = goal_geometry(100.0, 90.0, *start, *goal)
    assert d_dev_s == pytest.approx(10.0)
    # a diagonal line: signed perpendicular distance, not eq. 11's literal form
    _, _, d_dev_d = goal_geometry(0.0, 10.0, 0.0, 0.0, 100.0, 100.0)
    assert d_dev_d == pytest.approx(-10.0 / math.sqrt(2.0))


@pytest.mark.parametrize("k", [4.0, 0.5, 1.0, 2.0, 1.7, 3.0])
def test_power_is_x_to_the_k(k):
    """The fast paths for the paper's exponents and the general case agree with ``x ** k``."""
    for x in (0.0, 0.3, 1.0, 2.5):
        assert power(x, k) == pytest.approx(x**k, rel=1e-12, abs=0.0)


@settings(deadline=None)
@given(angle=st.floats(-1e4, 1e4))
def test_wrap_deg_is_in_range_and_congruent(angle):
    w = wrap_deg(angle)
    assert 0.0 <= w < 360.0
    assert math.cos(math.radians(w - angle)) == pytest.approx(1.0, abs=1e-9)


def test_wrap_deg_edges():
    assert wrap_deg(-1e-20) == 0.0  # -1e-20 + 360 rounds to 360, which is 0
    assert wrap_deg(-90.0) == 270.0 and wrap_deg(360.0) == 0.0 and wrap_deg(-720.0) == 0.0
    assert wrap_deg(725.0) == pytest.approx(5.0)


def test_goal_geometry_with_goal_at_the_start():
    """No start-goal line: the deviation is 0, distance and bearing still defined."""
    d_goal, phi, d_dev = goal_geometry(13.0, 4.0, 10.0, 0.0, 10.0, 0.0)
    assert (d_goal, d_dev) == (pytest.approx(5.0), 0.0)
    assert phi == pytest.approx(math.degrees(math.atan2(-4.0, -3.0)) + 360.0)


def test_heading_error_wraps():
    assert heading_error_deg(359.0, 1.0) == pytest.approx(2.0)
    assert heading_error_deg(10.0, 190.0) == pytest.approx(180.0)
    assert heading_error_deg(720.0 + 5.0, 0.0) == pytest.approx(5.0)


def _two_aircraft(dt: float, gap: float) -> Scenario:
    a = AircraftSpec("a", "learn", StartState(50.0, 100.0, 0.0))
    b = AircraftSpec("b", "straight", StartState(50.0 + gap, 100.0, 180.0))
    return Scenario(name="pass", aircraft=(a, b), dt=dt, t_episode=10.0)


def test_pass_through_inside_one_large_step_is_a_collision():
    sc = _two_aircraft(dt=1.0, gap=50.0)
    core = Core(sc, 1)
    core.reset(np.array([[[50.0, 100.0, 0.0], [100.0, 100.0, 180.0]]]))
    core.step(np.zeros((1, 2)))
    # after the step they have swapped sides, 30 m apart: the end state alone misses it
    assert abs(core.S[0, 0, 0] - core.S[0, 1, 0]) == pytest.approx(30.0)
    assert core.O[0, 0, O_D_SEP] > 19.2
    assert list(core.status[0]) == [COLLISION, COLLISION]


def test_min_distance_in_step():
    assert min_distance_in_step(0, 0, 10, 0, 10, 1, 0, 1) == pytest.approx(1.0)
    assert min_distance_in_step(0, 0, 1, 0, 5, 0, 6, 0) == pytest.approx(5.0)


@settings(max_examples=200, deadline=None)
@given(
    psi0=st.floats(0.0, 2 * math.pi, exclude_max=True),
    actions=st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=50),
    dt=st.sampled_from([0.01, 0.05, 0.1, 0.5]),
)
def test_speed_constant_and_turn_rate_bounded(psi0, actions, dt):
    """Along any command sequence the aircraft covers V dt of arc per step (the chord is
    V dt sinc(half-angle)) and turns at most a_max / V per second."""
    x, y, psi = 0.0, 0.0, psi0
    c, s = math.cos(psi), math.sin(psi)
    for a in actions:
        a_clip = max(-1.0, min(1.0, a))
        omega = turn_rate(a_clip * A_MAX, V)
        x1, y1, psi1, c, s = advance(x, y, psi, c, s, V, omega, dt)
        dpsi = (psi1 - psi + math.pi) % (2 * math.pi) - math.pi
        assert abs(dpsi) <= A_MAX / V * dt + 1e-12
        half = 0.5 * abs(dpsi)
        arc = math.hypot(x1 - x, y1 - y) * (half / math.sin(half) if half > 1e-9 else 1.0)
        assert arc == pytest.approx(V * dt, rel=1e-9)
        assert c == pytest.approx(math.cos(psi1), abs=1e-12)
        assert s == pytest.approx(math.sin(psi1), abs=1e-12)
        x, y, psi = x1, y1, psi1


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), a=st.floats(-5.0, 5.0))
def test_env_turn_rate_bounded_and_speed_constant(seed, a):
    import acas_marl

    env = acas_marl.parallel_env()
    _, infos = env.reset(seed=seed)
    prev = infos["ownship"]
    for _ in range(20):
        _, _, _, _, infos = env.step({"ownship": np.array([a]), "traffic_0": np.zeros(1)})
        cur = infos["ownship"]
        dpsi = (cur["psi"] - prev["psi"] + 180.0) % 360.0 - 180.0
        assert abs(dpsi) <= math.degrees(A_MAX / V) * 0.01 + 1e-9
        chord = math.hypot(cur["x"] - prev["x"], cur["y"] - prev["y"])
        assert chord == pytest.approx(V * 0.01, rel=1e-4)
        prev = cur
