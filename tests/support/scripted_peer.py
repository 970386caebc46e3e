"""Scripted MAVLink vehicles for gcs unit tests: byte-level, fed ``now``, no sockets.

Not a simulator: no dynamics, only the protocol behaviour the gcs core depends on.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

REF_LAT_DEG = 47.397742
REF_LON_DEG = 8.545594
REF_ALT_M = 488.0


class ScriptedVehicle:
    """Common machinery: identity, parser, ACKs, TIMESYNC, message-interval streams."""

    autopilot = mavlink2.MAV_AUTOPILOT_GENERIC

    def __init__(self, sysid: int, *, mav_type: int = mavlink2.MAV_TYPE_QUADROTOR,
                 compid: int = mavlink2.MAV_COMP_ID_AUTOPILOT1) -> None:
        self.sysid = sysid
        self.mav_type = mav_type
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = mavlink2.MAVLink(None)
        self.rx.robust_parsing = True
        self.received: list[mavlink2.MAVLink_message] = []
        self.armed = False
        self.custom_mode = 0
        self.intervals_us: dict[int, int] = {}
        self._next_emit_s: dict[int, float] = {}
        self.silenced: set[int] = set()
        self.drop_acks = 0  # swallow this many commands without answering
        self.lose_acks = 0  # carry out this many commands but lose their ACKs (a lossy downlink)
        self.acks_sent: list[tuple[int, int]] = []
        self.announcements: list[tuple[int, str]] = []  # STATUSTEXTs to send unasked at the next tick

    # -- wire helpers --------------------------------------------------------------------------
    def pack(self, msg: mavlink2.MAVLink_message) -> bytes:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    @property
    def base_mode(self) -> int:
        mode = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        return mode | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)

    def heartbeat(self) -> bytes:
        return self.pack(self.mav.heartbeat_encode(self.mav_type, self.autopilot, self.base_mode,
                                                   self.custom_mode, mavlink2.MAV_STATE_STANDBY))

    def say(self, severity: int, text: str) -> None:
        """A STATUSTEXT sent with the answer to the command being handled."""
        self._said.append((severity, text))

    def received_of(self, msg_type: str) -> list[mavlink2.MAVLink_message]:
        return [m for m in self.received if m.get_type() == msg_type]

    # -- receive -------------------------------------------------------------------------------
    def receive(self, data: bytes, now_s: float) -> bytes:
        out = b""
        for msg in self.rx.parse_buffer(data) or []:
            if msg.get_type() == "BAD_DATA":
                continue
            self.received.append(msg)
            target = getattr(msg, "target_system", 0)
            if target not in (0, self.sysid):
                continue
            out += self.handle(msg, now_s)
        return out

    def handle(self, msg: mavlink2.MAVLink_message, now_s: float) -> bytes:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            if self.drop_acks > 0:
                self.drop_acks -= 1
                return b""
            self._said: list[tuple[int, str]] = []
            result = self.command(msg, now_s)
            # What the command made the vehicle say goes out first, as ArduPilot's "Arm: ..." does.
            said = b"".join(self.pack(self.mav.statustext_encode(sev, text.encode())) for sev, text in self._said)
            if result is None:
                return said
            if self.lose_acks > 0:
                self.lose_acks -= 1
                return said
            self.acks_sent.append((msg.command, result))
            ack = self.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
            return said + self.pack(ack)
        if kind == "TIMESYNC" and msg.tc1 == 0:
            return self.pack(self.mav.timesync_encode(int(now_s * 1e9) + 12345, msg.ts1))
        if kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            self.setpoint(msg, now_s)
        return b""

    def command(self, msg: mavlink2.MAVLink_message, now_s: float) -> int | None:
        if msg.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.set_message_interval(int(msg.param1), int(msg.param2))
        return mavlink2.MAV_RESULT_UNSUPPORTED

    def set_message_interval(self, msg_id: int, interval_us: int) -> int | None:
        self.intervals_us[msg_id] = interval_us
        self._next_emit_s.pop(msg_id, None)
        return mavlink2.MAV_RESULT_ACCEPTED

    def setpoint(self, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        pass

    # -- streams ---------------------------------------------------------------------------------
    def tick(self, now_s: float) -> bytes:
        out = b"".join(self.pack(self.mav.statustext_encode(sev, text.encode())) for sev, text in self.announcements)
        self.announcements = []
        for msg_id, interval_us in self.intervals_us.items():
            if interval_us <= 0 or msg_id in self.silenced:
                continue
            due = self._next_emit_s.get(msg_id, now_s)
            if now_s + 1e-9 >= due:
                self._next_emit_s[msg_id] = due + interval_us / 1e6
                out += self.pack(self.telemetry(msg_id, now_s))
        return out

    def telemetry(self, msg_id: int, now_s: float) -> mavlink2.MAVLink_message:
        t_ms = int(now_s * 1000)
        if msg_id == mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return self.mav.global_position_int_encode(t_ms, int(REF_LAT_DEG * 1e7), int(REF_LON_DEG * 1e7),
                                                       int(REF_ALT_M * 1000), 0, 0, 0, 0, 0)
        if msg_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
            return self.mav.attitude_encode(t_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if msg_id == mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return self.mav.extended_sys_state_encode(0, mavlink2.MAV_LANDED_STATE_ON_GROUND)
        if msg_id == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return self.mav.local_position_ned_encode(t_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if msg_id == mavlink2.MAVLINK_MSG_ID_VFR_HUD:
            return self.mav.vfr_hud_encode(0.0, 0.0, 0, 0, 0.0, 0.0)
        return self.mav.system_time_encode(0, t_ms)  # anything else: a small placeholder


class ArduPilotPeer(ScriptedVehicle):
    """ArduCopter-like: DO_SET_MODE needs the custom flag; takeoff needs GUIDED + armed."""

    autopilot = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA

    def __init__(self, sysid: int, *, interval_result: int | None = mavlink2.MAV_RESULT_ACCEPTED,
                 prearm_ok: bool = True) -> None:
        super().__init__(sysid)
        self.custom_mode = mavlink2.COPTER_MODE_STABILIZE
        self.interval_result = interval_result  # None = never answer SET_MESSAGE_INTERVAL
        self.prearm_ok = prearm_ok
        self.takeoff_alt_m: float | None = None
        self.data_streams: dict[int, int] = {}  # group -> rate Hz
        self.setpoints: list[mavlink2.MAVLink_message] = []

    def handle(self, msg: mavlink2.MAVLink_message, now_s: float) -> bytes:
        if msg.get_type() == "REQUEST_DATA_STREAM":
            self.data_streams[msg.req_stream_id] = msg.req_message_rate
            groups = {mavlink2.MAV_DATA_STREAM_POSITION: [mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT],
                      mavlink2.MAV_DATA_STREAM_EXTRA1: [mavlink2.MAVLINK_MSG_ID_ATTITUDE]}
            for msg_id in groups.get(msg.req_stream_id, []):
                super().set_message_interval(msg_id, int(1e6 / max(1, msg.req_message_rate)))
            return b""
        return super().handle(msg, now_s)

    def set_message_interval(self, msg_id: int, interval_us: int) -> int | None:
        if self.interval_result == mavlink2.MAV_RESULT_ACCEPTED:
            return super().set_message_interval(msg_id, interval_us)
        return self.interval_result

    def command(self, msg: mavlink2.MAVLink_message, now_s: float) -> int | None:
        cmd = msg.command
        if cmd == mavlink2.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mavlink2.MAV_RESULT_DENIED
            if int(msg.param2) not in mavlink2.enums["COPTER_MODE"]:
                return mavlink2.MAV_RESULT_FAILED
            self.custom_mode = int(msg.param2)
            return mavlink2.MAV_RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1:
                if not self.prearm_ok:
                    return mavlink2.MAV_RESULT_FAILED
                self.armed = True
            elif msg.param1 == 0:
                self.armed = False
            else:
                return mavlink2.MAV_RESULT_UNSUPPORTED
            return mavlink2.MAV_RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_NAV_TAKEOFF:
            takeoff_modes = (mavlink2.COPTER_MODE_GUIDED, mavlink2.COPTER_MODE_LOITER)
            if not self.armed or self.custom_mode not in takeoff_modes or not msg.param7 > 0:
                return mavlink2.MAV_RESULT_FAILED
            self.takeoff_alt_m = msg.param7
            return mavlink2.MAV_RESULT_ACCEPTED
        return super().command(msg, now_s)

    def setpoint(self, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        if self.custom_mode == mavlink2.COPTER_MODE_GUIDED:
            self.setpoints.append(msg)
