"""The PX4 personality's MAVLink endpoint: :class:`~vehicle_sim.endpoint.Endpoint` with PX4's rules.

What changes from the ArduCopter endpoint (PX4: ``src/modules/mavlink/mavlink_receiver.cpp``,
``mavlink_parameters.cpp``, ``mavlink_main.cpp``, ``streams/STATUSTEXT.hpp``; commander for the
commands):
- nothing is sent or heard before PX4's MAVLink module starts (:mod:`vehicle_sim.px4.startup`);
- default streams are MAVLINK_MODE_NORMAL's rates (no SRn_* groups, REQUEST_DATA_STREAM is ignored;
  SET_MESSAGE_INTERVAL as usual);
- commands: the commander's handlers (:mod:`vehicle_sim.px4.commands`); refusals are
  TEMPORARILY_REJECTED with PX4's STATUSTEXT; DO_SET_MODE is ACKed twice (ACCEPTED at once, then
  the commander's result);
- COM_ARM_AUTH_REQ = 1 (no authorizer): each ARM answered TEMPORARILY_REJECTED 2 × COM_ARM_AUTH_TO
  later, one after the other, with "Arm auth: No response" (as measured);
- SET_POSITION_TARGET_LOCAL_NED: LOCAL_NED and BODY_NED only (else "SET_POSITION_TARGET_LOCAL_NED
  coordinate frame N unsupported"), no FORCE with acceleration, something to control; and
  SET_POSITION_TARGET_GLOBAL_INT as PX4 reads it (:mod:`vehicle_sim.px4.offboard`); every valid
  one is offboard proof of life, flown only in OFFBOARD (a position with a velocity: PX4's P loop
  around the velocity);
- STATUSTEXT: an id per text, chunks of 50, only while a ground station's HEARTBEAT is heard
  (``is_gcs_connected``; here: within 5 s), texts older than 5 s dropped;
- parameters: PX4's names, INT32 values encoded bytewise in the float field (as PX4's
  MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), no banner before a list;
- missions: an empty mission (PX4 has no home item 0).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Hashable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.commands import Command
from vehicle_sim.endpoint import Endpoint
from vehicle_sim.messages import Message
from vehicle_sim.paramproto import INDEX_NONE, ParamProtocol
from vehicle_sim.params import INT32
from vehicle_sim.peers import Datagrams, Peer
from vehicle_sim.px4 import messages as px4_messages
from vehicle_sim.px4.commands import Px4CommandSet
from vehicle_sim.px4.offboard import decode_global_int
from vehicle_sim.px4.startup import Stage
from vehicle_sim.px4.vehicle import Px4Vehicle
from vehicle_sim.setpoint import ACC_BITS, FORCE_SET, POS_BITS, VEL_BITS
from vehicle_sim.streams import StreamSchedule

M = mavlink2
STATUSTEXT_MAX_AGE_S = 5.0
DENIED = "Arming denied: Resolve system health failures first"
GCS_TIMEOUT_S = 5.0   # without a GCS HEARTBEAT for this long, texts are held (and dropped after 5 s)
PX4_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED)
_I32 = struct.Struct("<i")
_F32 = struct.Struct("<f")


def bytewise(value: float) -> float:
    """An INT32 parameter value as PX4 puts it on the wire: its 4 bytes read as a float."""
    return float(_F32.unpack(_I32.pack(int(value)))[0])


def from_bytewise(wire: float) -> int:
    return int(_I32.unpack(_F32.pack(wire))[0])


class Px4ParamProtocol(ParamProtocol):
    """PX4's parameter protocol: bytewise INT32, no banner, unknown names and type mismatches
    ignored (PX4 answers those with PARAM_ERROR, which pymavlink's dialect does not have)."""

    def value_message(self, name: str, index: int, reply_name: str | None = None) -> Message:
        d = self.store.definition(name)
        value = self.store[d.name]
        wire = bytewise(value) if d.ptype == INT32 else float(value)
        return M.MAVLink_param_value_message((reply_name or d.name).encode("ascii")[:16], wire, d.ptype,
                                             len(self.store), index)

    def on_request_read(self, msg: Message, asker: Hashable) -> list[tuple[Message, Hashable | None]]:
        """By name, PX4 answers with the parameter's own index (not 65535: measured)."""
        if msg.param_index == -1:
            name = msg.param_id
            if name not in self.store:
                return []
            return [(self.value_message(name, self.store.index_of(name)), asker)]
        return super().on_request_read(msg, asker)

    def on_request_list(self, asker: Hashable, now_s: float) -> list[tuple[Message, Hashable | None]]:
        super().on_request_list(asker, now_s)
        return []

    def on_set(self, msg: Message, asker: Hashable) -> list[tuple[Message, Hashable | None]]:
        name = msg.param_id
        if name not in self.store:
            return []
        d = self.store.definition(name)
        if msg.param_type != d.ptype:
            return []
        if d.ptype == INT32:
            msg.param_value = float(from_bytewise(msg.param_value))
        if d.readonly:
            return [(self.value_message(name, INDEX_NONE, reply_name=name), asker)]
        return super().on_set(msg, asker)


class Px4Endpoint(Endpoint):
    builders = px4_messages.BUILDERS
    param_protocol = Px4ParamProtocol
    command_set = Px4CommandSet
    home_is_mission_item = False   # PX4 has no home item 0: an empty mission

    def __init__(self, vehicle: Px4Vehicle, sysid: int, **kw: object) -> None:
        super().__init__(vehicle, sysid, **kw)  # type: ignore[arg-type]
        self.px4 = vehicle
        self._texts = px4_messages.StatusTexts()
        self._pending: list[tuple[float, int, str]] = []
        self._gcs_heard_s = -math.inf   # is_gcs_connected: a GCS HEARTBEAT within GCS_TIMEOUT_S
        self._scheduled: list[tuple[float, Message | None, tuple[int, str] | None, Peer]] = []
        self._arm_busy_until_s = -math.inf
        self._messages[M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED] = self._px4_setpoint
        self._messages[M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT] = self._px4_setpoint_global
        del self._messages[M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM]   # PX4 has no stream groups: ignored

    # --- start-up: PX4's MAVLink module is not running yet ----------------------------------
    def _mavlink_up(self) -> bool:
        return self.px4.stage >= Stage.MAVLINK

    def receive(self, data: bytes, addr: Hashable, now_s: float) -> Datagrams:
        if not self._mavlink_up():
            return []   # no socket yet: the datagram is lost
        return super().receive(data, addr, now_s)

    def tick(self, now_s: float) -> Datagrams:
        if not self._mavlink_up():
            self.px4.pop_status_texts()
            return []
        due = [x for x in self._scheduled if x[0] <= now_s + 1e-9]
        if due:
            self._scheduled = [x for x in self._scheduled if x[0] > now_s + 1e-9]
            for _t, msg, text, peer in due:
                if text is not None:
                    self.px4._say(text[0], text[1], tab=text[1].startswith("Arming"))
                    self._queue_status_texts()
                if msg is not None:
                    self._reply(msg, peer)
        return super().tick(now_s)

    def next_due_s(self) -> float:
        return min(super().next_due_s(), min((x[0] for x in self._scheduled), default=math.inf))

    # --- streams, texts, missions -------------------------------------------------------------
    def _new_schedule(self, channel: int) -> StreamSchedule:
        return StreamSchedule({}, fixed_defaults_s=px4_messages.DEFAULT_INTERVALS_S)

    def _refresh_defaults(self, peer: Peer, now_s: float) -> None:
        pass   # no stream-rate parameters

    def _queue_status_texts(self) -> None:
        now = self.px4.time_s
        self._pending += [(now, sev, text) for sev, text in self.vehicle.pop_status_texts()]
        if now - self._gcs_heard_s > GCS_TIMEOUT_S:
            self._pending = [x for x in self._pending if now - x[0] < STATUSTEXT_MAX_AGE_S]
            return
        for _t, severity, text in self._pending:
            for msg in self._texts.messages(severity, text):
                self._out.append((msg, None))
        self._pending = []

    def _statustext(self, severity: int, text: str) -> Message:
        return self._texts.messages(severity, text)[0]

    def _on_heartbeat(self, msg: Message, peer: Peer, now_s: float) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self._gcs_heard_s = self.px4.time_s
        super()._on_heartbeat(msg, peer, now_s)

    # --- setpoints ----------------------------------------------------------------------------
    def _px4_setpoint(self, msg: Message, peer: Peer, now_s: float) -> None:
        frame, mask = msg.coordinate_frame, msg.type_mask
        if frame not in PX4_FRAMES:
            self.px4._say(M.MAV_SEVERITY_CRITICAL,
                          f"SET_POSITION_TARGET_LOCAL_NED coordinate frame {frame} unsupported")
            return
        acc = (mask & ACC_BITS) != ACC_BITS
        if acc and mask & FORCE_SET:
            self.px4._say(M.MAV_SEVERITY_CRITICAL, "SET_POSITION_TARGET_LOCAL_NED force not supported")
            return
        if (mask & POS_BITS) == POS_BITS and (mask & VEL_BITS) == VEL_BITS and not acc:
            self.px4._say(M.MAV_SEVERITY_CRITICAL, "SET_POSITION_TARGET_LOCAL_NED invalid")
            return
        self.px4.guided_setpoint(self._setpoint(msg))

    def _px4_setpoint_global(self, msg: Message, peer: Peer, now_s: float) -> None:
        if not (msg.target_system in (0, self.sysid) and msg.target_component in (0, 1)):
            return
        cmd = decode_global_int(msg.coordinate_frame, msg.type_mask, msg.lat_int, msg.lon_int, msg.alt,
                                (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz), msg.yaw, msg.yaw_rate,
                                self.px4.inner.local_ned, self.px4.home.alt_msl_m)
        if isinstance(cmd, str):
            self.px4._say(M.MAV_SEVERITY_CRITICAL, cmd)
        elif cmd is not None:
            self.px4.guided_setpoint(cmd)

    # --- commands -----------------------------------------------------------------------------
    def _run_command(self, cmd: Command, peer: Peer, now_s: float) -> None:
        if (cmd.command == M.MAV_CMD_COMPONENT_ARM_DISARM and cmd.params[0] == 1
                and self.px4.params["COM_ARM_AUTH_REQ"] and not self.px4.armed and self.px4.can_arm()):
            self._arm_without_authorizer(cmd, peer, now_s)
            return
        self._run_mode_or_other(cmd, peer, now_s)

    def _arm_without_authorizer(self, cmd: Command, peer: Peer, now_s: float) -> None:
        """COM_ARM_AUTH_REQ with no authorizer, as measured on PX4 SITL: each arm (retries too, one
        after the other) waits COM_ARM_AUTH_TO, says "Arm auth: No response", waits again, says it
        again and is answered TEMPORARILY_REJECTED, then "Arming denied: Resolve system health
        failures first"."""
        self.stats.commands += 1
        t = self.px4.params["COM_ARM_AUTH_TO"]
        start = max(now_s, self._arm_busy_until_s)
        self._arm_busy_until_s = start + 2.0 * t
        crit = M.MAV_SEVERITY_CRITICAL
        ack = M.MAVLink_command_ack_message(cmd.command, M.MAV_RESULT_TEMPORARILY_REJECTED, 0, 0, cmd.src_system,
                                            cmd.src_component)
        self._scheduled += [(start + t, None, (crit, "Arm auth: No response"), peer),
                            (start + 2.0 * t, None, (crit, "Arm auth: No response"), peer),
                            (start + 2.0 * t, ack, None, peer),
                            (start + 2.0 * t + 0.05, None, (crit, DENIED), peer)]

    def _run_mode_or_other(self, cmd: Command, peer: Peer, now_s: float) -> None:
        """DO_SET_MODE is acknowledged twice, as PX4 does (measured): the MAVLink receiver ACCEPTs
        it at once (mavlink_receiver.cpp: DO_SET_MODE is published with ``send_ack`` left true),
        then the commander sends its own result (e.g. TEMPORARILY_REJECTED)."""
        if cmd.command == M.MAV_CMD_DO_SET_MODE:
            self._reply(M.MAVLink_command_ack_message(cmd.command, M.MAV_RESULT_ACCEPTED, 0, 0, cmd.src_system,
                                                      cmd.src_component), peer)
        super()._run_command(cmd, peer, now_s)
