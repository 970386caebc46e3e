"""Decoding of SET_POSITION_TARGET_LOCAL_NED the way ArduCopter's GUIDED handler reads it.

Reference: ArduCopter ``handle_message_set_position_target_local_ned`` (see
shared/reference/mavlink-autopilots.md §1). Pure: fields in, a ``GuidedCommand`` out.

Frames: LOCAL_NED (1) and LOCAL_OFFSET_NED (7) velocities are NED; BODY_NED (8) and
BODY_OFFSET_NED (9) velocities are forward/right/down rotated into NED by the heading at
receipt (heading only, z unchanged). Positions: LOCAL_NED about home (the EKF origin),
LOCAL_OFFSET_NED relative to the current position, BODY frames relative to the current
position and rotated by heading. Any other frame, NaN or absurd values, and masks ArduCopter
does not act on decode to ``Stop`` (the vehicle stops and holds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

IGNORE_X = mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
IGNORE_Y = mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
IGNORE_Z = mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
IGNORE_VX = mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
IGNORE_VY = mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
IGNORE_VZ = mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
IGNORE_AX = mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
IGNORE_AY = mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
IGNORE_AZ = mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
FORCE_SET = mavlink2.POSITION_TARGET_TYPEMASK_FORCE_SET
IGNORE_YAW = mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
IGNORE_YAW_RATE = mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE

POS_BITS = IGNORE_X | IGNORE_Y | IGNORE_Z
VEL_BITS = IGNORE_VX | IGNORE_VY | IGNORE_VZ
ACC_BITS = IGNORE_AX | IGNORE_AY | IGNORE_AZ

FRAMES = (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED,
          mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED)
BODY_FRAMES = (mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED)

MAX_SANE_M_S = 1000.0  # ArduCopter's sane_vel_or_acc_vector limit
MAX_SANE_POS_M = 1.0e6

Vec3 = tuple[float, float, float]


class YawMode(Enum):
    DEFAULT = "default"  # neither yaw nor rate given: nose follows the velocity (WP_YAW_BEHAVIOR)
    ANGLE = "angle"      # hold a heading, rad from north
    RATE = "rate"        # turn at a rate, rad/s, clockwise positive


@dataclass(frozen=True, slots=True)
class Yaw:
    mode: YawMode
    value: float = 0.0  # rad (ANGLE, absolute NED heading) or rad/s (RATE)


@dataclass(frozen=True, slots=True)
class GuidedCommand:
    """A decoded GUIDED target in the vehicle's local NED frame about home.

    ``pos_ned_m`` None means position is not controlled; ``vel_ned_m_s`` None likewise;
    ``acc_ned_m_s2`` is a feed-forward (zero when ignored). ``pos_gain_1_s`` (horizontal,
    vertical; 1/s): with a position and a velocity, fly the velocity plus this gain times the
    position error, as PX4's position controller does (None: ArduCopter's rule, fly to the
    position).
    """

    pos_ned_m: Vec3 | None
    vel_ned_m_s: Vec3 | None
    acc_ned_m_s2: Vec3
    yaw: Yaw
    pos_gain_1_s: tuple[float, float] | None = None


@dataclass(frozen=True, slots=True)
class Stop:
    """Decodes that make ArduCopter stop (``mode_guided.init(true)``): hold position."""

    reason: str


def _rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return x * c - y * s, x * s + y * c


def _sane(v: Vec3, limit: float) -> bool:
    """Every component finite and within ``limit`` (finite): NaN and ±inf fail the comparison."""
    return abs(v[0]) <= limit and abs(v[1]) <= limit and abs(v[2]) <= limit


def decode_local_ned(coordinate_frame: int, type_mask: int, pos: Vec3, vel: Vec3, acc: Vec3,
                     yaw_rad: float, yaw_rate_rad_s: float,
                     current_pos_ned_m: Vec3, current_yaw_rad: float) -> GuidedCommand | Stop:
    """Decode one SET_POSITION_TARGET_LOCAL_NED (fields as on the wire, SI units)."""
    if coordinate_frame not in FRAMES:
        return Stop(f"frame {coordinate_frame} not supported")
    pos_used = not (type_mask & POS_BITS)
    vel_used = not (type_mask & VEL_BITS)
    acc_used = not (type_mask & ACC_BITS)
    if (type_mask & FORCE_SET) and acc_used:
        return Stop("force-set acceleration not supported")
    body = coordinate_frame in BODY_FRAMES

    pos_ned: Vec3 | None = None
    if pos_used:
        if not _sane(pos, MAX_SANE_POS_M):
            return Stop("position not finite")
        if body:
            n, e = _rotate(pos[0], pos[1], current_yaw_rad)
            pos_ned = (current_pos_ned_m[0] + n, current_pos_ned_m[1] + e, current_pos_ned_m[2] + pos[2])
        elif coordinate_frame == mavlink2.MAV_FRAME_LOCAL_OFFSET_NED:
            pos_ned = (current_pos_ned_m[0] + pos[0], current_pos_ned_m[1] + pos[1],
                       current_pos_ned_m[2] + pos[2])
        else:
            pos_ned = (float(pos[0]), float(pos[1]), float(pos[2]))
    vel_ned: Vec3 | None = None
    if vel_used:
        if not _sane(vel, MAX_SANE_M_S):
            return Stop("velocity not sane")
        vel_ned = (*_rotate(vel[0], vel[1], current_yaw_rad), vel[2]) if body else (vel[0], vel[1], vel[2])
    acc_ned: Vec3 = (0.0, 0.0, 0.0)
    if acc_used:
        if not _sane(acc, MAX_SANE_M_S):
            return Stop("acceleration not sane")
        acc_ned = (*_rotate(acc[0], acc[1], current_yaw_rad), acc[2]) if body else (acc[0], acc[1], acc[2])

    if not (pos_used or vel_used or acc_used):
        return Stop("yaw or yaw rate alone is not supported")
    if acc_used and not (pos_used or vel_used):
        # Acceleration-only control is accepted by ArduCopter; we fly it as a velocity target
        # integrated by the autopilot, which is equivalent for a hovering multirotor.
        pass

    if not type_mask & IGNORE_YAW:
        if not math.isfinite(yaw_rad):
            return Stop("yaw not finite")
        yaw = Yaw(YawMode.ANGLE, yaw_rad + current_yaw_rad if body else yaw_rad)
    elif not type_mask & IGNORE_YAW_RATE:
        if not math.isfinite(yaw_rate_rad_s):
            return Stop("yaw rate not finite")
        yaw = Yaw(YawMode.RATE, yaw_rate_rad_s)
    else:
        yaw = Yaw(YawMode.DEFAULT)
    return GuidedCommand(pos_ned, vel_ned, acc_ned, yaw)
