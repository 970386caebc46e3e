"""A scripted PX4-like vehicle: autopilot 12, PX4 custom modes, OFFBOARD proof-of-life rule."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from scripted_peer import ScriptedVehicle

MAIN_SHIFT, SUB_SHIFT = 16, 24
MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD = 3, 4, 6
SUB_TAKEOFF, SUB_LOITER, SUB_RTL, SUB_LAND = 2, 3, 5, 6
SUPPORTED_FRAMES = (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_NED)

PROOF_OF_LIFE_MAX_GAP_S = 0.5  # >= 2 Hz
PROOF_OF_LIFE_MIN_SPAN_S = 0.5


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << MAIN_SHIFT) | (sub << SUB_SHIFT)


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
        return (self.custom_mode >> MAIN_SHIFT) & 0xFF

    @property
    def sub_mode(self) -> int:
        return (self.custom_mode >> SUB_SHIFT) & 0xFF

    def setpoint(self, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        if msg.coordinate_frame not in SUPPORTED_FRAMES:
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
