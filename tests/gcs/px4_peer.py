"""A scripted PX4-like vehicle: autopilot 12, PX4 custom modes, OFFBOARD proof-of-life rule."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.adapters import Px4AutoSubMode, Px4MainMode
from mavwire.px4mode import custom_mode as px4_custom_mode
from mavwire.px4mode import main_sub
from tests.support.scripted_peer import REF_ALT_M, ScriptedVehicle

# The gcs's PX4 mode table (checked against the reference by tests/test_wire_facts.py), not a copy.
MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD = Px4MainMode.POSCTL, Px4MainMode.AUTO, Px4MainMode.OFFBOARD
SUB_TAKEOFF, SUB_LOITER = Px4AutoSubMode.TAKEOFF, Px4AutoSubMode.LOITER
SUB_RTL, SUB_LAND = Px4AutoSubMode.RTL, Px4AutoSubMode.LAND
SUPPORTED_FRAMES = (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_NED)
GLOBAL_FRAMES = (mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


def frame_supported(msg: mavlink2.MAVLink_message) -> bool:
    """PX4's frames: LOCAL_NED / BODY_NED for SET_POSITION_TARGET_LOCAL_NED, GLOBAL_INT /
    GLOBAL_RELATIVE_ALT_INT for SET_POSITION_TARGET_GLOBAL_INT (velocity NED in both)."""
    ok = GLOBAL_FRAMES if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT" else SUPPORTED_FRAMES
    return msg.coordinate_frame in ok

PROOF_OF_LIFE_MAX_GAP_S = 0.5  # >= 2 Hz
PROOF_OF_LIFE_MIN_SPAN_S = 0.5


class PX4Peer(ScriptedVehicle):
    autopilot = mavlink2.MAV_AUTOPILOT_PX4

    def __init__(self, sysid: int) -> None:
        super().__init__(sysid)
        self.custom_mode = px4_custom_mode(MAIN_POSCTL)
        self.setpoint_times_s: list[float] = []
        self.rejected_frames: list[int] = []
        self.commands_seen: list[mavlink2.MAVLink_message] = []

    @property
    def main_mode(self) -> int:
        return main_sub(self.custom_mode)[0]

    @property
    def sub_mode(self) -> int:
        return main_sub(self.custom_mode)[1]

    def setpoint(self, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        if not frame_supported(msg):
            self.rejected_frames.append(msg.coordinate_frame)
            return
        self.setpoint_times_s.append(now_s)

    def offboard_ready(self, now_s: float) -> bool:
        times = self.setpoint_times_s
        if not times or now_s - times[-1] > PROOF_OF_LIFE_MAX_GAP_S:
            return False
        start = times[-1]
        for earlier in reversed(times[:-1]):
            if start - earlier > PROOF_OF_LIFE_MAX_GAP_S:
                break
            start = earlier
        return now_s - start >= PROOF_OF_LIFE_MIN_SPAN_S

    def command(self, msg: mavlink2.MAVLink_message, now_s: float) -> int | None:
        self.commands_seen.append(msg)
        cmd = msg.command
        if cmd == mavlink2.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mavlink2.MAV_RESULT_DENIED
            main, sub = int(msg.param2), 0 if math.isnan(msg.param3) else int(msg.param3)
            if main == MAIN_OFFBOARD and not self.offboard_ready(now_s):
                return mavlink2.MAV_RESULT_FAILED  # PX4: "Switching to Offboard is currently not available"
            self.custom_mode = px4_custom_mode(main, sub)
            return mavlink2.MAV_RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 == 1
            return mavlink2.MAV_RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                return mavlink2.MAV_RESULT_DENIED
            self.custom_mode = px4_custom_mode(MAIN_AUTO, SUB_TAKEOFF)
            return mavlink2.MAV_RESULT_ACCEPTED
        return super().command(msg, now_s)


# -- a kinematic PX4-like vehicle for mission tests -------------------------------------------------
from tests.support.mission_peer import KinematicCopter  # noqa: E402

MIS_TAKEOFF_ALT_M = 2.5  # PX4's default takeoff altitude when NAV_TAKEOFF param7 is NaN
COM_OF_LOSS_T_S = 1.0  # PX4's default offboard-loss timeout


class KinematicPX4(KinematicCopter):
    """A PX4-like kinematic multicopter (autopilot 12), the same motion as ``KinematicCopter``.

    Checked against the PX4 personality (vehicle_sim --autopilot px4) and what PX4 SITL was measured
    to answer (vehicle_sim/px4/startup.py, tests/vehicle_sim/test_px4_personality.py):
    - custom_mode is PX4's main/sub encoding; on the ground it is in POSCTL;
    - NAV_TAKEOFF (armed) → AUTO.TAKEOFF: climbs to param7 (AMSL) above home, or to
      MIS_TAKEOFF_ALT when param7 is NaN, then switches to AUTO.LOITER (as PX4 does);
    - DO_SET_MODE is acknowledged twice: ACCEPTED at once (PX4's MAVLink receiver), then the
      commander's result; OFFBOARD is TEMPORARILY_REJECTED ("Switching to Offboard is currently not
      available") unless a setpoint arrived within COM_OF_LOSS_T;
    - arming before pre-arm: TEMPORARILY_REJECTED with "Arming denied: Resolve system health failures first";
    - in OFFBOARD it follows the velocity setpoints (LOCAL_NED / BODY_NED only); if they stop
      for more than COM_OF_LOSS_T: "Failsafe activated" and AUTO.RTL (no RC: NAV_RCL_ACT, Return);
    - AUTO.LAND / AUTO.RTL descend and disarm on the ground; AUTO.LOITER holds.
    STATUSTEXTs end in a tab, as PX4's do.

    ``deaf_to_setpoints`` makes it ignore setpoints (a link that drops them). ``arm_auth_timeout_s``
    set: arm authorization with no authorizer (COM_ARM_AUTH_REQ 1): each ARM is answered
    TEMPORARILY_REJECTED 2 × that later, one after the other, with "Arm auth: No response" before
    the ACK and "Arming denied: ..." after it (as PX4 SITL does).
    """

    autopilot = mavlink2.MAV_AUTOPILOT_PX4

    def __init__(self, sysid: int, **kw) -> None:
        super().__init__(sysid, **kw)
        self.custom_mode = px4_custom_mode(MAIN_POSCTL)
        self.mis_takeoff_alt_m = MIS_TAKEOFF_ALT_M
        self.offboard_loss_s = COM_OF_LOSS_T_S
        self.setpoint_times_s: list[float] = []
        self.rejected_frames: list[int] = []
        self.commands_seen: list[mavlink2.MAVLink_message] = []
        self.offboard_requests: list[tuple[float, int, int]] = []  # (now, result, setpoints so far)
        self.deaf_to_setpoints = False
        self.left_offboard_at_s: float | None = None
        self._texts: list[tuple[int, str]] = []
        self.arm_auth_timeout_s: float | None = None
        self._late: list[tuple[float, bytes]] = []   # (due, packets) answered later
        self._arm_busy_until_s = -math.inf

    main_mode = PX4Peer.main_mode
    sub_mode = PX4Peer.sub_mode

    def offboard_ready(self, now_s: float) -> bool:
        """PX4's OffboardChecks: a setpoint within COM_OF_LOSS_T."""
        return bool(self.setpoint_times_s) and now_s - self.setpoint_times_s[-1] < self.offboard_loss_s

    def handle(self, msg, now_s):
        first = b""
        if (msg.get_type() == "COMMAND_LONG" and msg.command == mavlink2.MAV_CMD_DO_SET_MODE
                and not self.drop_acks and not self.lose_acks):
            first = self.pack(self.mav.command_ack_encode(msg.command, mavlink2.MAV_RESULT_ACCEPTED, 0, 0,
                                                          msg.get_srcSystem(), msg.get_srcComponent()))
        return first + super().handle(msg, now_s)

    def telemetry(self, msg_id, now_s):
        if msg_id == mavlink2.MAVLINK_MSG_ID_SYS_STATUS:
            # As PX4's SYS_STATUS stream: PREARM_CHECK only in _health (can arm in this nav state).
            gps = mavlink2.MAV_SYS_STATUS_SENSOR_GPS
            health = gps | (mavlink2.MAV_SYS_STATUS_PREARM_CHECK if self.prearm_ok or self.armed else 0)
            return self.mav.sys_status_encode(gps, gps, health, 100, 12600, -1, 90, 0, 0, 0, 0, 0, 0)
        return super().telemetry(msg_id, now_s)

    # -- modes -----------------------------------------------------------------------------------
    def in_velocity_mode(self) -> bool:
        return self.main_mode == MAIN_OFFBOARD

    def landing(self) -> bool:
        return self.main_mode == MAIN_AUTO and self.sub_mode in (SUB_LAND, SUB_RTL)

    def holding(self) -> bool:
        return not self.in_velocity_mode() and not self.landing()

    def takeoff_done(self, now_s: float) -> None:
        self.custom_mode = px4_custom_mode(MAIN_AUTO, SUB_LOITER)
        self.mode_changes.append(self.custom_mode)

    # -- commands --------------------------------------------------------------------------------
    def command(self, msg, now_s):
        self.commands_seen.append(msg)
        cmd = msg.command
        if cmd == mavlink2.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mavlink2.MAV_RESULT_DENIED
            main, sub = int(msg.param2), 0 if math.isnan(msg.param3) else int(msg.param3)
            if main == MAIN_OFFBOARD:
                ready = self.offboard_ready(now_s)
                result = mavlink2.MAV_RESULT_ACCEPTED if ready else mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
                self.offboard_requests.append((now_s, result, len(self.setpoint_times_s)))
                if result != mavlink2.MAV_RESULT_ACCEPTED:
                    self.say(mavlink2.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available\t")
                    return result
            self.custom_mode = px4_custom_mode(main, sub)
            self.mode_changes.append(self.custom_mode)
            self.taking_off = False
            self.vel, self.yaw_rate = (0.0, 0.0, 0.0), 0.0
            return mavlink2.MAV_RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1 and self.prearm_ok and self.arm_auth_timeout_s is not None and not self.armed:
                t = self.arm_auth_timeout_s
                start = max(now_s, self._arm_busy_until_s)
                self._arm_busy_until_s = start + 2 * t
                crit = mavlink2.MAV_SEVERITY_CRITICAL
                self._late.append((start + t, self.pack(self.mav.statustext_encode(crit, b"Arm auth: No response"))))
                ack = self.mav.command_ack_encode(msg.command, mavlink2.MAV_RESULT_TEMPORARILY_REJECTED, 0, 0,
                                                  msg.get_srcSystem(), msg.get_srcComponent())
                self._late.append((start + 2 * t, self.pack(ack) + self.pack(self.mav.statustext_encode(
                    crit, b"Arming denied: Resolve system health failures first\t"[:50]))))
                return None
            if msg.param1 == 1 and not self.prearm_ok:
                self.say(mavlink2.MAV_SEVERITY_CRITICAL, "Arming denied: Resolve system health failures first\t")
                return mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            self.armed = msg.param1 == 1
            return mavlink2.MAV_RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_NAV_TAKEOFF:
            if not self.armed or not self.landed:
                return mavlink2.MAV_RESULT_DENIED
            alt_m = self.mis_takeoff_alt_m if math.isnan(msg.param7) else msg.param7 - REF_ALT_M
            self.custom_mode = px4_custom_mode(MAIN_AUTO, SUB_TAKEOFF)
            self.mode_changes.append(self.custom_mode)
            self.takeoff_alt_m = alt_m
            self.taking_off = True
            self.target_d = -alt_m
            return mavlink2.MAV_RESULT_ACCEPTED
        return ScriptedVehicle.command(self, msg, now_s)

    def setpoint(self, msg, now_s):
        if not frame_supported(msg):
            self.rejected_frames.append(msg.coordinate_frame)
            return
        if self.deaf_to_setpoints:
            return
        self.setpoint_times_s.append(now_s)  # proof of life in any mode
        if self.in_velocity_mode():
            self.setpoints.append(msg)
            self.follow_setpoint(msg)

    # -- motion ------------------------------------------------------------------------------------
    def tick(self, now_s):
        last = self.setpoint_times_s[-1] if self.setpoint_times_s else -math.inf
        if self.armed and self.in_velocity_mode() and now_s - last > self.offboard_loss_s:
            self.custom_mode = px4_custom_mode(MAIN_AUTO, SUB_RTL)  # COM_OBL_RC_ACT 0, no RC: NAV_RCL_ACT Return
            self.mode_changes.append(self.custom_mode)
            self.vel, self.yaw_rate = (0.0, 0.0, 0.0), 0.0
            self.left_offboard_at_s = now_s
            self._texts.append((mavlink2.MAV_SEVERITY_CRITICAL, "Failsafe activated\t"))
        out = b""
        due = [x for x in self._late if x[0] <= now_s]
        self._late = [x for x in self._late if x[0] > now_s]
        for _t, data in due:
            out += data
        while self._texts:
            severity, text = self._texts.pop(0)
            out += self.pack(self.mav.statustext_encode(severity, text.encode()))
        return out + super().tick(now_s)
