"""Trajectories: analytic derivatives, tangent yaw, the S-curve's shape and smooth start."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation.config import ConfigError, from_mapping
from formation.kinematics import wrap_pi
from formation.trajectory import (
    Circle,
    Hover,
    Line,
    SCurve,
    TrajectoryConfig,
    make_trajectory,
)

H = 1e-4  # central-difference step, s

finite = st.floats(-50.0, 50.0, allow_nan=False)


def _check_derivatives(traj, t: float, tol: float = 1e-5) -> None:
    a, b, m = traj.sample(t - H), traj.sample(t + H), traj.sample(t)
    for i in range(3):
        assert (b.pos_ned_m[i] - a.pos_ned_m[i]) / (2 * H) == pytest.approx(m.vel_ned_m_s[i], abs=tol)
        assert (b.vel_ned_m_s[i] - a.vel_ned_m_s[i]) / (2 * H) == pytest.approx(m.acc_ned_m_s2[i], abs=tol)
    assert wrap_pi(b.yaw_rad - a.yaw_rad) / (2 * H) == pytest.approx(m.yaw_rate_rad_s, abs=tol)
    speed = math.hypot(m.vel_ned_m_s[0], m.vel_ned_m_s[1])
    if speed > 1e-3:
        assert wrap_pi(m.yaw_rad - math.atan2(m.vel_ned_m_s[1], m.vel_ned_m_s[0])) == pytest.approx(0.0, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(t=st.floats(-10.0, 270.0), t0=st.floats(-20.0, 20.0))
def test_s_curve_derivatives_and_tangent_yaw(t: float, t0: float) -> None:
    _check_derivatives(SCurve(t0_s=t0), t)


@settings(max_examples=60, deadline=None)
@given(
    tau=st.floats(H * 2, 100.0),
    radius=st.floats(1.0, 50.0),
    speed=st.floats(-5.0, 5.0).filter(lambda v: abs(v) > 0.05),
    phase=st.floats(-4.0, 4.0),
    cx=finite,
    cy=finite,
)
def test_circle_derivatives_and_tangent_yaw(tau, radius, speed, phase, cx, cy) -> None:
    c = Circle(centre_ned_m=(cx, cy, -10.0), radius_m=radius, speed_m_s=speed, phase_rad=phase, t0_s=3.0)
    _check_derivatives(c, 3.0 + tau)
    s = c.sample(3.0 + tau)
    assert math.dist(s.pos_ned_m[:2], (cx, cy)) == pytest.approx(radius)
    assert math.hypot(*s.vel_ned_m_s[:2]) == pytest.approx(abs(speed))


@settings(max_examples=40, deadline=None)
@given(tau=st.floats(H * 2, 100.0), heading=st.floats(-4.0, 4.0), speed=st.floats(0.1, 10.0))
def test_line_derivatives_and_heading(tau, heading, speed) -> None:
    line = Line(start_ned_m=(1.0, 2.0, -5.0), heading_rad=heading, speed_m_s=speed, t0_s=-1.0)
    _check_derivatives(line, -1.0 + tau)
    s = line.sample(-1.0 + tau)
    assert math.dist(s.pos_ned_m[:2], (1.0, 2.0)) == pytest.approx(speed * tau)
    assert s.pos_ned_m[2] == -5.0


def test_before_t0_everything_holds_at_rest() -> None:
    for traj in (Line(t0_s=10.0), Circle(t0_s=10.0), SCurve(t0_s=10.0)):
        s = traj.sample(5.0)
        assert s.vel_ned_m_s == (0.0, 0.0, 0.0) and s.acc_ned_m_s2 == (0.0, 0.0, 0.0)
        assert s.yaw_rate_rad_s == 0.0
        assert s.pos_ned_m == traj.sample(10.0).pos_ned_m
    h = Hover(pos_ned_m=(1.0, 2.0, -3.0), yaw_rad=0.5)
    assert h.sample(123.0).pos_ned_m == (1.0, 2.0, -3.0) and h.sample(123.0).yaw_rad == 0.5


def _s_curve_track(traj: SCurve, dt: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, traj.duration_s + 10.0, dt)
    return t, np.array([traj.sample(x).pos_ned_m for x in t])


def test_s_curve_spans_the_papers_figures() -> None:
    traj = SCurve()
    _, p = _s_curve_track(traj)
    x, y, alt = p[:, 0], p[:, 1], -p[:, 2]
    # Figs 5–6: x ∈ [−10, 30], y ∈ [−50, 10], ~20–25 m up; it must fill much of that box.
    assert x.min() >= -10.0 and x.max() <= 30.0 and x.max() - x.min() > 20.0
    assert y.min() >= -50.0 and y.max() <= 10.0 and y.max() - y.min() > 40.0
    assert alt.max() == pytest.approx(20.0) and alt.min() == pytest.approx(0.0)
    assert traj.sample(0.0).pos_ned_m == (0.0, 0.0, 0.0)


def test_s_curve_is_an_s_climbs_first_and_ends_at_rest() -> None:
    traj = SCurve()
    t, p = _s_curve_track(traj)
    # Horizontal motion only after the climb.
    climbing = t <= traj.climb_s
    assert np.allclose(p[climbing, :2], 0.0)
    # An S turns one way, then the other: the turn rate changes sign exactly once.
    w = np.array([traj.sample(x).yaw_rate_rad_s for x in t])
    assert w.max() > 0.02 and w.min() < -0.02
    turning = np.sign(w[np.abs(w) > 1e-4])
    assert np.count_nonzero(np.diff(turning)) == 1
    end = traj.sample(traj.duration_s + 5.0)
    assert end.vel_ned_m_s == (0.0, 0.0, 0.0) and end.acc_ned_m_s2 == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("t_boundary", [0.0, 20.0, 40.0, 230.0, 250.0])
def test_s_curve_velocity_and_acceleration_continuous_at_phase_boundaries(t_boundary: float) -> None:
    traj = SCurve()
    a, b = traj.sample(t_boundary - 1e-7), traj.sample(t_boundary + 1e-7)
    for i in range(3):
        assert b.pos_ned_m[i] == pytest.approx(a.pos_ned_m[i], abs=1e-6)
        assert b.vel_ned_m_s[i] == pytest.approx(a.vel_ned_m_s[i], abs=1e-6)
        assert b.acc_ned_m_s2[i] == pytest.approx(a.acc_ned_m_s2[i], abs=1e-6)
    assert b.yaw_rate_rad_s == pytest.approx(a.yaw_rate_rad_s, abs=1e-6)


def test_s_curve_starts_from_rest_smoothly() -> None:
    traj = SCurve()
    s = traj.sample(traj.climb_s + 1e-3)  # start of horizontal motion
    assert math.hypot(*s.vel_ned_m_s[:2]) < 1e-4 and math.hypot(*s.acc_ned_m_s2[:2]) < 1e-2
    assert traj.sample(1e-3).vel_ned_m_s[2] == pytest.approx(0.0, abs=1e-4)


def test_make_trajectory_kinds_and_units() -> None:
    assert isinstance(make_trajectory(TrajectoryConfig(kind="hover", yaw_deg=90.0)), Hover)
    line = make_trajectory(TrajectoryConfig(kind="line", heading_deg=90.0, speed_m_s=2.0))
    assert isinstance(line, Line)
    assert line.sample(1.0).vel_ned_m_s == pytest.approx((0.0, 2.0, 0.0))  # 90° = east
    circ = make_trajectory(TrajectoryConfig(kind="circle", radius_m=5.0, t0_s=2.0))
    assert isinstance(circ, Circle) and circ.t0_s == 2.0
    s = make_trajectory(TrajectoryConfig())
    assert isinstance(s, SCurve) and s.heading_rad == pytest.approx(math.radians(-67.5))


def test_trajectory_config_is_strict() -> None:
    with pytest.raises(ValueError, match="radius_m is not a parameter of kind 'line'"):
        TrajectoryConfig(kind="line", radius_m=3.0)
    with pytest.raises(ConfigError, match=r"x\.toml: trajectory: radius_m must be > 0"):
        from_mapping(TrajectoryConfig, {"kind": "circle", "radius_m": -1}, source="x.toml", prefix="trajectory")
    with pytest.raises(ConfigError, match=r"trajectory\.kind: expected one of"):
        from_mapping(TrajectoryConfig, {"kind": "spiral"}, source="x.toml", prefix="trajectory")
    with pytest.raises(ValueError, match="ramp_s"):
        SCurve(duration_s=50.0)
    with pytest.raises(ValueError, match="speed_m_s"):
        Line(speed_m_s=-1.0)
