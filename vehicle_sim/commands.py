"""MAVLink commands (COMMAND_LONG, COMMAND_INT) as ArduCopter answers them — without IO.

- :class:`Command`: the two messages in one shape.
- :class:`RecentCommands`: retries are idempotent: a retry (confirmation > 0) of a command that
  changes the vehicle's state, with the same parameters within RETRY_WINDOW_S, gets the first
  answer again and is not run again.
- :class:`CommandSet`: the dispatch table, one handler per MAV_CMD returning ``(MAV_RESULT,
  messages for the asker after its COMMAND_ACK)``. The vehicle's commands (arm, modes, takeoff)
  are decided by the vehicle's command methods; the link's (request a message, message
  intervals, home, capabilities) are answered from the asker's stream schedule and the message
  builders. A personality replaces handlers (:class:`vehicle_sim.px4.commands.Px4CommandSet`).

The endpoint (:mod:`vehicle_sim.endpoint`) sends exactly one COMMAND_ACK per command, to the
sender, after what the command made the vehicle say. Behaviour follows
shared/reference/mavlink-autopilots.md §1 and §2.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Container
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.messages import Message
from vehicle_sim.mission_runner import MissionRunner
from vehicle_sim.modes import Mode
from vehicle_sim.pilot import Pilot
from vehicle_sim.streams import StreamSchedule, interval_from_request_us

M = mavlink2

FORCE_ARM = 2989            # ARM_DISARM param2: arm without checks
FORCE_ARM_DISARM = 21196    # ARM_DISARM param2: arm or disarm (also in flight) without checks
RETRY_WINDOW_S = 5.0        # a retry (confirmation > 0) of the same command within this re-ACKs

# Commands that change the vehicle's state: a retry is answered from the cache, not re-run.
STATEFUL_COMMANDS = frozenset({M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_TAKEOFF,
                               M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LOITER_UNLIM,
                               M.MAV_CMD_MISSION_START})

Reply = tuple[int, list[Message]]   # (MAV_RESULT, messages to send to the asker after the ACK)
Handler = Callable[["Command", StreamSchedule, float], Reply]   # (command, the asker's streams, sim s)
Build = Callable[[int, float], Message | None]                  # (message id, sim s) -> the message now


class CommandedVehicle(Protocol):
    """The vehicle's command methods (results are MAV_RESULT_*)."""

    def arm(self, force: bool = False) -> int: ...

    def disarm(self, force: bool = False) -> int: ...

    def set_mode(self, mode: int) -> int: ...

    def takeoff(self, alt_rel_m: float) -> int: ...


@runtime_checkable
class MissionVehicle(Protocol):
    """A vehicle that flies missions (ArduCopter's AUTO): its mission (the store the protocol
    writes, the messages the mission sends to every peer), MAV_CMD_MISSION_START."""

    @property
    def missions(self) -> MissionRunner: ...

    def mission_start(self) -> int: ...


@runtime_checkable
class PilotedVehicle(Protocol):
    """A vehicle a pilot can fly over MAVLink (RC_CHANNELS_OVERRIDE, MANUAL_CONTROL)."""

    @property
    def pilot(self) -> Pilot: ...


@dataclass(frozen=True, slots=True)
class Command:
    """COMMAND_LONG and COMMAND_INT in one shape. For COMMAND_INT, params[4:6] are x, y
    (as floats of the int32 fields) and params[6] is z; ``frame`` is None for COMMAND_LONG."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None
    confirmation: int
    src_system: int
    src_component: int

    @classmethod
    def from_long(cls, msg: Message) -> Command:
        return cls(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7),
                   None, msg.confirmation, msg.get_srcSystem(), msg.get_srcComponent())

    @classmethod
    def from_int(cls, msg: Message) -> Command:
        return cls(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z),
                   msg.frame, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def key(self) -> tuple[object, ...]:
        # NaN-safe identity of the parameters (NaN means "unused" for PX4-style senders).
        return (self.command, self.frame, tuple(None if math.isnan(p) else p for p in self.params))


class RecentCommands:
    """Each sender's (system, component) last result per state-changing command, for retries."""

    def __init__(self) -> None:
        self._last: dict[tuple[int, int, int], tuple[tuple[object, ...], int, float]] = {}

    def retried(self, cmd: Command, now_s: float) -> int | None:
        """The first answer if ``cmd`` is a retry of it within RETRY_WINDOW_S, else None."""
        if cmd.command not in STATEFUL_COMMANDS or cmd.confirmation <= 0:
            return None
        recent = self._last.get((cmd.src_system, cmd.src_component, cmd.command))
        if recent is None or recent[0] != cmd.key() or now_s - recent[2] > RETRY_WINDOW_S:
            return None
        return recent[1]

    def remember(self, cmd: Command, result: int, now_s: float) -> None:
        if cmd.command in STATEFUL_COMMANDS:
            self._last[(cmd.src_system, cmd.src_component, cmd.command)] = (cmd.key(), result, now_s)


def message_id(value: float) -> int | None:
    """A command parameter that names a message id (a whole, non-negative number), else None."""
    if not math.isfinite(value) or value < 0 or value != int(value):
        return None
    return int(value)


class CommandSet:
    """ArduCopter's command handlers (the dispatch table ``handlers``). ``build(msg_id, now_s)``
    makes a message of the vehicle's now; ``known``: the ids it can build (the builders)."""

    def __init__(self, vehicle: CommandedVehicle, build: Build, known: Container[int]) -> None:
        self.vehicle = vehicle
        self._build = build
        self._known = known
        self.handlers: dict[int, Handler] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            M.MAV_CMD_DO_SET_MODE: self.do_set_mode,
            M.MAV_CMD_NAV_TAKEOFF: self.nav_takeoff,
            M.MAV_CMD_NAV_LAND: self.mode_command(Mode.LAND),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self.mode_command(Mode.RTL),
            M.MAV_CMD_NAV_LOITER_UNLIM: self.mode_command(Mode.LOITER),
            M.MAV_CMD_MISSION_START: self.mission_start,
            M.MAV_CMD_REQUEST_MESSAGE: self.request_message,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self.get_message_interval,
            M.MAV_CMD_GET_HOME_POSITION: self.get_home_position,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self.request_autopilot_capabilities,
            M.MAV_CMD_REQUEST_PROTOCOL_VERSION: self.failed,   # as ArduPilot: no PROTOCOL_VERSION
        }

    def handle(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        """Run ``cmd`` (``schedule``: the asker's streams); UNSUPPORTED without a handler."""
        handler = self.handlers.get(cmd.command)
        if handler is None:
            return M.MAV_RESULT_UNSUPPORTED, []
        return handler(cmd, schedule, now_s)

    # --- the vehicle's commands --------------------------------------------------------------
    def failed(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        return M.MAV_RESULT_FAILED, []

    def arm_disarm(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        p1, p2 = cmd.params[0], cmd.params[1]
        if p1 == 1:
            return self.vehicle.arm(force=p2 in (FORCE_ARM, FORCE_ARM_DISARM)), []
        if p1 == 0:
            return self.vehicle.disarm(force=p2 == FORCE_ARM_DISARM), []
        return M.MAV_RESULT_UNSUPPORTED, []

    def do_set_mode(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        base_mode, custom_mode = cmd.params[0], cmd.params[1]
        if not (math.isfinite(base_mode) and math.isfinite(custom_mode)) or custom_mode < 0:
            return M.MAV_RESULT_DENIED, []
        if not int(base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return M.MAV_RESULT_DENIED, []
        return self.vehicle.set_mode(int(custom_mode)), []

    def nav_takeoff(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        # COMMAND_LONG is read as COMMAND_INT in GLOBAL_RELATIVE_ALT; param7/z = m above home.
        if cmd.frame is not None and cmd.frame != M.MAV_FRAME_GLOBAL_RELATIVE_ALT:
            return M.MAV_RESULT_DENIED, []
        alt_m = cmd.params[6]
        if not math.isfinite(alt_m):
            return M.MAV_RESULT_DENIED, []
        return self.vehicle.takeoff(alt_m), []

    def mission_start(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        # ArduCopter ignores first/last item (params 1, 2): the mission starts or resumes.
        if not isinstance(self.vehicle, MissionVehicle):
            return M.MAV_RESULT_UNSUPPORTED, []
        return self.vehicle.mission_start(), []

    def mode_command(self, mode: Mode) -> Handler:
        def handler(cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
            ok = self.vehicle.set_mode(mode) == M.MAV_RESULT_ACCEPTED
            return (M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_FAILED), []
        return handler

    # --- the link's commands -----------------------------------------------------------------
    def request_message(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        msg_id = message_id(cmd.params[0])
        if msg_id is None or msg_id not in self._known:
            return M.MAV_RESULT_FAILED, []
        msg = self._build(msg_id, now_s)
        return M.MAV_RESULT_ACCEPTED, [msg] if msg is not None else []

    def set_message_interval(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        msg_id = message_id(cmd.params[0])
        interval_us = cmd.params[1]
        if msg_id is None or msg_id not in self._known or cmd.params[2] != 0 or not math.isfinite(interval_us):
            return M.MAV_RESULT_DENIED, []
        schedule.set_interval(msg_id, interval_from_request_us(interval_us), now_s)
        return M.MAV_RESULT_ACCEPTED, []

    def get_message_interval(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        msg_id = message_id(cmd.params[0])
        if msg_id is None or msg_id not in self._known:
            return M.MAV_RESULT_DENIED, []
        interval_s = schedule.interval_s(msg_id)
        interval_us = -1 if interval_s == math.inf else round(interval_s * 1e6)
        return M.MAV_RESULT_ACCEPTED, [M.MAVLink_message_interval_message(msg_id, interval_us)]

    def get_home_position(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        if self._build(M.MAVLINK_MSG_ID_HOME_POSITION, now_s) is None:
            return M.MAV_RESULT_FAILED, []   # ArduPilot: no home yet
        return M.MAV_RESULT_ACCEPTED, [self._build(M.MAVLINK_MSG_ID_HOME_POSITION, now_s),
                                       self._build(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, now_s)]

    def request_autopilot_capabilities(self, cmd: Command, schedule: StreamSchedule, now_s: float) -> Reply:
        if cmd.params[0] != 1:   # ArduPilot: param1 must be 1, else FAILED
            return M.MAV_RESULT_FAILED, []
        return M.MAV_RESULT_ACCEPTED, [self._build(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now_s)]
