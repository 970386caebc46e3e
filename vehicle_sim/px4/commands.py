"""PX4's answers to MAVLink commands: :class:`~vehicle_sim.commands.CommandSet` with the commander's rules.

(PX4: ``src/modules/commander/Commander.cpp`` handle_command; measured on PX4 SITL.)
- ARM_DISARM: the checks run even when forced; disarm in the air only with 21196; any other
  param1 is UNSUPPORTED with "Unsupported ARM_DISARM param";
- DO_SET_MODE: main mode in param2, sub mode in param3; without the custom-mode flag the base
  mode picks one (AUTO → Mission, the manual flags → a stick mode);
- NAV_TAKEOFF with param7 AMSL; NAV_LAND; NAV_RETURN_TO_LAUNCH; NAV_LOITER_UNLIM is not a
  commander command (UNSUPPORTED); REQUEST_PROTOCOL_VERSION is answered;
- SET_MESSAGE_INTERVAL for a message it cannot send: FAILED (measured: EKF_STATUS_REPORT).
The two ACKs of DO_SET_MODE and the late ARM answer without an authorizer are the endpoint's
(:mod:`vehicle_sim.px4.endpoint`): they are about when and how often an ACK goes out.
"""

from __future__ import annotations

import math
from collections.abc import Container

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.commands import FORCE_ARM_DISARM, Build, Command, CommandSet, Reply
from vehicle_sim.px4.vehicle import Px4Vehicle
from vehicle_sim.streams import StreamSchedule

M = mavlink2
MISSION_PLANNER_COMPONENT = M.MAV_COMP_ID_MISSIONPLANNER   # printRejectMode speaks only to this one


class Px4CommandSet(CommandSet):
    """A handler method overridden here replaces ArduCopter's in the table (ARM_DISARM,
    DO_SET_MODE, NAV_TAKEOFF, SET_MESSAGE_INTERVAL); the table's own changes are the commands
    that PX4 answers and ArduCopter does not, or the other way round."""

    def __init__(self, vehicle: Px4Vehicle, build: Build, known: Container[int]) -> None:
        super().__init__(vehicle, build, known)
        self.px4 = vehicle
        del self.handlers[M.MAV_CMD_NAV_LOITER_UNLIM]
        del self.handlers[M.MAV_CMD_MISSION_START]   # no missions flown: UNSUPPORTED
        self.handlers.update({
            M.MAV_CMD_NAV_LAND: lambda c, s, t: (self.px4.land(), []),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c, s, t: (self.px4.return_to_launch(), []),
            M.MAV_CMD_REQUEST_PROTOCOL_VERSION: self.protocol_version,
        })

    def arm_disarm(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        p1, p2 = cmd.params[0], cmd.params[1]
        action = round(p1) if math.isfinite(p1) else -1
        if action == 1:
            return self.px4.arm(), []
        if action == 0:
            return self.px4.disarm(force=math.isfinite(p2) and round(p2) == FORCE_ARM_DISARM), []
        self.px4._say(M.MAV_SEVERITY_CRITICAL, f"Unsupported ARM_DISARM param: {p1:.3f}")
        return M.MAV_RESULT_UNSUPPORTED, []

    def do_set_mode(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        base, main, sub = (int(x) & 0xFF if math.isfinite(x) else 0 for x in cmd.params[:3])
        announce = cmd.src_component == MISSION_PLANNER_COMPONENT
        if base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self.px4.set_px4_mode(main, sub, announce), []
        # Base mode only (Commander::handle_command): AUTO → Mission, manual flags → stick modes.
        if base & M.MAV_MODE_FLAG_AUTO_ENABLED:
            return self.px4.set_px4_mode(4, 4, announce), []
        if base & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
            main = 3 if base & M.MAV_MODE_FLAG_GUIDED_ENABLED else 7 if base & M.MAV_MODE_FLAG_STABILIZE_ENABLED else 1
            return self.px4.set_px4_mode(main, 0, announce), []
        self.px4._say(M.MAV_SEVERITY_CRITICAL, "Unsupported base mode")
        return M.MAV_RESULT_TEMPORARILY_REJECTED, []

    def nav_takeoff(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        return self.px4.takeoff_amsl(cmd.params[6]), []

    def protocol_version(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        return M.MAV_RESULT_ACCEPTED, [M.MAVLink_protocol_version_message(200, 100, 200, [0] * 8, [0] * 8)]

    def set_message_interval(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        result, out = super().set_message_interval(cmd, schedule, now_s)
        return (M.MAV_RESULT_FAILED if result == M.MAV_RESULT_DENIED else result), out   # PX4: FAILED
