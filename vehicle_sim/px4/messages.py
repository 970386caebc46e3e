"""Telemetry snapshot → MAVLink messages as PX4's mavlink module fills them. Pure.

Same builder signature as :mod:`vehicle_sim.messages` (``(Telemetry, Context) -> message | None``);
``Telemetry.mode`` is the PX4 custom_mode of the nav state (:class:`vehicle_sim.px4.vehicle.Px4Vehicle`).
What differs from ArduCopter (PX4's ``src/modules/mavlink/streams/*.hpp``):
- HEARTBEAT: autopilot MAV_AUTOPILOT_PX4, base_mode from the control mode, system_status
  UNINIT / STANDBY / ACTIVE / CRITICAL (never BOOT);
- SYS_STATUS: MAV_SYS_STATUS_PREARM_CHECK only in ``_health`` (set when the current nav state can
  arm); a component is enabled when present or unhealthy; the bits as measured on PX4 SITL;
- no EKF_STATUS_REPORT: ESTIMATOR_STATUS (solution flags) instead; ALTITUDE; GLOBAL_POSITION_INT and
  LOCAL_POSITION_NED only with a valid position; HOME_POSITION once home is set;
- AUTOPILOT_VERSION with PX4's capabilities (bytewise parameter encoding);
- STATUSTEXT with an id per text and chunks of 50 (``STATUSTEXT.hpp``).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire import px4mode
from vehicle_sim import messages as ap
from vehicle_sim.messages import Builder, Context, Message
from vehicle_sim.px4.modes import Nav, base_mode, requested_nav
from vehicle_sim.telemetry import Telemetry

M = mavlink2
S = mavlink2

# SYS_STATUS as measured on PX4 SITL (SIH): before the GPS fix present 0x300400f, enabled 0x301400f,
# health 0x320883f; with a position present 0x300402f, enabled 0x301402f, health 0x320c83f (+ the
# pre-arm bit 0x10000000 when the nav state can arm). RC_RECEIVER is enabled (required) but neither
# present nor healthy: there is no RC.
PRESENT = 0x300400F
PRESENT_WITH_POSITION = PRESENT | S.MAV_SYS_STATUS_SENSOR_GPS
ENABLED_EXTRA = S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
HEALTH = 0x320883F
HEALTH_WITH_POSITION = HEALTH | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL

CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
# px4_firmware_version(): major<<24 | minor<<16 | patch<<8 | type; the fork built here reports v0.0.0.
FLIGHT_SW_VERSION = (1 << 24) | (17 << 16) | (0 << 8) | M.FIRMWARE_VERSION_TYPE_DEV
# ESTIMATOR_STATUS solution flags of a converged EKF2 (attitude, velocities, positions, predictions).
ESTIMATOR_OK = (M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_VELOCITY_VERT
                | M.ESTIMATOR_POS_HORIZ_REL | M.ESTIMATOR_POS_HORIZ_ABS | M.ESTIMATOR_POS_VERT_ABS
                | M.ESTIMATOR_PRED_POS_HORIZ_REL | M.ESTIMATOR_PRED_POS_HORIZ_ABS)
ESTIMATOR_ATTITUDE_ONLY = M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_VERT | M.ESTIMATOR_POS_VERT_ABS


def nav_of(t: Telemetry) -> Nav:
    return requested_nav(*px4mode.main_sub(t.mode))


def heartbeat(t: Telemetry, ctx: Context) -> Message:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base_mode(nav_of(t), t.armed),
                                       t.mode, t.system_status, 3)


def sys_status(t: Telemetry, ctx: Context) -> Message:
    present = PRESENT_WITH_POSITION if t.position_ok else PRESENT
    health = HEALTH_WITH_POSITION if t.position_ok else HEALTH
    if t.prearm_ok:
        health |= S.MAV_SYS_STATUS_PREARM_CHECK   # only here: never present, never enabled
    return M.MAVLink_sys_status_message(
        present, present | ENABLED_EXTRA, health, 150,
        max(0, min(ap.UINT16_MAX - 1, round(t.battery_voltage_v * 1000.0))),
        max(-1, min(ap.INT16_MAX, round(t.battery_current_a * 100.0))), max(-1, min(100, t.battery_remaining_pct)),
        0, 0, 0, 0, 0, 0, 0, 0, 0)


def global_position_int(t: Telemetry, ctx: Context) -> Message | None:
    return ap.global_position_int(t, ctx) if t.position_ok else None


def home_position(t: Telemetry, ctx: Context) -> Message | None:
    return ap.home_position(t, ctx) if t.origin_set else None


def estimator_status(t: Telemetry, ctx: Context) -> Message:
    flags = ESTIMATOR_OK if t.position_ok else ESTIMATOR_ATTITUDE_ONLY
    return M.MAVLink_estimator_status_message(round(ctx.time_s * 1e6), flags, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0,
                                              0.5 if t.position_ok else 0.0, 0.5 if t.position_ok else 0.0)


def altitude(t: Telemetry, ctx: Context) -> Message:
    amsl = t.alt_msl_m
    return M.MAVLink_altitude_message(round(ctx.time_s * 1e6), amsl, amsl, t.rel_alt_m, -t.pos_ned_m[2],
                                      float("nan"), float("nan"))


def position_target_local_ned(t: Telemetry, ctx: Context) -> Message | None:
    if t.target_vel_ned_m_s is None:
        return None
    return M.MAVLink_position_target_local_ned_message(
        t.time_boot_ms, M.MAV_FRAME_LOCAL_NED, ap.VELOCITY_TARGET_MASK, 0.0, 0.0, 0.0, *t.target_vel_ned_m_s,
        0.0, 0.0, 0.0, 0.0, 0.0)


def autopilot_version(t: Telemetry, ctx: Context) -> Message:
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, FLIGHT_SW_VERSION, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
        0x534B45494E000000 | ctx.sysid, [0] * 18)


class StatusTexts:
    """STATUSTEXT as PX4 sends it: each text gets the next ``id``; longer than 50 characters, it
    goes in chunks (chunk_seq 0, 1, ...)."""

    def __init__(self) -> None:
        self._id = 0   # the first text is id 0 (measured)

    def messages(self, severity: int, text: str) -> list[Message]:
        data = text.encode("ascii", "replace")
        self._id = (self._id + 1) & 0xFFFF
        text_id = (self._id - 1) & 0xFFFF
        chunks = [data[i:i + 50] for i in range(0, max(len(data), 1), 50)]
        return [M.MAVLink_statustext_message(severity, c, text_id, k) for k, c in enumerate(chunks)]


BUILDERS: dict[int, Builder] = {
    **{k: v for k, v in ap.BUILDERS.items() if k != M.MAVLINK_MSG_ID_EKF_STATUS_REPORT},
    M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: position_target_local_ned,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: estimator_status,
    M.MAVLINK_MSG_ID_ALTITUDE: altitude,
}

# MAVLINK_MODE_NORMAL's default rates (mavlink_main.cpp configure_streams_to_default), for the
# messages simulated here; HEARTBEAT at 1 Hz. Interval in s.
DEFAULT_INTERVALS_S: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 1.0 / 15.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 2.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.2,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 0.2,
    M.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.0 / 1.5,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 0.25,
}
assert all(k in BUILDERS for k in DEFAULT_INTERVALS_S)
assert math.isfinite(sum(DEFAULT_INTERVALS_S.values()))
