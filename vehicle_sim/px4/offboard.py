"""PX4's offboard setpoints: what its MAVLink receiver and position controller make of them. Pure.

PX4 (``mavlink_receiver.cpp`` handle_message_set_position_target_{local_ned,global_int},
``mc_pos_control/PositionControl.cpp``, main of 2026-03):
- SET_POSITION_TARGET_GLOBAL_INT: frames GLOBAL_INT (altitude AMSL) and GLOBAL_RELATIVE_ALT_INT
  (above home); GLOBAL_TERRAIN_ALT_INT needs a terrain estimate (none here: dropped silently);
  any other frame "SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame N". The position is
  used only if none of its three ignore bits is set, projected into the local frame; velocity and
  acceleration are NED as sent. FORCE with an acceleration: "... force not supported". Nothing
  to control (no position, velocity or acceleration): dropped without a word.
- With a position and a velocity, the position controller flies the velocity as a feed-forward
  plus MPC_XY_P (horizontal) / MPC_Z_P (vertical) times the position error
  (``_positionControl``): ``pos_gain_1_s`` of the decoded command. The acceleration feed-forward
  is decoded but this airframe's cascade shapes its own reference acceleration (not modelled).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import (
    ACC_BITS,
    FORCE_SET,
    IGNORE_YAW,
    IGNORE_YAW_RATE,
    POS_BITS,
    VEL_BITS,
    GuidedCommand,
    Yaw,
    YawMode,
)

M = mavlink2
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
Vec3 = tuple[float, float, float]
ToLocal = Callable[[float, float, float], Vec3]  # (lat deg, lon deg, alt m MSL) → local NED about home


def with_position_loop(cmd: GuidedCommand, params: ParamStore) -> GuidedCommand:
    """A position + velocity setpoint as PX4's position controller flies it (P around the velocity)."""
    if cmd.pos_ned_m is None or cmd.vel_ned_m_s is None:
        return cmd
    return GuidedCommand(cmd.pos_ned_m, cmd.vel_ned_m_s, cmd.acc_ned_m_s2, cmd.yaw,
                         (float(params["MPC_XY_P"]), float(params["MPC_Z_P"])))


def decode_global_int(frame: int, type_mask: int, lat_int: int, lon_int: int, alt_m: float, vel: Vec3, acc: Vec3,
                      yaw_rad: float, yaw_rate_rad_s: float, to_local: ToLocal,
                      home_alt_msl_m: float) -> GuidedCommand | str | None:
    """One SET_POSITION_TARGET_GLOBAL_INT: the command, PX4's complaint (a STATUSTEXT), or None
    (dropped without a word)."""
    if frame == M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT:
        return None   # no terrain estimate: PX4 returns before anything
    pos_used = not type_mask & POS_BITS
    if pos_used and frame not in GLOBAL_FRAMES:
        return f"SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame {frame}"
    pos: Vec3 | None = None
    if pos_used:
        alt_msl = alt_m if frame == M.MAV_FRAME_GLOBAL_INT else home_alt_msl_m + alt_m
        pos = to_local(lat_int / 1e7, lon_int / 1e7, alt_msl)
    vel_ned = None if type_mask & VEL_BITS else (float(vel[0]), float(vel[1]), float(vel[2]))
    acc_used = not type_mask & ACC_BITS
    if acc_used and type_mask & FORCE_SET:
        return "SET_POSITION_TARGET_GLOBAL_INT force not supported"
    if pos is None and vel_ned is None and not acc_used:
        return None
    if not all(math.isfinite(x) for x in (*(pos or ()), *(vel_ned or ()))):
        return None
    if not type_mask & IGNORE_YAW and math.isfinite(yaw_rad):
        yaw = Yaw(YawMode.ANGLE, yaw_rad)
    elif not type_mask & IGNORE_YAW_RATE and math.isfinite(yaw_rate_rad_s):
        yaw = Yaw(YawMode.RATE, yaw_rate_rad_s)
    else:
        yaw = Yaw(YawMode.DEFAULT)
    return GuidedCommand(pos, vel_ned, (float(acc[0]), float(acc[1]), float(acc[2])) if acc_used else (0.0, 0.0, 0.0),
                         yaw)
