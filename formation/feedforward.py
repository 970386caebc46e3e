"""The laws' acceleration: the time derivative of a velocity command along the current motion.

The follower law (``sliding_mode``) and the leader tracking (``leader``) are kinematic: they
output the velocity a vehicle should fly *now*, assuming it flies it at once. An autopilot whose
velocity loop is a plain PID (PX4's multicopter position controller in OFFBOARD with a velocity
setpoint: acceleration = MPC_XY_VEL_P_ACC · velocity error, a ~0.5 s lag) only flies a changing
command without lag if it is also told how fast the command changes: the acceleration
feed-forward of SET_POSITION_TARGET_*. That is computed here, without differencing noisy
positions: each law is evaluated a second time, ``FF_STEP_S`` later, with every input carried
forward by its own rate (positions by the measured velocities, yaws by the measured yaw rates,
the trajectory by its clock, the leader's velocity by the leader's commanded acceleration), and
the two commands are differenced. Pure.

Frames: NED (m, m/s, m/s²), yaw from north clockwise (rad, rad/s, rad/s²).
"""

from __future__ import annotations

import math

from formation.kinematics import Vec3, body_to_ned
from formation.leader import LeaderCommand, LeaderParams, leader_command
from formation.shapes import Offset
from formation.sliding_mode import (
    FollowerCommand,
    FollowerInput,
    LawState,
    LeaderInput,
    SlidingModeParams,
    follower_command,
)
from formation.trajectory import Trajectory

__all__ = ["FF_STEP_S", "LEASH_M", "MAX_ACC_XY_M_S2", "MAX_ACC_Z_M_S2", "fade", "follower_acceleration",
           "leader_acceleration", "leashed", "slot_position"]

FF_STEP_S = 0.005  # s: the differencing step (its error, K·a·h/2 for a law of gain K, ~1 % here; far above float noise)
# Bounds on the feed-forward (a switching law's sign() would otherwise give an impulse): PX4's
# MPC_ACC_HOR_MAX default (5 m/s²) and a vertical bound well above any trajectory's.
MAX_ACC_XY_M_S2 = 5.0
MAX_ACC_Z_M_S2 = 3.0
# A reference point holds a vehicle where it should be, it does not take it there: PX4 adds
# MPC_XY_P (0.95 1/s) × the distance to the law's velocity, so a slot 7 m away (the paper's form-up)
# would add 6.6 m/s beyond the law's speed limit, and a cascade whose velocity is rate-limited (the
# simulated airframe's jerk-limited shaping) falls into a limit cycle when that gain is added to
# the law's. So the point's pull fades out with the distance: in full within LEASH_M / 2, none
# beyond LEASH_M (the point is then the vehicle's own position: the law's velocity and
# acceleration alone), linear between; horizontal and vertical apart. In formation flight
# (errors of centimetres) it is always in full.
LEASH_M = 0.5


def slot_position(leader_pos_ned_m: Vec3, leader_yaw_rad: float, offset: Offset) -> Vec3:
    """Where the follower with ``offset`` (leader body frame: forward, right; dalt up) belongs, NED m."""
    n, e = body_to_ned(offset.dx_m, offset.dy_m, leader_yaw_rad)
    return (leader_pos_ned_m[0] + n, leader_pos_ned_m[1] + e, leader_pos_ned_m[2] - offset.dalt_m)


def leashed(target_ned_m: Vec3, vehicle_ned_m: Vec3, leash_m: float = LEASH_M) -> Vec3:
    """The reference point sent for ``target``: the vehicle's position plus ``fade`` × the offset
    (horizontal distance and vertical apart; see LEASH_M)."""
    dn, de, dd = (target_ned_m[0] - vehicle_ned_m[0], target_ned_m[1] - vehicle_ned_m[1],
                  target_ned_m[2] - vehicle_ned_m[2])
    wh = fade(math.sqrt(dn * dn + de * de), leash_m)
    wv = fade(abs(dd), leash_m)
    return (vehicle_ned_m[0] + wh * dn, vehicle_ned_m[1] + wh * de, vehicle_ned_m[2] + wv * dd)


def fade(distance_m: float, leash_m: float = LEASH_M) -> float:
    """1 within leash/2, 0 beyond the leash, linear between."""
    half = 0.5 * leash_m
    if distance_m <= half:
        return 1.0
    return max(0.0, (leash_m - distance_m) / half)


def _bounded(an: float, ae: float, ad: float) -> Vec3:
    a = math.sqrt(an * an + ae * ae)
    if a > MAX_ACC_XY_M_S2:
        an, ae = an * MAX_ACC_XY_M_S2 / a, ae * MAX_ACC_XY_M_S2 / a
    return (an, ae, max(-MAX_ACC_Z_M_S2, min(MAX_ACC_Z_M_S2, ad)))


def leader_acceleration(
    cmd: LeaderCommand,
    trajectory: Trajectory,
    t_traj_s: float,
    pos_ned_m: Vec3,
    vel_ned_m_s: Vec3,
    yaw_rad: float,
    yaw_rate_rad_s: float,
    params: LeaderParams,
) -> tuple[Vec3, float]:
    """d/dt of ``cmd`` (= leader_command(trajectory.sample(t_traj_s), pos_ned_m, yaw_rad, params)):
    its NED acceleration (bounded) and its yaw-rate rate (rad/s²)."""
    h = FF_STEP_S
    p = (pos_ned_m[0] + vel_ned_m_s[0] * h, pos_ned_m[1] + vel_ned_m_s[1] * h, pos_ned_m[2] + vel_ned_m_s[2] * h)
    later = leader_command(trajectory.sample(t_traj_s + h), p, yaw_rad + yaw_rate_rad_s * h, params)
    v0, v1 = cmd.vel_ned_m_s, later.vel_ned_m_s
    acc = _bounded((v1[0] - v0[0]) / h, (v1[1] - v0[1]) / h, (v1[2] - v0[2]) / h)
    return acc, (later.yaw_rate_rad_s - cmd.yaw_rate_rad_s) / h


def follower_acceleration(
    cmd: FollowerCommand,
    state_after: LawState,
    leader_pos_ned_m: Vec3,
    leader_vel_ned_m_s: Vec3,
    leader_acc_ned_m_s2: Vec3,
    leader_yaw_rad: float,
    leader_yaw_rate_rad_s: float,
    leader_yaw_acc_rad_s2: float,
    follower_pos_ned_m: Vec3,
    follower_vel_ned_m_s: Vec3,
    follower_yaw_rad: float,
    follower_yaw_rate_rad_s: float,
    offset: Offset,
    params: SlidingModeParams,
    now_s: float,
) -> Vec3:
    """NED acceleration (bounded) of the follower's command ``cmd`` (its body velocity turned to
    NED by the follower's yaw, as sent), from the law's state after ``cmd`` (``state_after``),
    the inputs ``cmd`` was computed from and their rates."""
    h = FF_STEP_S
    lp, lv, la = leader_pos_ned_m, leader_vel_ned_m_s, leader_acc_ned_m_s2
    hh = 0.5 * h * h
    leader = LeaderInput.from_ned(
        (lp[0] + lv[0] * h + la[0] * hh, lp[1] + lv[1] * h + la[1] * hh, lp[2] + lv[2] * h + la[2] * hh),
        (lv[0] + la[0] * h, lv[1] + la[1] * h, lv[2] + la[2] * h),
        leader_yaw_rad + leader_yaw_rate_rad_s * h + leader_yaw_acc_rad_s2 * hh,
        leader_yaw_rate_rad_s + leader_yaw_acc_rad_s2 * h,
    )
    fp, fv = follower_pos_ned_m, follower_vel_ned_m_s
    yaw_later = follower_yaw_rad + follower_yaw_rate_rad_s * h
    follower = FollowerInput((fp[0] + fv[0] * h, fp[1] + fv[1] * h, fp[2] + fv[2] * h), yaw_later)
    later, _ = follower_command(state_after, leader, follower, offset, params, now_s + h)
    n0, e0 = body_to_ned(cmd.vx_body_m_s, cmd.vy_body_m_s, follower_yaw_rad)
    n1, e1 = body_to_ned(later.vx_body_m_s, later.vy_body_m_s, yaw_later)
    return _bounded((n1 - n0) / h, (e1 - e0) / h, (later.vz_ned_m_s - cmd.vz_ned_m_s) / h)
