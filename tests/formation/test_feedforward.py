"""The laws' acceleration feed-forward (formation.feedforward) against analytic answers."""

from __future__ import annotations

import math

import pytest

from formation.feedforward import LEASH_M, follower_acceleration, leader_acceleration, leashed, slot_position
from formation.kinematics import body_to_ned
from formation.leader import LeaderParams, leader_command
from formation.shapes import Offset
from formation.sliding_mode import FollowerInput, LawState, LeaderInput, SlidingModeParams, follower_command
from formation.trajectory import Circle, Line


def test_a_leader_on_its_trajectory_is_fed_the_trajectorys_acceleration():
    params = LeaderParams()
    for traj, t in ((Line(speed_m_s=2.0), 5.0), (Circle(radius_m=10.0, speed_m_s=2.0), 3.0)):
        ref = traj.sample(t)
        cmd = leader_command(ref, ref.pos_ned_m, ref.yaw_rad, params)
        acc, yaw_acc = leader_acceleration(cmd, traj, t, ref.pos_ned_m, ref.vel_ned_m_s, ref.yaw_rad,
                                           ref.yaw_rate_rad_s, params)
        assert acc == pytest.approx(ref.acc_ned_m_s2, abs=0.02)   # line: 0; circle: v²/r = 0.4 m/s² inwards
        assert yaw_acc == pytest.approx(0.0, abs=1e-6)
    # Off its trajectory, at rest: the P term's rate, kp × the trajectory's velocity.
    line = Line(speed_m_s=2.0)
    ref = line.sample(5.0)
    off = (ref.pos_ned_m[0] - 1.0, ref.pos_ned_m[1], ref.pos_ned_m[2])
    cmd = leader_command(ref, off, ref.yaw_rad, params)
    acc, _ = leader_acceleration(cmd, line, 5.0, off, (0.0, 0.0, 0.0), ref.yaw_rad, 0.0, params)
    v = ref.vel_ned_m_s
    assert acc == pytest.approx((params.kp_pos_1_s * v[0], params.kp_pos_1_s * v[1], 0.0), abs=1e-6)


def test_a_follower_in_its_slot_of_a_turning_leader_is_fed_the_slots_acceleration():
    """The leader circles (v = 2 m/s, r = 10 m, ω = 0.2 rad/s); the follower sits in its slot
    moving with it: the law's command is the slot's velocity and its acceleration the slot's
    centripetal one, ω² × its distance from the centre, towards the centre."""
    traj = Circle(radius_m=10.0, speed_m_s=2.0)
    ref = traj.sample(4.0)
    offset = Offset(2.0, -3.0)
    w = ref.yaw_rate_rad_s
    lp, lv, yaw = ref.pos_ned_m, ref.vel_ned_m_s, ref.yaw_rad
    slot = slot_position(lp, yaw, offset)
    r = (slot[0] - lp[0], slot[1] - lp[1])
    slot_vel = (lv[0] - w * r[1], lv[1] + w * r[0], 0.0)   # v_L + ω × r
    params = SlidingModeParams()
    state = LawState((0.0, 0.0, 0.0), 0.0)
    cmd, after = follower_command(state, LeaderInput.from_ned(lp, lv, yaw, w), FollowerInput(slot, yaw), offset,
                                  params, 0.1)
    assert (*body_to_ned(cmd.vx_body_m_s, cmd.vy_body_m_s, yaw), 0.0) == pytest.approx(slot_vel, abs=1e-9)
    acc = follower_acceleration(cmd, after, lp, lv, ref.acc_ned_m_s2, yaw, w, 0.0, slot, slot_vel, yaw, w,
                                offset, params, 0.1)
    centre = traj.centre_ned_m
    dist = math.hypot(slot[0] - centre[0], slot[1] - centre[1])
    inward = ((centre[0] - slot[0]) / dist, (centre[1] - slot[1]) / dist)
    assert acc[:2] == pytest.approx((w * w * dist * inward[0], w * w * dist * inward[1]), abs=0.01)
    assert acc[2] == pytest.approx(0.0, abs=1e-9)


def test_a_reference_points_pull_fades_out_beyond_the_leash():
    """In full within LEASH_M / 2, none beyond LEASH_M (the vehicle's own position: velocity and
    acceleration alone), linear between; horizontal and vertical apart."""
    assert leashed((3.0, 4.0, -1.0), (0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    assert leashed((0.1, -0.2, 0.2), (0.05, -0.1, 0.1)) == pytest.approx((0.1, -0.2, 0.2))
    d = 0.75 * LEASH_M   # halfway through the fade
    assert leashed((d, 0.0, 0.0), (0.0, 0.0, 0.0)) == pytest.approx((0.5 * d, 0.0, 0.0))
    assert leashed((0.0, 0.0, -d), (0.0, 0.0, 0.0)) == pytest.approx((0.0, 0.0, -0.5 * d))


def test_reference_points_go_out_in_each_vehicles_own_frame():
    """The datum's correction, removed from what the law saw of a vehicle, is added back to its
    reference point (the frame its autopilot flies a position in); nothing else changes."""
    from formation.mission.control import in_vehicle_frames
    from formation.mission.effects import Setpoint, SetpointFrame

    sps = [Setpoint(1, SetpointFrame.NED, 1.0, 0.0, 0.0, 0.0, 0.0, (0.1, 0.0, 0.0), (10.0, 0.0, -5.0)),
           Setpoint(2, SetpointFrame.BODY, 1.0, 0.0, 0.0, 0.0, 0.3, (0.1, 0.0, 0.0), (5.0, 5.0, -5.0)),
           Setpoint(3, SetpointFrame.NED, 0.0, 0.0, 0.0, 0.0)]
    out = in_vehicle_frames(sps, {2: (0.2, -0.3, 0.5), 3: (1.0, 1.0, 1.0)})
    assert out[0] == sps[0] and out[2] == sps[2]
    assert out[1] == sps[1]._replace(pos_ned_m=pytest.approx((5.2, 4.7, -4.5)))
    assert in_vehicle_frames(sps, {}) is sps
