"""GUIDED (ModeGuided): the user takeoff, then SET_POSITION_TARGET_LOCAL_NED targets.

A position target is flown to and held (nose toward it when farther than 2 m, unless yaw is
given), at most at WPNAV_SPEED; with a velocity and a position gain as well (PX4's rule), the
velocity is flown plus the gain times the position error, re-read every control step. A velocity
target is flown as the reference velocity, at the speed asked: ArduCopter 4.7 limits it by no
parameter (measured on its SITL: WPNAV_SPEED 200, 6 m/s asked, 6.0 m/s flown), only the airframe
does (SIM_SPEED_MAX); an acceleration-only target is integrated over the control period into one.
A velocity or acceleration target older than GUID_TIMEOUT is replaced by zero velocity (hover,
stay in GUIDED). With no target: hold.

The takeoff climbs to its target height; when the reference has arrived (within 1 cm, at rest)
it ends and a position hold there becomes the target.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from vehicle_sim.autopilot import AutopilotState, Request, airframe_speed_max
from vehicle_sim.flight_modes.common import Inputs, Vec3, hold
from vehicle_sim.setpoint import GuidedCommand, Yaw, YawMode

YAW_FOLLOWS_VEL_FRACTION = 0.05   # WP_YAW_BEHAVIOR: nose along velocity above 5 % of max speed
YAW_TO_TARGET_MIN_M = 2.0         # a position target farther than this: nose toward it
TAKEOFF_DONE_M = 0.01
TAKEOFF_DONE_M_S = 0.05
HOLD_YAW = Yaw(YawMode.RATE, 0.0)
ZERO3: Vec3 = (0.0, 0.0, 0.0)


class GuidedState(NamedTuple):
    cmd: GuidedCommand | None = None        # the current target; None: hold
    cmd_t_s: float = 0.0                    # sim time it arrived
    accel_vel_ned_m_s: Vec3 = ZERO3         # acceleration-only targets: the integrated velocity
    # (velocity command, the Request it maps to): a velocity command and the gains give the
    # same Request every step, so it is built once (cleared when the gains change).
    cache: tuple[GuidedCommand, Request] | None = None


def on_setpoint(s: GuidedState, cmd: GuidedCommand, ref: AutopilotState, now_s: float) -> GuidedState:
    """A new target. Acceleration control starts from the current reference velocity."""
    accel_only = cmd.vel_ned_m_s is None and cmd.pos_ned_m is None
    accel_vel = s.accel_vel_ned_m_s
    if accel_only and (s.cmd is None or s.cmd.vel_ned_m_s is not None):
        accel_vel = (ref.ref_vn_m_s, ref.ref_ve_m_s, ref.ref_vd_m_s)
    return GuidedState(cmd, now_s, accel_vel, s.cache)


def takeoff(s: GuidedState, target_d_m: float, ref: AutopilotState,
            now_s: float) -> tuple[GuidedState, bool, Request]:
    """The takeoff climb: (new state, whether the takeoff has ended, request)."""
    done = abs(ref.ref_d_m - target_d_m) < TAKEOFF_DONE_M and abs(ref.ref_vd_m_s) < TAKEOFF_DONE_M_S
    if done:
        s = s._replace(cmd=GuidedCommand((ref.ref_n_m, ref.ref_e_m, target_d_m), None, ZERO3, HOLD_YAW),
                       cmd_t_s=now_s)
    return s, done, Request(vel_ne_m_s=(0.0, 0.0), pos_d_m=target_d_m)


def request(s: GuidedState, inp: Inputs, velocity_limited: bool = False) -> tuple[GuidedState, Request]:
    """``velocity_limited``: a velocity target is limited to the position controller's speed
    (WPNAV_SPEED; PX4's MPC_XY_VEL_MAX limits offboard velocity so); False, as ArduCopter: flown at
    the speed asked, up to the airframe's (SIM_SPEED_MAX)."""
    cmd = s.cmd
    if cmd is None:
        return s, hold()
    if cmd.pos_ned_m is None and inp.now_s - s.cmd_t_s > inp.p["GUID_TIMEOUT"]:
        # ArduCopter: zero the velocity/accel target and hold yaw; stay in GUIDED.
        return s._replace(cmd=None), hold()
    cache = s.cache
    if cache is not None and cmd is cache[0]:
        return s, cache[1]   # the same velocity command and gains give the same Request
    yaw_rad: float | None = None
    yaw_rate = 0.0
    if cmd.yaw.mode is YawMode.ANGLE:
        yaw_rad = cmd.yaw.value
    elif cmd.yaw.mode is YawMode.RATE:
        yaw_rate = cmd.yaw.value
    est = inp.est
    if cmd.pos_ned_m is not None and cmd.vel_ned_m_s is not None and cmd.pos_gain_1_s is not None:
        # PX4 PositionControl::_positionControl: velocity feed-forward + P on the position error.
        (n, e, d), (vn, ve, vd), (kxy, kz) = cmd.pos_ned_m, cmd.vel_ned_m_s, cmd.pos_gain_1_s
        return s, Request(vel_ne_m_s=(vn + kxy * (n - est.n_m), ve + kxy * (e - est.e_m)),
                          vel_d_m_s=vd + kz * (d - est.d_m), yaw_rad=yaw_rad, yaw_rate_rad_s=yaw_rate)
    if cmd.pos_ned_m is not None:
        n, e, d = cmd.pos_ned_m
        if cmd.yaw.mode is YawMode.DEFAULT:
            dn, de = n - est.n_m, e - est.e_m
            yaw_rad = math.atan2(de, dn) if math.hypot(dn, de) > YAW_TO_TARGET_MIN_M else None
        return s, Request(pos_ne_m=(n, e), pos_d_m=d, yaw_rad=yaw_rad, yaw_rate_rad_s=yaw_rate)
    if cmd.vel_ned_m_s is not None:
        vn, ve, vd = cmd.vel_ned_m_s
    else:  # acceleration only: the autopilot flies the integrated velocity
        a = cmd.acc_ned_m_s2
        v = s.accel_vel_ned_m_s
        dt = inp.dt_s  # this runs once per control step
        v = (v[0] + a[0] * dt, v[1] + a[1] * dt, v[2] + a[2] * dt)
        s = s._replace(accel_vel_ned_m_s=v)
        vn, ve, vd = v
    if cmd.yaw.mode is YawMode.DEFAULT and math.hypot(vn, ve) > YAW_FOLLOWS_VEL_FRACTION * inp.gains.speed_xy_m_s:
        yaw_rad = math.atan2(ve, vn)
    req = Request(vel_ne_m_s=(vn, ve), vel_d_m_s=vd, yaw_rad=yaw_rad, yaw_rate_rad_s=yaw_rate,
                  speed_xy_m_s=None if velocity_limited else airframe_speed_max(inp.p))
    if cmd.vel_ned_m_s is not None:  # a function of cmd and gains only: keep it
        s = s._replace(cache=(cmd, req))
    return s, req
