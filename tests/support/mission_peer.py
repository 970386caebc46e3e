"""A kinematic ArduCopter-like scripted peer for mission tests: it moves, no dynamics.

Position integrates the last GUIDED velocity setpoint (first-order, no lag); NAV_TAKEOFF
climbs at 2 m/s and reports MAV_LANDED_STATE_TAKEOFF until the altitude; a setpoint during
the takeoff abandons it (as ArduCopter does); LAND descends and disarms on the ground;
BRAKE/LOITER stop. Streams GLOBAL_POSITION_INT, ATTITUDE, SYS_STATUS (PREARM_CHECK bit),
GPS_RAW_INT, EXTENDED_SYS_STATE and HOME_POSITION at the requested intervals.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.scripted_peer import REF_ALT_M, REF_LAT_DEG, REF_LON_DEG, ArduPilotPeer

M_PER_DEG_LAT = 111_320.0
CLIMB_M_S = 2.0
PREARM = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
GPS = mavlink2.MAV_SYS_STATUS_SENSOR_GPS
EKF_GOOD = (mavlink2.EKF_ATTITUDE | mavlink2.EKF_VELOCITY_HORIZ | mavlink2.EKF_VELOCITY_VERT
            | mavlink2.EKF_POS_HORIZ_REL | mavlink2.EKF_POS_HORIZ_ABS | mavlink2.EKF_POS_VERT_ABS
            | mavlink2.EKF_PRED_POS_HORIZ_ABS)
EKF_NO_POSITION = (mavlink2.EKF_ATTITUDE | mavlink2.EKF_VELOCITY_VERT | mavlink2.EKF_POS_VERT_ABS
                   | mavlink2.EKF_CONST_POS_MODE)


class KinematicCopter(ArduPilotPeer):
    def __init__(self, sysid: int, *, home_ne_m: tuple[float, float] = (0.0, 0.0), **kw) -> None:
        super().__init__(sysid, **kw)
        self.home_ne_m = home_ne_m
        self.n, self.e, self.d = home_ne_m[0], home_ne_m[1], 0.0
        self.vel = (0.0, 0.0, 0.0)
        self.yaw = 0.0
        self.yaw_rate = 0.0
        self.taking_off = False
        self.target_d = 0.0
        self.last_t = 0.0
        self.setpoints_during_takeoff = 0
        self.gps_fix = mavlink2.GPS_FIX_TYPE_3D_FIX
        self.ekf_position_ok = True  # EKF_STATUS_REPORT says so (ArduPilot's "position estimate")
        self.mode_changes: list[int] = []

    # -- commands ---------------------------------------------------------------------------------
    def command(self, msg, now_s):
        if msg.command == mavlink2.MAV_CMD_NAV_TAKEOFF and self.armed and not self.landed:
            return mavlink2.MAV_RESULT_FAILED  # ArduCopter's Mode::do_user_takeoff: "can't takeoff again"
        result = super().command(msg, now_s)
        if msg.command == mavlink2.MAV_CMD_NAV_TAKEOFF and result == mavlink2.MAV_RESULT_ACCEPTED:
            self.taking_off = True
            self.target_d = -msg.param7
        if msg.command == mavlink2.MAV_CMD_DO_SET_MODE and result == mavlink2.MAV_RESULT_ACCEPTED:
            self.mode_changes.append(int(msg.param2))
            self.taking_off = False
            self.vel = (0.0, 0.0, 0.0)
            self.yaw_rate = 0.0
        return result

    def setpoint(self, msg, now_s):
        super().setpoint(msg, now_s)
        if not self.in_velocity_mode():
            return
        if self.taking_off:
            self.setpoints_during_takeoff += 1
            self.taking_off = False  # ArduCopter: the takeoff is abandoned
        self.follow_setpoint(msg)

    def follow_setpoint(self, msg) -> None:
        vx, vy = msg.vx, msg.vy
        if msg.coordinate_frame == mavlink2.MAV_FRAME_BODY_NED:
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            vx, vy = c * msg.vx - s * msg.vy, s * msg.vx + c * msg.vy
        self.vel = (vx, vy, msg.vz)
        self.yaw_rate = msg.yaw_rate

    # -- modes (the PX4 peer overrides these) -----------------------------------------------------
    def in_velocity_mode(self) -> bool:
        return self.custom_mode == mavlink2.COPTER_MODE_GUIDED

    def landing(self) -> bool:
        return self.custom_mode == mavlink2.COPTER_MODE_LAND

    def holding(self) -> bool:
        return self.custom_mode in (mavlink2.COPTER_MODE_BRAKE, mavlink2.COPTER_MODE_LOITER)

    def takeoff_done(self, now_s: float) -> None:
        """The climb reached the target altitude (ArduCopter stays in GUIDED)."""

    # -- motion -----------------------------------------------------------------------------------
    @property
    def landed(self) -> bool:
        return self.d >= -0.05 and not self.taking_off

    def tick(self, now_s):
        dt = max(0.0, now_s - self.last_t)
        self.last_t = now_s
        if not self.armed:
            self.vel, self.yaw_rate = (0.0, 0.0, 0.0), 0.0
        elif self.taking_off:
            self.d = max(self.target_d, self.d - CLIMB_M_S * dt)
            if self.d <= self.target_d + 1e-6:
                self.taking_off = False
                self.takeoff_done(now_s)
        elif self.landing():
            self.d = min(0.0, self.d + 1.0 * dt)
            if self.d >= 0.0:
                self.armed = False
        elif self.holding():
            pass
        elif self.in_velocity_mode() and not self.landed:
            self.n += self.vel[0] * dt
            self.e += self.vel[1] * dt
            self.d = min(0.0, self.d + self.vel[2] * dt)
            self.yaw = (self.yaw + self.yaw_rate * dt + math.pi) % (2 * math.pi) - math.pi
        return super().tick(now_s)

    def telemetry(self, msg_id, now_s):
        t_ms = int(now_s * 1000)
        mav = self.mav
        moving = self.armed and self.in_velocity_mode() and not self.taking_off
        vn, ve, vd = self.vel if moving else (0.0, 0.0, 0.0)
        if msg_id == mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat = REF_LAT_DEG + self.n / M_PER_DEG_LAT
            lon = REF_LON_DEG + self.e / (M_PER_DEG_LAT * math.cos(math.radians(REF_LAT_DEG)))
            return mav.global_position_int_encode(t_ms, round(lat * 1e7), round(lon * 1e7),
                                                  int((REF_ALT_M - self.d) * 1000), int(-self.d * 1000),
                                                  int(vn * 100), int(ve * 100), int(vd * 100),
                                                  int(math.degrees(self.yaw) % 360 * 100))
        if msg_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
            return mav.attitude_encode(t_ms, 0.0, 0.0, self.yaw, 0.0, 0.0, self.yaw_rate if moving else 0.0)
        if msg_id == mavlink2.MAVLINK_MSG_ID_SYS_STATUS:
            health = GPS | (PREARM if self.prearm_ok or self.armed else 0)
            return mav.sys_status_encode(GPS | PREARM, GPS | PREARM, health, 100, 12600, -1, 90, 0, 0, 0, 0, 0, 0)
        if msg_id == mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT:
            return mav.gps_raw_int_encode(0, self.gps_fix, 0, 0, 0, 100, 100, 0, 0, 10)
        if msg_id == mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            if self.taking_off:
                state = mavlink2.MAV_LANDED_STATE_TAKEOFF
            elif self.landed:
                state = mavlink2.MAV_LANDED_STATE_ON_GROUND
            elif self.armed and self.landing():  # ArduCopter: LAND (or RTL's descent) says LANDING
                state = mavlink2.MAV_LANDED_STATE_LANDING
            else:
                state = mavlink2.MAV_LANDED_STATE_IN_AIR
            return mav.extended_sys_state_encode(0, state)
        if msg_id == mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            # ArduPilot's estimate: a horizontal absolute position once the GPS has a 3D fix.
            good = self.gps_fix >= mavlink2.GPS_FIX_TYPE_3D_FIX and self.ekf_position_ok
            flags = EKF_GOOD if good else EKF_NO_POSITION
            return mav.ekf_status_report_encode(flags, 0.1, 0.1, 0.1, 0.1, 0.0)
        if msg_id == mavlink2.MAVLINK_MSG_ID_HOME_POSITION:
            lat = REF_LAT_DEG + self.home_ne_m[0] / M_PER_DEG_LAT
            lon = REF_LON_DEG + self.home_ne_m[1] / (M_PER_DEG_LAT * math.cos(math.radians(REF_LAT_DEG)))
            return mav.home_position_encode(round(lat * 1e7), round(lon * 1e7), int(REF_ALT_M * 1000),
                                            0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
        return super().telemetry(msg_id, now_s)


class NoTakeoffCopter(KinematicCopter):
    """Refuses NAV_TAKEOFF (COMMAND_ACK MAV_RESULT_FAILED), like a vehicle that is not ready."""

    def command(self, msg, now_s):
        if msg.command == mavlink2.MAV_CMD_NAV_TAKEOFF:
            return mavlink2.MAV_RESULT_FAILED
        return super().command(msg, now_s)
