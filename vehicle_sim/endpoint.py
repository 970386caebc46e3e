"""The vehicle's MAVLink 2 endpoint, shaped like ArduCopter's GCS_MAVLINK — without IO.

``Endpoint(vehicle, sysid, outputs=...)`` is a state machine: feed it datagrams with
``receive(data, addr, now_s)`` and call ``tick(now_s)`` after the vehicle's steps; both return
``[(bytes, addr), ...]`` to send. ``now_s`` is sim time (the vehicle's ``time_s``), so every
rate scales with ``--speedup``. The UDP shell is :mod:`vehicle_sim.udp`.

Peers: the configured outputs (stream-rate channel 0, SR0_*) plus every address that has sent
us a valid packet (channels 1–3 in order of arrival, SR1_*–SR3_*). Telemetry, HEARTBEAT and
STATUSTEXT go to every peer at that peer's rates; replies (COMMAND_ACK, PARAM_VALUE for a
read, requested messages, TIMESYNC, mission and FTP answers) go to the asker only.

Parsing (:mod:`vehicle_sim.inbound`, the receive path): one pymavlink parser per peer address
(:mod:`vehicle_sim.peers`) with robust parsing; each UDP datagram is framed on its own (a
partial packet at its end is dropped, never glued to the next one); a datagram that is exactly
one frame (the usual case) goes straight to the parser's ``decode``.
Framing out: :class:`~mavwire.framing.Framer` (pymavlink's bytes, without its per-frame objects).
BAD_DATA, parser exceptions and handler exceptions are counted in ``stats``, never raised, and
logged (module logger; at most one line per kind per 5 s of wall time, with the count since the
last line; a handler's traceback at DEBUG).
Messages whose target_system is neither 0 nor ours, or whose target_component is neither 0
nor 1, are ignored. Each peer has its own sequence counter, as each ArduPilot channel does.

Other systems: every GLOBAL_POSITION_INT and FOLLOW_TARGET not from our own sysid goes to
``vehicle.follow_target`` (FOLLOW mode's leader estimate, §4.3), as ArduCopter passes every
message to AP_Follow.

Signing (``signing=Signing(key)``, :mod:`mavwire`, shared with the gcs): every packet we send is signed
(link_id = the peer's channel); incoming unsigned packets (RADIO_STATUS and RADIO excepted),
badly signed ones and replays are dropped and counted, and never make an address a peer.
SETUP_SIGNING is handled like ArduPilot: refused while armed, an all-zero key with timestamp 0
turns signing off, any other key (and timestamp) applies to every peer at once.

The vehicle is anything with the :class:`EndpointVehicle` protocol's methods (what the endpoint
needs of it, no more); :class:`~vehicle_sim.vehicle.Vehicle` is one.

Behaviour follows shared/reference/mavlink-autopilots.md §1, §2 and §7; the message dispatch
table below and the command table (:mod:`vehicle_sim.commands`) are the whole of it; the
mission protocol is :mod:`vehicle_sim.missionproto` (on the vehicle's mission store, if it flies
missions: :class:`~vehicle_sim.commands.MissionVehicle`; what the mission itself sends,
MISSION_CURRENT and MISSION_ITEM_REACHED, goes to every peer), FTP :mod:`vehicle_sim.ftp`.
"""

from __future__ import annotations

import logging
import math
import struct
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields
from typing import Protocol, runtime_checkable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire import KEY_LEN, Signing
from mavwire.framing import Framer
from mavwire.header import frame_length, message_id
from vehicle_sim import ftp, inbound, messages, missionproto
from vehicle_sim.autopilot import Estimate
from vehicle_sim.commands import Command, CommandedVehicle, CommandSet, MissionVehicle, PilotedVehicle, RecentCommands
from vehicle_sim.messages import BUILDERS, Builder, Context, Message
from vehicle_sim.paramproto import ALL_PEERS, ParamProtocol
from vehicle_sim.params import ParamStore
from vehicle_sim.peers import Addr, Datagrams, Peer, Peers
from vehicle_sim.ratelog import RateLimitedLog
from vehicle_sim.setpoint import GuidedCommand, Stop, decode_local_ned
from vehicle_sim.streams import EPS_S, StreamSchedule, group_rates_from_params
from vehicle_sim.telemetry import Telemetry

logger = logging.getLogger(__name__)

M = mavlink2

COMPONENT_ID = M.MAV_COMP_ID_AUTOPILOT1

# Messages that are never answered (no ACK, no reply, no STATUSTEXT of their own): the process
# loop may handle them at its next wake-up, at the sim time they arrived (pacer.Runner).
DEFERRABLE = frozenset({M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
                        M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT, M.MAVLINK_MSG_ID_HEARTBEAT,
                        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_FOLLOW_TARGET})


@runtime_checkable
class EndpointVehicle(CommandedVehicle, Protocol):
    """What the endpoint needs of a vehicle: its parameters, a telemetry snapshot (and the state
    estimate alone, for setpoints relative to the vehicle), its queued STATUSTEXTs, and the
    commands a ground station can give (:class:`~vehicle_sim.commands.CommandedVehicle`: arm,
    disarm, set_mode, takeoff; results are MAV_RESULT_*)."""

    @property
    def params(self) -> ParamStore: ...

    @property
    def armed(self) -> bool: ...

    @property
    def estimate(self) -> Estimate: ...

    def telemetry(self) -> Telemetry: ...

    def pop_status_texts(self) -> list[tuple[int, str]]: ...

    def gcs_heartbeat(self, sysid: int) -> None: ...

    def guided_setpoint(self, cmd: GuidedCommand | Stop) -> None: ...

    def follow_target(self, sysid: int, lat_deg: float, lon_deg: float, alt_msl_m: float, vn_m_s: float,
                      ve_m_s: float, vd_m_s: float, hdg_rad: float | None, now_s: float,
                      rel_alt_m: float | None = None) -> None: ...


@dataclass(slots=True)
class EndpointStats:
    rx_datagrams: int = 0
    rx_bytes: int = 0
    rx_packets: int = 0          # valid MAVLink packets
    bad_data: int = 0            # BAD_DATA from robust parsing (CRC, prefix, unknown id …)
    parse_errors: int = 0        # exceptions from the parser (parser reset)
    truncated: int = 0           # datagrams ending in a partial packet
    ignored_target: int = 0      # addressed to another system or component
    unhandled: int = 0           # no handler for this message type
    handler_errors: int = 0      # exceptions in a handler (a bug; tests assert 0)
    rx_unsigned: int = 0         # signing on: unsigned packets dropped
    rx_bad_signature: int = 0    # signing on: wrong signature (wrong key, tampered)
    rx_replayed: int = 0         # signing on: timestamp not newer than the stream's (replay) or too old
    signing_setups: int = 0      # SETUP_SIGNING applied
    commands: int = 0
    command_retries: int = 0
    tx_packets: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class Endpoint:
    # What a personality (vehicle_sim.px4.endpoint) replaces: the message builders, the
    # parameter protocol, the command handlers, whether home is mission item 0, how STATUSTEXT
    # is framed and each channel's default streams.
    builders: dict[int, Builder] = BUILDERS
    param_protocol: Callable[[ParamStore], ParamProtocol] = ParamProtocol
    command_set: type[CommandSet] = CommandSet
    home_is_mission_item = True

    def __init__(self, vehicle: EndpointVehicle, sysid: int, outputs: Iterable[Addr] = (),
                 unix_epoch_s: float | None = None, signing: Signing | None = None,
                 signing_clock: Callable[[], float] = time.time,
                 log_clock: Callable[[], float] = time.monotonic) -> None:
        self.vehicle = vehicle
        # Dropped and failing packets: one log line per kind per 5 s of wall time (log_clock).
        self.drop_log = RateLimitedLog(logger, clock=log_clock)
        self.signing = signing
        self._signing_clock = signing_clock   # wall clock (unix s) for timestamps of a key set by SETUP_SIGNING
        self.sysid = sysid
        self.params = vehicle.params
        self.unix_epoch_s = unix_epoch_s
        self.stats = EndpointStats()
        self._framer = Framer(sysid, COMPONENT_ID)   # pymavlink's pack, byte for byte, for less
        self._builders: dict[int, Builder] = self.builders
        self._paramproto = self.param_protocol(self.params)
        self._params_version = self.params.version
        self._peers = Peers(self._new_schedule, self._paramproto.forget)
        self._out: list[tuple[Message, Peer | None]] = []
        self._recent = RecentCommands()
        self._commands = self.command_set(vehicle, self._build, self._builders)
        self._home_announced = False
        store = vehicle.missions.store if self.home_is_mission_item and isinstance(vehicle, MissionVehicle) else None
        self._missions: missionproto.MissionProtocol[Peer] = missionproto.MissionProtocol(
            store, lambda: self.vehicle.telemetry().home)
        for addr in outputs:
            self._peers.add(addr, channel=0, configured=True)

        self._messages: dict[int, Callable[[Message, Peer, float], None]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            M.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            M.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            M.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_set_position_target_local_ned,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_request_list,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_request_read,
            M.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self._on_ftp,
            M.MAVLINK_MSG_ID_MISSION_ACK: self._ignore,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION_REQUEST: self._on_autopilot_version_request,
            M.MAVLINK_MSG_ID_SETUP_SIGNING: self._on_setup_signing,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._on_global_position_int,
            M.MAVLINK_MSG_ID_FOLLOW_TARGET: self._on_follow_target,
        }
        if isinstance(vehicle, PilotedVehicle):
            self._messages[M.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE] = self._on_rc_override
            self._messages[M.MAVLINK_MSG_ID_MANUAL_CONTROL] = self._on_manual_control
        self._messages.update(dict.fromkeys(missionproto.MESSAGES, self._on_mission))

    # ================================================================== public API
    @property
    def peers(self) -> list[Addr]:
        return list(self._peers)

    def peer_schedule(self, addr: Addr) -> StreamSchedule:
        return self._peers[addr].schedule

    def receive(self, data: bytes, addr: Addr, now_s: float) -> Datagrams:
        """One datagram from ``addr``; returns the replies it causes."""
        st = self.stats
        st.rx_datagrams += 1
        st.rx_bytes += len(data)
        peer = self._peers.get(addr)
        parser = peer.parser if peer is not None else self._peers.stranger_parser(addr)
        log = self.drop_log
        for msg in inbound.frames(data, addr, parser, st, log):
            if self.signing is not None and not inbound.signed(msg, addr, self.signing, st, log):
                continue
            st.rx_packets += 1
            if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == COMPONENT_ID:
                continue  # our own packet looped back
            if peer is None:
                peer = self._peers.learn(addr, parser)
            peer.last_rx_s = now_s
            self._dispatch(msg, peer, now_s)
        return self._flush()

    def tick(self, now_s: float) -> Datagrams:
        """Telemetry, heartbeats, STATUSTEXT and paced parameter downloads due at ``now_s``."""
        if self.params.version != self._params_version:
            self._params_version = self.params.version
            for peer in self._peers.values():
                self._refresh_defaults(peer, now_s)
        self._queue_status_texts()
        self._announce_home(now_s)
        self._queue_mission(now_s)
        if self._paramproto.next_due_s() <= now_s:
            self._queue_params(self._paramproto.tick(now_s))
        cache: dict[int, Message | None] = {}
        snapshot: tuple[Telemetry, Context] | None = None   # built once, when the first message is due
        reached = now_s + EPS_S
        for peer in self._peers.values():
            if reached < peer.schedule.next_due_s():
                continue
            for msg_id in peer.schedule.due(now_s):
                if msg_id not in cache:
                    if snapshot is None:
                        snapshot = (self.vehicle.telemetry(), self._context(now_s))
                    cache[msg_id] = self._builders[msg_id](*snapshot)
                msg = cache[msg_id]
                if msg is not None:
                    self._out.append((msg, peer))
        return self._flush()

    def deferrable(self, data: bytes) -> bool:
        """True if ``data`` is exactly one MAVLink packet of a kind that is never answered
        (DEFERRABLE): handling it later, at the sim time it arrived, is the same to everyone."""
        size = frame_length(data)
        if size == 0 or size != len(data):
            return False
        return message_id(data) in DEFERRABLE

    def next_due_s(self) -> float:
        """Earliest sim time at which ``tick`` has scheduled work (STATUSTEXT excepted)."""
        t = min(self._paramproto.next_due_s(), self._missions.next_due_s())
        for p in self._peers.values():   # a plain loop: asked several times per wake-up
            d = p.schedule.next_due_s()
            if d < t:
                t = d
        return t

    # ================================================================== peers and output
    def _new_schedule(self, channel: int) -> StreamSchedule:
        """A new peer's stream schedule (ArduPilot: the channel's SRn_* groups)."""
        return StreamSchedule(group_rates_from_params(self.params, channel))

    def _refresh_defaults(self, peer: Peer, now_s: float) -> None:
        """The parameters changed: the channel's default rates may have."""
        peer.schedule.set_defaults(group_rates_from_params(self.params, peer.channel), now_s)

    def _statustext(self, severity: int, text: str) -> Message:
        return messages.statustext(severity, text)

    def _reply(self, msg: Message, peer: Peer) -> None:
        self._out.append((msg, peer))

    def _queue_params(self, items: list[tuple[Message, Addr | None]]) -> None:
        for msg, dest in items:
            if dest is ALL_PEERS:
                self._out.append((msg, ALL_PEERS))
            elif dest in self._peers:
                self._out.append((msg, self._peers[dest]))

    def _pack(self, msg: Message, peer: Peer) -> bytes:
        buf = self._framer.frame(msg, peer.seq, self.signing, peer.channel)
        peer.seq = (peer.seq + 1) & 0xFF
        return buf

    def _flush(self) -> Datagrams:
        out: Datagrams = []
        for msg, dest in self._out:
            if dest is ALL_PEERS:
                out.extend((self._pack(msg, p), p.addr) for p in self._peers.values())
            else:
                out.append((self._pack(msg, dest), dest.addr))
        self._out = []
        self.stats.tx_packets += len(out)
        return out

    def _context(self, now_s: float) -> Context:
        return Context(self.sysid, now_s, self.params, self.unix_epoch_s)

    def _build(self, msg_id: int, now_s: float) -> Message | None:
        return self._builders[msg_id](self.vehicle.telemetry(), self._context(now_s))

    # ================================================================== dispatch
    def _dispatch(self, msg: Message, peer: Peer, now_s: float) -> None:
        target_system = getattr(msg, "target_system", None)
        target_component = getattr(msg, "target_component", None)
        if (target_system is not None and target_system not in (0, self.sysid)) or (
                target_component is not None and target_component not in (0, COMPONENT_ID)):
            self.stats.ignored_target += 1
            self.drop_log.event("ignored_target", logging.DEBUG, "ignored %s for system %s component %s",
                                msg.get_type(), target_system, target_component)
            return
        handler = self._messages.get(msg.get_msgId())
        if handler is None:
            self.stats.unhandled += 1
            self.drop_log.event("unhandled", logging.DEBUG, "no handler for %s", msg.get_type())
            return
        try:
            handler(msg, peer, now_s)
        except Exception as e:
            self._handler_failed(msg.get_type(), peer, e)

    def _handler_failed(self, what: str, peer: Peer, e: Exception) -> None:
        """A handler raised (a bug): counted, logged (rate-limited), traceback at DEBUG."""
        self.stats.handler_errors += 1
        self.drop_log.event("handler_error", logging.ERROR, "handler for %s from %s raised %s: %s", what,
                            peer.addr, type(e).__name__, e)
        logger.debug("handler for %s from %s raised", what, peer.addr, exc_info=e)

    def _ignore(self, msg: Message, peer: Peer, now_s: float) -> None:
        pass

    def _on_heartbeat(self, msg: Message, peer: Peer, now_s: float) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self.vehicle.gcs_heartbeat(msg.get_srcSystem())

    def _on_set_mode(self, msg: Message, peer: Peer, now_s: float) -> None:
        # The SET_MODE message: same rules as DO_SET_MODE, but ArduPilot sends no ACK for it.
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.vehicle.set_mode(msg.custom_mode)

    def _on_set_position_target_local_ned(self, msg: Message, peer: Peer, now_s: float) -> None:
        self.vehicle.guided_setpoint(self._setpoint(msg))   # never ACKed

    def _setpoint(self, msg: Message) -> GuidedCommand | Stop:
        """A SET_POSITION_TARGET_LOCAL_NED decoded against the vehicle's state estimate."""
        est = self.vehicle.estimate   # what telemetry() would report, without building all of it
        return decode_local_ned(msg.coordinate_frame, msg.type_mask, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz),
                                (msg.afx, msg.afy, msg.afz), msg.yaw, msg.yaw_rate, (est.n_m, est.e_m, est.d_m),
                                est.yaw_rad)

    # --- FOLLOW mode: other systems' positions go to the vehicle (AP_Follow::handle_msg) ---
    def _on_global_position_int(self, msg: Message, peer: Peer, now_s: float) -> None:
        if msg.get_srcSystem() == self.sysid:
            return
        hdg = math.radians(msg.hdg / 100.0) if msg.hdg <= 36000 else None   # UINT16_MAX: unknown
        self.vehicle.follow_target(msg.get_srcSystem(), msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0,
                                   msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0, hdg, now_s,
                                   rel_alt_m=msg.relative_alt / 1000.0)

    def _on_follow_target(self, msg: Message, peer: Peer, now_s: float) -> None:
        caps = msg.est_capabilities
        if msg.get_srcSystem() == self.sysid or not caps & 1:   # bit 0: position, required
            return
        vn, ve, vd = msg.vel if caps & 2 else (0.0, 0.0, 0.0)
        hdg = None
        if caps & 8:   # bit 3: attitude quaternion (w, x, y, z)
            w, x, y, z = msg.attitude_q
            hdg = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        self.vehicle.follow_target(msg.get_srcSystem(), msg.lat / 1e7, msg.lon / 1e7, msg.alt,
                                   vn, ve, vd, hdg, now_s)

    # --- a pilot (vehicle_sim.pilot): never answered ---
    def _on_rc_override(self, msg: Message, peer: Peer, now_s: float) -> None:
        assert isinstance(self.vehicle, PilotedVehicle)
        self.vehicle.pilot.rc_override(msg.get_srcSystem(), (msg.chan1_raw, msg.chan2_raw, msg.chan3_raw,
                                                             msg.chan4_raw))

    def _on_manual_control(self, msg: Message, peer: Peer, now_s: float) -> None:
        assert isinstance(self.vehicle, PilotedVehicle)
        if msg.target in (0, self.sysid):
            self.vehicle.pilot.manual_control(msg.get_srcSystem(), msg.x, msg.y, msg.z, msg.r)

    def _on_param_request_list(self, msg: Message, peer: Peer, now_s: float) -> None:
        self._queue_params(self._paramproto.on_request_list(peer.addr, now_s))

    def _on_param_request_read(self, msg: Message, peer: Peer, now_s: float) -> None:
        self._queue_params(self._paramproto.on_request_read(msg, peer.addr))

    def _on_param_set(self, msg: Message, peer: Peer, now_s: float) -> None:
        self._queue_params(self._paramproto.on_set(msg, peer.addr))

    def _on_request_data_stream(self, msg: Message, peer: Peer, now_s: float) -> None:
        rate = msg.req_message_rate if msg.start_stop else 0
        peer.schedule.set_group(msg.req_stream_id, rate, now_s)

    def _on_timesync(self, msg: Message, peer: Peer, now_s: float) -> None:
        if msg.tc1 == 0:   # a request; tc1 != 0 would be a reply to a request of ours
            self._reply(M.MAVLink_timesync_message(int(now_s * 1e9), msg.ts1), peer)

    def _on_ftp(self, msg: Message, peer: Peer, now_s: float) -> None:
        reply = ftp.ftp_answer(msg)
        if reply is not None:
            self._reply(reply, peer)

    def _on_mission(self, msg: Message, peer: Peer, now_s: float) -> None:
        self._queue_status_texts()   # what came before goes first
        for reply, dest in self._missions.handle(msg, peer, now_s):
            self._out.append((reply, dest))

    def _queue_mission(self, now_s: float) -> None:
        """An upload's resent request or timeout; what the mission said (MISSION_CURRENT,
        MISSION_ITEM_REACHED) to every peer."""
        for reply, dest in self._missions.tick(now_s):
            self._out.append((reply, dest))
        if self._missions.store is not None and isinstance(self.vehicle, MissionVehicle):
            self._out.extend((msg, ALL_PEERS) for msg in self.vehicle.missions.pop_messages())

    def _on_autopilot_version_request(self, msg: Message, peer: Peer, now_s: float) -> None:
        self._reply(self._build(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now_s), peer)

    def _on_setup_signing(self, msg: Message, peer: Peer, now_s: float) -> None:
        # AP: GCS_Signing.cpp handle_setup_signing; no ACK either way. Never log the key.
        if self.vehicle.armed:
            self._reply(messages.statustext(M.MAV_SEVERITY_WARNING, "Won't setup signing when armed"), peer)
            return
        key = struct.pack(f"{KEY_LEN}B", *msg.secret_key)
        self.stats.signing_setups += 1
        if key == bytes(len(key)) and msg.initial_timestamp == 0:
            self.signing = None
        elif self.signing is not None and self.signing.same_key(key):
            self.signing.timestamp = max(self.signing.timestamp, msg.initial_timestamp)
        else:
            old = self.signing.timestamp if self.signing is not None else 0
            self.signing = Signing(key, clock=self._signing_clock, timestamp=max(old, msg.initial_timestamp))

    # ================================================================== commands
    def _on_command_long(self, msg: Message, peer: Peer, now_s: float) -> None:
        self._run_command(Command.from_long(msg), peer, now_s)

    def _on_command_int(self, msg: Message, peer: Peer, now_s: float) -> None:
        self._run_command(Command.from_int(msg), peer, now_s)

    def _run_command(self, cmd: Command, peer: Peer, now_s: float) -> None:
        """Exactly one COMMAND_ACK per command, to the sender; retries are idempotent."""
        self.stats.commands += 1
        followups: list[Message] = []
        retried = self._recent.retried(cmd, now_s)
        if retried is not None:
            self.stats.command_retries += 1
            result = retried
        else:
            try:
                result, followups = self._commands.handle(cmd, peer.schedule, now_s)
            except Exception as e:
                self._handler_failed(f"command {cmd.command}", peer, e)
                result, followups = M.MAV_RESULT_FAILED, []
            self._recent.remember(cmd, result, now_s)
        # What the command made the vehicle say (e.g. "Arm: Need Position Estimate") goes out just
        # before its COMMAND_ACK, so that a ground station has the reason when the ACK arrives.
        self._queue_status_texts()
        self._reply(M.MAVLink_command_ack_message(cmd.command, result, 0, 0, cmd.src_system, cmd.src_component), peer)
        for msg in followups:
            self._reply(msg, peer)

    def _queue_status_texts(self) -> None:
        for severity, text in self.vehicle.pop_status_texts():
            self._out.append((self._statustext(severity, text), ALL_PEERS))

    def _announce_home(self, now_s: float) -> None:
        """Once the EKF origin is set, HOME_POSITION and GPS_GLOBAL_ORIGIN to everyone, once
        (ArduPilot's send_home_all when home is first set)."""
        if self._home_announced:
            return
        home = self._build(M.MAVLINK_MSG_ID_HOME_POSITION, now_s)
        if home is None:
            return
        self._home_announced = True
        self._out.append((home, ALL_PEERS))
        self._out.append((self._build(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, now_s), ALL_PEERS))
