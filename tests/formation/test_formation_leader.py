"""Leader tracking law: feed-forward, P feedback, wrap, saturation, and a kinematic track."""

from __future__ import annotations

import math

import pytest

from formation.leader import LeaderParams, leader_command
from formation.trajectory import SCurve, TrajectorySample

REF = TrajectorySample((10.0, 20.0, -15.0), (1.0, -0.5, 0.2), (0.0, 0.0, 0.0), 0.3, 0.05)


def test_on_the_reference_the_command_is_the_feed_forward() -> None:
    cmd = leader_command(REF, REF.pos_ned_m, REF.yaw_rad)
    assert cmd.vel_ned_m_s == pytest.approx(REF.vel_ned_m_s) and cmd.yaw_rate_rad_s == pytest.approx(0.05)
    assert not cmd.saturated


def test_feedback_points_back_to_the_reference() -> None:
    p = LeaderParams(kp_pos_1_s=0.5, kp_alt_1_s=1.0, kp_yaw_1_s=2.0)
    cmd = leader_command(REF, (9.0, 21.0, -14.0), 0.2, p)
    assert cmd.vel_ned_m_s == pytest.approx((1.5, -1.0, -0.8))  # −0.8: climb (NED down positive)
    assert cmd.yaw_rate_rad_s == pytest.approx(0.05 + 0.2)


def test_yaw_error_takes_the_short_way_round() -> None:
    ref = TrajectorySample((0, 0, 0), (0, 0, 0), (0, 0, 0), math.radians(179.0), 0.0)
    cmd = leader_command(ref, (0.0, 0.0, 0.0), math.radians(-179.0), LeaderParams(kp_yaw_1_s=1.0))
    assert cmd.yaw_rate_rad_s == pytest.approx(math.radians(-2.0))


def test_saturation_keeps_direction() -> None:
    p = LeaderParams(max_speed_m_s=2.0, max_vz_m_s=1.0, max_yaw_rate_rad_s=0.1)
    ref = TrajectorySample((0, 0, -10), (0, 0, 0), (0, 0, 0), 1.0, 0.0)
    cmd = leader_command(ref, (30.0, -40.0, 0.0), 0.0, p)
    vn, ve, vd = cmd.vel_ned_m_s
    assert cmd.saturated and math.hypot(vn, ve) == pytest.approx(2.0)
    assert (vn, ve) == pytest.approx((-1.2, 1.6))  # towards the reference from (30, −40)
    assert vd == -1.0 and cmd.yaw_rate_rad_s == 0.1
    assert cmd.vel_body_m_s(math.pi / 2) == pytest.approx((1.6, 1.2))


def test_kinematic_leader_tracks_the_s_curve_from_an_offset_start() -> None:
    traj, dt = SCurve(), 0.05
    pos, yaw = [3.0, -2.0, 0.0], 0.5
    worst = 0.0
    for k in range(int(260 / dt)):
        t = k * dt
        ref = traj.sample(t)
        cmd = leader_command(ref, tuple(pos), yaw)
        for i in range(3):
            pos[i] += cmd.vel_ned_m_s[i] * dt
        yaw += cmd.yaw_rate_rad_s * dt
        if t > 15.0:
            worst = max(worst, math.dist(pos, traj.sample(t + dt).pos_ned_m))
    assert worst < 0.05


@pytest.mark.parametrize("bad", [{"kp_pos_1_s": -1.0}, {"max_speed_m_s": 0.0}])
def test_params_validation(bad) -> None:
    with pytest.raises(ValueError):
        LeaderParams(**bad)
