"""Telemetry snapshot → pymavlink message objects, filled the way ArduCopter fills them.

Pure: every builder takes a :class:`~vehicle_sim.telemetry.Telemetry` and a small
:class:`Context` (sim time, identity, parameters) and returns a MAVLink message object, or
None when ArduCopter would not send that message now (e.g. POSITION_TARGET_LOCAL_NED outside
GUIDED). Framing (``pack``) and sequence numbers belong to the endpoint.

Reference: shared/reference/mavlink-autopilots.md §2 (field meanings and units).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeAlias

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.telemetry import Home, Telemetry

Message: TypeAlias = mavlink2.MAVLink_message   # pymavlink ships no types: Any to mypy

UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF

# flight_sw_version = major<<24 | minor<<16 | patch<<8 | FIRMWARE_VERSION_TYPE (4.6.0 OFFICIAL).
FLIGHT_SW_VERSION = (4 << 24) | (6 << 16) | (0 << 8) | mavlink2.FIRMWARE_VERSION_TYPE_OFFICIAL
FLIGHT_CUSTOM_VERSION = b"5k31n000"  # 8 ASCII chars, as ArduPilot's git hash
BANNER = ("ArduCopter V4.6.0 (5k31n000)", "skein vehicle_sim (Python)", "Frame: QUAD/PLUS")

# What we actually implement (ArduCopter also claims attitude targets, global-int targets,
# flight termination and compass calibration, which this simulator does not handle).
CAPABILITIES = (mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE  # mission types 1 and 2 are answered
                | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)

# SYS_STATUS sensor bits (ArduPilot's update_sensor_status_flags, Copter).
S = mavlink2
SENSORS_PRESENT = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | S.MAV_SYS_STATUS_SENSOR_3D_MAG
                   | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | S.MAV_SYS_STATUS_SENSOR_GPS
                   | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                   | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                   | S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_BATTERY | S.MAV_SYS_STATUS_PREARM_CHECK)
ALWAYS_ENABLED = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | S.MAV_SYS_STATUS_SENSOR_3D_MAG
                  | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | S.MAV_SYS_STATUS_SENSOR_GPS
                  | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                  | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                  | S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_BATTERY)
XY_MODES = frozenset({Mode.GUIDED, Mode.LOITER, Mode.RTL, Mode.LAND, Mode.BRAKE, Mode.FOLLOW, Mode.AUTO})
Z_MODES = XY_MODES  # every implemented mode except STABILIZE runs the altitude controller


# POSITION_TARGET_LOCAL_NED type_mask ArduCopter reports for velocity targets (0x0FC7).
VELOCITY_TARGET_MASK = 0x0FC7


@dataclass(frozen=True, slots=True)
class Context:
    """What builders need besides the snapshot. ``unix_epoch_s`` is the UTC time at sim time 0
    (None: unknown, SYSTEM_TIME reports 0 as ArduPilot does without GPS time)."""

    sysid: int
    time_s: float
    params: ParamStore
    unix_epoch_s: float | None = None


def _i16(x: float) -> int:
    return max(-0x8000, min(INT16_MAX, round(x)))


def _i32(x: float) -> int:
    return max(-0x80000000, min(0x7FFFFFFF, round(x)))


def _cdeg_0_36000(rad: float) -> int:
    return round(math.degrees(rad) * 100.0) % 36000


def _usec(ctx: Context) -> int:
    return round(ctx.time_s * 1e6)


def heartbeat(t: Telemetry, ctx: Context) -> Message:
    return mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                              t.base_mode, t.mode, t.system_status, 3)


def sys_status(t: Telemetry, ctx: Context) -> Message:
    enabled = ALWAYS_ENABLED
    if t.mode in XY_MODES:
        enabled |= S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    if t.mode in Z_MODES:
        enabled |= S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    if ctx.params["ARMING_CHECK"] != 0:
        enabled |= S.MAV_SYS_STATUS_PREARM_CHECK
    # ArduPilot reports the fence healthy whenever it is not breached, present or not; an
    # unhealthy absent fence reads as "fence breach" in MAVProxy.
    health = SENSORS_PRESENT | S.MAV_SYS_STATUS_GEOFENCE
    if t.gps_fix_type < mavlink2.GPS_FIX_TYPE_3D_FIX:
        health &= ~S.MAV_SYS_STATUS_SENSOR_GPS
    if not (t.prearm_ok or t.armed):
        health &= ~S.MAV_SYS_STATUS_PREARM_CHECK
    low_v = ctx.params["BATT_LOW_VOLT"]
    if low_v > 0 and t.battery_voltage_v < low_v:
        health &= ~S.MAV_SYS_STATUS_SENSOR_BATTERY
    return mavlink2.MAVLink_sys_status_message(
        SENSORS_PRESENT, enabled, health, 150,
        max(0, min(UINT16_MAX - 1, round(t.battery_voltage_v * 1000.0))),
        _i16(t.battery_current_a * 100.0), max(-1, min(100, t.battery_remaining_pct)),
        0, 0, 0, 0, 0, 0, 0, 0, 0)


def gps_raw_int(t: Telemetry, ctx: Context) -> Message:
    fix = t.gps_fix_type >= mavlink2.GPS_FIX_TYPE_3D_FIX
    vn, ve, _ = t.vel_ned_m_s
    ground_speed = math.hypot(vn, ve)
    cog = _cdeg_0_36000(math.atan2(ve, vn)) if ground_speed > 0.2 else _cdeg_0_36000(t.attitude_rad[2])
    if not fix:   # no fix yet: ArduPilot reports zeros (and no accuracy)
        return mavlink2.MAVLink_gps_raw_int_message(_usec(ctx), t.gps_fix_type, 0, 0, 0, UINT16_MAX, UINT16_MAX,
                                                    0, 0, t.satellites, 0, 0, 0, 0, 0, 0)
    alt_mm = _i32(t.alt_msl_m * 1000.0)
    return mavlink2.MAVLink_gps_raw_int_message(
        _usec(ctx), t.gps_fix_type, _i32(t.lat_deg * 1e7), _i32(t.lon_deg * 1e7), alt_mm,
        121 if fix else UINT16_MAX, 200 if fix else UINT16_MAX,
        max(0, min(UINT16_MAX - 1, round(ground_speed * 100.0))), cog, t.satellites,
        alt_mm, 300 if fix else 0, 500 if fix else 0, 100 if fix else 0, 0, 0)


def global_position_int(t: Telemetry, ctx: Context) -> Message:
    vn, ve, vd = t.vel_ned_m_s
    if not t.origin_set:   # ArduPilot: no EKF origin, no location (lat, lon, alt 0)
        return mavlink2.MAVLink_global_position_int_message(t.time_boot_ms, 0, 0, 0, 0, _i16(vn * 100.0),
                                                            _i16(ve * 100.0), _i16(vd * 100.0),
                                                            _cdeg_0_36000(t.attitude_rad[2]))
    return mavlink2.MAVLink_global_position_int_message(
        t.time_boot_ms, _i32(t.lat_deg * 1e7), _i32(t.lon_deg * 1e7), _i32(t.alt_msl_m * 1000.0),
        _i32(t.rel_alt_m * 1000.0), _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0),
        _cdeg_0_36000(t.attitude_rad[2]))


def local_position_ned(t: Telemetry, ctx: Context) -> Message | None:
    if not t.position_ok:   # ArduPilot sends it once the EKF has a horizontal position
        return None
    return mavlink2.MAVLink_local_position_ned_message(t.time_boot_ms, *t.pos_ned_m, *t.vel_ned_m_s)


def simstate(t: Telemetry, ctx: Context) -> Message | None:
    """SIMSTATE (164): the TRUE attitude, rates and position (degE7, no altitude), as ArduPilot SITL
    sends it with ATTITUDE in SRn_EXTRA1 (seen on ArduCopter 4.7 SITL); no accelerations modelled."""
    if t.truth is None:
        return None
    s = t.truth()
    return mavlink2.MAVLink_simstate_message(*s.attitude_rad, 0.0, 0.0, 0.0, *s.rates_rad_s, _i32(s.lat_deg * 1e7),
                                             _i32(s.lon_deg * 1e7))


def sim_state(t: Telemetry, ctx: Context) -> Message | None:
    """SIM_STATE (108): the TRUE state with the altitude, sent when asked (SET_MESSAGE_INTERVAL, as
    ArduCopter 4.7 SITL answers it): its float lat/lon carry degE7 as ArduPilot's do, lat_int/lon_int
    the same as integers, alt m MSL; no accelerations modelled."""
    if t.truth is None:
        return None
    s = t.truth()
    lat, lon = s.lat_deg * 1e7, s.lon_deg * 1e7
    return mavlink2.MAVLink_sim_state_message(*s.quat, *s.attitude_rad, 0.0, 0.0, 0.0, *s.rates_rad_s, lat, lon,
                                              s.alt_msl_m, 0.0, 0.0, *s.vel_ned_m_s, _i32(lat), _i32(lon))


def attitude(t: Telemetry, ctx: Context) -> Message:
    return mavlink2.MAVLink_attitude_message(t.time_boot_ms, *t.attitude_rad, *t.rates_rad_s)


def vfr_hud(t: Telemetry, ctx: Context) -> Message:
    vn, ve, vd = t.vel_ned_m_s
    speed = math.hypot(vn, ve)
    heading = round(math.degrees(t.attitude_rad[2])) % 360
    return mavlink2.MAVLink_vfr_hud_message(speed, speed, heading, max(0, min(100, t.throttle_pct)),
                                            t.alt_msl_m, -vd)


def extended_sys_state(t: Telemetry, ctx: Context) -> Message:
    return mavlink2.MAVLink_extended_sys_state_message(mavlink2.MAV_VTOL_STATE_UNDEFINED, t.landed_state)


def system_time(t: Telemetry, ctx: Context) -> Message:
    unix_us = 0 if ctx.unix_epoch_s is None else int((ctx.unix_epoch_s + ctx.time_s) * 1e6)
    return mavlink2.MAVLink_system_time_message(unix_us, t.time_boot_ms)


def battery_status(t: Telemetry, ctx: Context) -> Message:
    # No per-cell monitoring: total voltage in cell 0, the rest UINT16_MAX (as ArduPilot).
    voltages = [max(0, min(UINT16_MAX - 1, round(t.battery_voltage_v * 1000.0)))] + [UINT16_MAX] * 9
    return mavlink2.MAVLink_battery_status_message(
        0, mavlink2.MAV_BATTERY_FUNCTION_ALL, mavlink2.MAV_BATTERY_TYPE_LIPO, INT16_MAX, voltages,
        _i16(t.battery_current_a * 100.0), _i32(t.battery_consumed_mah), -1,
        max(-1, min(100, t.battery_remaining_pct)), 0, mavlink2.MAV_BATTERY_CHARGE_STATE_OK,
        [0, 0, 0, 0], 0, 0)


def ekf_status_report(t: Telemetry, ctx: Context) -> Message:
    """Flags by start-up stage (vehicle_sim.startup); uninitialised, every variance is 0 (as measured)."""
    if t.ekf_flags & S.EKF_UNINITIALIZED:
        return mavlink2.MAVLink_ekf_status_report_message(t.ekf_flags, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return mavlink2.MAVLink_ekf_status_report_message(t.ekf_flags, 0.05, 0.05, 0.05, 0.02, 0.0, 0.0)


def position_target_local_ned(t: Telemetry, ctx: Context) -> Message | None:
    if t.mode != Mode.GUIDED or t.target_vel_ned_m_s is None:
        return None
    return mavlink2.MAVLink_position_target_local_ned_message(
        t.time_boot_ms, mavlink2.MAV_FRAME_LOCAL_NED, VELOCITY_TARGET_MASK, 0.0, 0.0, 0.0,
        *t.target_vel_ned_m_s, 0.0, 0.0, 0.0, 0.0, 0.0)


def mission_current(t: Telemetry, ctx: Context) -> Message | None:
    m = t.mission
    if m is None:
        return None
    return mavlink2.MAVLink_mission_current_message(m.seq, m.total, m.state, int(m.in_auto))


def _home_lla(home: Home) -> tuple[int, int, int]:
    return _i32(home.lat_deg * 1e7), _i32(home.lon_deg * 1e7), _i32(home.alt_msl_m * 1000.0)


def home_position(t: Telemetry, ctx: Context) -> Message | None:
    if not t.origin_set:   # ArduPilot sends no HOME_POSITION before home is set
        return None
    lat, lon, alt = _home_lla(t.home)
    return mavlink2.MAVLink_home_position_message(lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                                  0.0, 0.0, 0.0, _usec(ctx))


def gps_global_origin(t: Telemetry, ctx: Context) -> Message | None:
    if not t.origin_set:
        return None
    lat, lon, alt = _home_lla(t.home)
    return mavlink2.MAVLink_gps_global_origin_message(lat, lon, alt, _usec(ctx))


def autopilot_version(t: Telemetry, ctx: Context) -> Message:
    uid2 = [0] * 18
    uid2[0] = ctx.sysid
    return mavlink2.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, list(FLIGHT_CUSTOM_VERSION), [0] * 8, [0] * 8, 0, 0,
        0x534B45494E000000 | ctx.sysid, uid2)


def statustext(severity: int, text: str) -> Message:
    """STATUSTEXT as ArduPilot sends it: at most 50 characters, one chunk."""
    return mavlink2.MAVLink_statustext_message(severity, text.encode("ascii", "replace")[:50], 0, 0)


Builder = Callable[[Telemetry, Context], Message | None]

# Every message id the vehicle can send on request or on a schedule.
BUILDERS: dict[int, Builder] = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mavlink2.MAVLINK_MSG_ID_SIM_STATE: sim_state,
    mavlink2.MAVLINK_MSG_ID_SIMSTATE: simstate,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    mavlink2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: position_target_local_ned,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
    mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT: ekf_status_report,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
}
