"""The ground station's MAVLink link core: many peers, many vehicles, no IO.

``LinkManager`` is fed ``(peer_id, bytes, now_s)`` by a transport shell and returns the
messages; ``tick(now_s)`` returns the ``(peer_id, bytes)`` datagrams that are due:

- vehicles are discovered from HEARTBEAT sent by compid 1 (MAV_COMP_ID_AUTOPILOT1), with
  QGC's rule: sysid 0 and types GCS/ONBOARD_CONTROLLER/GIMBAL/ADSB are not vehicles;
- the peer that last carried a vehicle's HEARTBEAT owns that sysid; everything addressed
  to the vehicle goes to that peer only (never broadcast); the source addresses are a bounded
  table (``gcs.mavlink.peers``);
- per-vehicle statistics: message rate, loss from per-(sysid, compid) sequence gaps, last
  heard, round-trip time from TIMESYNC;
- our own HEARTBEAT (MAV_TYPE_GCS / MAV_AUTOPILOT_INVALID) at 2 Hz to every endpoint and vehicle;
- stream requests (``gcs.mavlink.streams``): SET_MESSAGE_INTERVAL per message id, the message's
  REQUEST_DATA_STREAM group as a fallback, re-requested when stale; unused streams turned off;
- command transactions (``gcs.mavlink.commands``) routed through the owner peer;
- MAVLink 2 signing when ``LinkConfig.signing_key`` is set: everything sent is signed (one
  timestamp for all peers, link_id = the peer's index), incoming unsigned, badly signed and
  replayed packets are dropped and counted in the peer codec's stats, so such a vehicle is
  never discovered; the first drop of each kind per peer adds a line to ``pop_warnings()``;
- dropped and failing packets are logged, rate-limited (``gcs.mavlink.drops.DropLog``): codec
  rejects and exceptions raised by message handlers give at most one line per (peer, kind) per
  ``LinkConfig.drop_log_interval_s`` of ``now_s``, with the count since the previous line; the
  totals are in ``LinkManager.drop_log.totals``. A failing handler never stops the others.

``peer_id`` is whatever hashable value the shell uses for an endpoint (an address tuple,
a connection name).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, SEQ_MODULO, Message, PeerCodec
from gcs.mavlink.commands import (
    DEFAULT_IN_PROGRESS_TIMEOUT_S,
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_RETRY_INTERVAL_S,
    CommandQueue,
    CommandSpec,
    CommandTransaction,
)
from gcs.mavlink.drops import DROP_LOG_INTERVAL_S, DropKind, DropLog, PeerId
from gcs.mavlink.peers import PeerTable
from gcs.mavlink.streams import (
    DEFAULT_STREAMS,
    UNUSED_STREAMS,
    StreamRequester,
    StreamSpec,
    StreamState,
    streams_for,
)
from gcs.mavlink.timesync import Timesync
from mavwire import Signing

__all__ = [  # what the station and the tests import from here (the streams' and drops' own names too)
    "DEFAULT_STREAMS", "DROP_LOG_INTERVAL_S", "UNUSED_STREAMS", "LinkConfig", "LinkManager", "LinkStats",
    "Outgoing", "PeerId", "UnknownVehicleError", "Vehicle",
]

logger = logging.getLogger(__name__)

MAX_STRANGERS = 1024  # unconfigured sysids counted one by one (beyond: only the drop log counts them)

NOT_VEHICLE_TYPES = frozenset(
    {
        mavlink2.MAV_TYPE_GCS,
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink2.MAV_TYPE_GIMBAL,
        mavlink2.MAV_TYPE_ADSB,
    }
)
"""HEARTBEAT types that QGC does not treat as vehicles (MultiVehicleManager)."""


@dataclass(frozen=True)
class LinkConfig:
    own_system: int = GCS_SYSTEM_ID
    own_component: int = GCS_COMPONENT_ID
    # 2 Hz, not QGC's 1 Hz: an autopilot's GCS failsafe (ArduPilot FS_GCS_TIMEOUT, 5 s) counts
    # only our HEARTBEATs, and at 1 Hz four lost in a row on a 20 %-loss link (p = 0.0016 a
    # second) already make a gap over 5 s with a little jitter: a failsafe LAND in most 250 s
    # flights (measured: 5 of 5). At 2 Hz it takes nine (p = 5e-7).
    heartbeat_interval_s: float = 0.5
    heartbeat_timeout_s: float = 3.5  # QGC's comm-lost time
    timesync_interval_s: float = 1.0
    timesync_max_age_s: float = 10.0
    streams: tuple[StreamSpec, ...] = DEFAULT_STREAMS
    stream_stale_factor: float = 3.0
    stream_min_stale_s: float = 0.0
    stream_fallback_after: int = 2  # quiet periods after an ACCEPTED interval before trying the group
    stream_off_grace_s: float = 1.0  # an off stream's message this long after the request: ask again
    stream_off_attempts: int = 3  # requests in a row that did not stop a message: then it is left on
    rate_window_s: float = 2.0
    rtt_smoothing: float = 0.2
    signing_key: bytes | None = field(default=None, repr=False)  # 32 bytes: sign and verify (never printed)
    drop_log_interval_s: float = DROP_LOG_INTERVAL_S  # at most one log line per (peer, kind) this often
    # Discovery that cannot be flooded: only these sysids become vehicles (None: any, as QGC);
    # others are counted and logged, and get nothing back.
    vehicle_sysids: frozenset[int] | None = None
    max_peers: int = 256  # source addresses remembered at once (endpoints and vehicle owners are kept)
    # A live vehicle keeps its address: its packets from another source are dropped (a HEARTBEAT
    # relayed or spoofed from elsewhere cannot divert its setpoints); the address moves only once
    # the vehicle has been silent for heartbeat_timeout_s at the old one.
    keep_address_while_alive: bool = True



class Outgoing(NamedTuple):
    peer_id: PeerId
    data: bytes


class UnknownVehicleError(KeyError):
    def __init__(self, sysid: int) -> None:
        super().__init__(sysid)
        self.sysid = sysid

    def __str__(self) -> str:
        return f"no vehicle with sysid {self.sysid} has been heard"


@dataclass
class LinkStats:
    rx_messages: int = 0
    lost_messages: int = 0
    last_heard_s: float = -math.inf
    rtt_s: float | None = None
    rtt_smoothed_s: float | None = None
    _rx_times_s: deque[float] = field(default_factory=deque, repr=False)

    @property
    def loss_ratio(self) -> float:
        expected = self.rx_messages + self.lost_messages
        return self.lost_messages / expected if expected else 0.0

    def note_rtt(self, rtt_s: float, smoothing: float) -> None:
        """A measured round trip; the smoothed one follows it by ``smoothing`` (0..1) each time."""
        self.rtt_s = rtt_s
        prev = self.rtt_smoothed_s
        self.rtt_smoothed_s = rtt_s if prev is None else (1 - smoothing) * prev + smoothing * rtt_s

    def message_rate_hz(self, now_s: float, window_s: float) -> float:
        self._trim(now_s, window_s)
        return len(self._rx_times_s) / window_s

    def _record(self, now_s: float, window_s: float) -> None:
        self.rx_messages += 1
        self.last_heard_s = now_s
        self._rx_times_s.append(now_s)
        self._trim(now_s, window_s)

    def _trim(self, now_s: float, window_s: float) -> None:
        times = self._rx_times_s
        while times and times[0] <= now_s - window_s:
            times.popleft()


@dataclass
class Vehicle:
    """What the link knows about one vehicle (sysid)."""

    sysid: int
    peer_id: PeerId
    autopilot: int
    mav_type: int
    first_heard_s: float
    last_heartbeat_s: float
    heartbeat: Message
    stats: LinkStats = field(default_factory=LinkStats)
    streams: dict[int, StreamState] = field(default_factory=dict)
    message_interval_supported: bool | None = None  # learnt from SET_MESSAGE_INTERVAL answers
    latest: dict[str, Message] = field(default_factory=dict, repr=False)
    # Until then no stream can be stale (each one's last message only gets newer): the link's
    # 50 Hz tick skips the vehicle's streams. -inf: look at them on the next tick.
    streams_quiet_until_s: float = field(default=-math.inf, repr=False)

    def is_connected(self, now_s: float, timeout_s: float) -> bool:
        """Heard within ``timeout_s``: its HEARTBEAT or any other message. On a lossy radio a few
        HEARTBEATs in a row can be lost while 20 Hz telemetry still flows: that is not a lost link."""
        return now_s - max(self.last_heartbeat_s, self.stats.last_heard_s) <= timeout_s


class LinkManager:
    def __init__(self, config: LinkConfig | None = None, *, signing_clock: Callable[[], float] = time.time) -> None:
        self.config = cfg = config or LinkConfig()
        key = cfg.signing_key
        self.signing: Signing | None = None if key is None else Signing(key, clock=signing_clock)
        self._warnings: list[str] = []
        self._warned: set[tuple[PeerId, DropKind]] = set()
        self.drop_log = DropLog(cfg.drop_log_interval_s, logger)
        self.vehicles: dict[int, Vehicle] = {}
        self.commands = CommandQueue()
        self._peers = PeerTable(own_system=cfg.own_system, own_component=cfg.own_component, signing=self.signing,
                                max_peers=cfg.max_peers, owners=self._owners)
        self._codecs = self._peers.codecs  # the hot path's view of it
        self._streams = StreamRequester(cfg, self.submit_command, self._queue, lambda: self._now_s)
        self.strangers: dict[int, int] = {}  # unconfigured sysid -> HEARTBEATs (bounded)
        self._last_seq: dict[tuple[int, int], int] = {}
        # Messages are packed when drained, not when queued: the signing timestamp and the seq then
        # follow the order of sending even when the shell sends other messages (send_to) in between.
        self._outbox: list[tuple[PeerId, Message]] = []
        self._next_heartbeat_s = -math.inf
        self._next_timesync_s = -math.inf
        self._timesync = Timesync(cfg.timesync_max_age_s)
        self._connected: set[int] = set()
        self._now_s = -math.inf
        self._handlers: dict[str, Callable[[PeerId, Message, float], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "TIMESYNC": self._on_timesync,
        }

    # -- peers --------------------------------------------------------------------------------
    def add_peer(self, peer_id: PeerId) -> PeerCodec:
        """Register an endpoint before hearing from it (e.g. ``udpout``); returns its codec.
        Registered endpoints are kept for good and get our HEARTBEAT."""
        return self._peers.add(peer_id, self._now_s)

    def _owners(self) -> set[PeerId]:
        return {v.peer_id for v in self.vehicles.values()}

    def accept_unsigned_from(self, peer_id: PeerId) -> None:
        """With signing on, take ``peer_id``'s packets without the signing check (an ``--out``
        station the operator trusts though it cannot sign: ``link.out_commands = "any"``)."""
        self._peers.accept_unsigned_from(peer_id)

    def signed_copy(self, msg: Message, via: PeerId) -> bytes:
        """``msg`` packed again and signed with our key on ``via``'s link id, keeping its source
        sysid/compid: what a trusted unsigned ``--out`` station sends, for signing vehicles.
        Without signing: ``msg``'s own bytes."""
        return self._peers.signed_copy(msg, via, self._now_s)

    def codec(self, peer_id: PeerId) -> PeerCodec:
        return self._codecs[peer_id]

    @property
    def peers(self) -> list[PeerId]:
        return list(self._codecs)

    @property
    def evicted_peers(self) -> int:
        """Source addresses forgotten to make room for others (a flood of them)."""
        return self._peers.evicted

    def pop_warnings(self) -> list[str]:
        """Lines for the operator since the last call (a signing mismatch, once per peer and kind)."""
        out, self._warnings = self._warnings, []
        return out

    def _note_rejects(self, peer_id: PeerId, codec: PeerCodec) -> None:
        for kind, msg in codec.rejects:
            if (peer_id, kind) in self._warned:
                continue
            self._warned.add((peer_id, kind))
            self._warnings.append(
                f"signing: dropping {kind} packets from {peer_id!r} (first: {msg.get_type()} from sysid "
                f"{msg.get_srcSystem()}); a vehicle there is ignored until it signs with our key")
        codec.rejects.clear()

    def note_drop(self, peer_id: PeerId, kind: DropKind, now_s: float, *, count: int = 1, detail: str = "",
                  error: BaseException | None = None, level: int | None = None) -> None:
        """Count a dropped or failing packet (or a shell's own failure, e.g. a message callback
        that raised) in the rate-limited drop log (``DropLog``)."""
        self.drop_log.note(peer_id, kind, now_s, count=count, detail=detail, error=error, level=level)

    # -- receive --------------------------------------------------------------------------------
    def receive(self, peer_id: PeerId, data: bytes, now_s: float, *, datagram: bool = False) -> list[Message]:
        """Decode ``data`` from ``peer_id``; update vehicles and statistics; return the messages.

        ``datagram``: ``data`` is one whole UDP datagram (a packet cut short is dropped). A handler
        that raises is logged and counted (``DropKind.HANDLER_ERROR``); the message is still returned.
        """
        self._now_s = now_s
        codec = self._peers.get(peer_id, now_s)
        msgs = codec.decode(data, datagram=datagram)
        if codec.rejects:
            self._note_rejects(peer_id, codec)
        if codec.has_drops:
            for drop in codec.pop_drops():
                self.drop_log.note(peer_id, drop.kind, now_s, count=drop.count, detail=drop.detail, error=drop.error)
        if not msgs:
            return msgs
        vehicles = self.vehicles
        keep_address = self.config.keep_address_while_alive
        handlers = self._handlers
        out: list[Message] = []
        for msg in msgs:
            header = msg.get_header()
            vehicle = vehicles.get(header.srcSystem)
            if vehicle is not None and vehicle.peer_id != peer_id and keep_address and not self._may_move(
                    vehicle, peer_id, msg, now_s):
                continue
            out.append(msg)
            mtype = msg.get_type()
            handler = handlers.get(mtype)
            try:
                if handler is not None:
                    handler(peer_id, msg, now_s)
                    vehicle = vehicles.get(header.srcSystem)  # a HEARTBEAT may have discovered it
                if vehicle is not None:
                    self._account(vehicle, header, mtype, msg, now_s)
                replies = self.commands.on_message(msg, now_s) if mtype == "COMMAND_ACK" else None
            except Exception as exc:
                self.note_drop(peer_id, DropKind.HANDLER_ERROR, now_s, error=exc,
                               detail=f"{mtype} from sysid {header.srcSystem}: {type(exc).__name__}: {exc}")
                continue
            if replies:
                for sysid, reply in replies:
                    self._queue(sysid, reply)
        return out

    def _may_move(self, vehicle: Vehicle, peer_id: PeerId, msg: Message, now_s: float) -> bool:
        """A live vehicle's packet from another source: False (dropped, counted, logged) unless
        the vehicle has been silent long enough at its address to move."""
        if not vehicle.is_connected(now_s, self.config.heartbeat_timeout_s):
            return True
        self.drop_log.note(peer_id, DropKind.CLAIM, now_s, detail=f"{msg.get_type()} as sysid {vehicle.sysid}, "
                                                                  f"which is alive at {vehicle.peer_id!r}")
        return False

    def _account(self, vehicle: Vehicle, header: mavlink2.MAVLink_header, mtype: str, msg: Message,
                 now_s: float) -> None:
        """Sequence gaps, rate, last heard, latest message, stream freshness: only our vehicles'
        (spoofed sysids cannot grow these)."""
        seq = header.seq
        key = (header.srcSystem, header.srcComponent)
        last_seq = self._last_seq
        last = last_seq.get(key)
        if last is not None:
            vehicle.stats.lost_messages += (seq - last - 1) % SEQ_MODULO
        last_seq[key] = seq
        vehicle.stats._record(now_s, self.config.rate_window_s)
        vehicle.latest[mtype] = msg
        stream = vehicle.streams.get(header.msgId)
        if stream is not None and stream.heard(now_s):
            vehicle.streams_quiet_until_s = -math.inf  # an off stream still coming: the next tick looks at it

    def _on_heartbeat(self, peer_id: PeerId, msg: Message, now_s: float) -> None:
        sysid = msg.get_srcSystem()
        if sysid == 0 or msg.get_srcComponent() != mavlink2.MAV_COMP_ID_AUTOPILOT1 or msg.type in NOT_VEHICLE_TYPES:
            return
        allowed = self.config.vehicle_sysids
        if allowed is not None and sysid not in allowed:
            if sysid in self.strangers or len(self.strangers) < MAX_STRANGERS:
                self.strangers[sysid] = self.strangers.get(sysid, 0) + 1
            self.drop_log.note(peer_id, DropKind.NOT_OURS, now_s, detail=f"HEARTBEAT from sysid {sysid}, not a "
                                                                         "configured vehicle: ignored")
            return
        vehicle = self.vehicles.get(sysid)
        if vehicle is None:
            vehicle = Vehicle(sysid, peer_id, msg.autopilot, msg.type, now_s, now_s, msg)
            vehicle.streams = streams_for(self.config.streams, msg.autopilot)
            self.vehicles[sysid] = vehicle
        elif not vehicle.is_connected(now_s, self.config.heartbeat_timeout_s):
            self._streams.restart(vehicle)  # back after a link loss (maybe rebooted)
        vehicle.peer_id = peer_id
        vehicle.autopilot = msg.autopilot
        vehicle.mav_type = msg.type
        vehicle.heartbeat = msg
        vehicle.last_heartbeat_s = now_s
        self._connected.add(sysid)

    def _on_timesync(self, peer_id: PeerId, msg: Message, now_s: float) -> None:
        if self._timesync.is_request(msg):
            allowed = self.config.vehicle_sysids
            if allowed is not None and msg.get_srcSystem() not in allowed:
                return  # a stranger gets nothing back
            self._outbox.append((peer_id, self._timesync.answer(msg, now_s)))  # on the same peer
            return
        vehicle = self.vehicles.get(msg.get_srcSystem())
        rtt_s = self._timesync.round_trip_s(msg, now_s)
        if vehicle is not None and rtt_s is not None:
            vehicle.stats.note_rtt(rtt_s, self.config.rtt_smoothing)

    # -- send -------------------------------------------------------------------------------------
    def send_to(self, sysid: int, msg: Message) -> Outgoing:
        """Pack ``msg`` for the peer that owns ``sysid``. Raises ``UnknownVehicleError``."""
        vehicle = self.vehicles.get(sysid)
        if vehicle is None:
            raise UnknownVehicleError(sysid)
        return Outgoing(vehicle.peer_id, self._codecs[vehicle.peer_id].pack(msg))

    def submit_command(
        self,
        sysid: int,
        spec: CommandSpec,
        now_s: float,
        *,
        target_component: int = mavlink2.MAV_COMP_ID_AUTOPILOT1,
        retry_interval_s: float = DEFAULT_RETRY_INTERVAL_S,
        max_attempts: int = DEFAULT_MAX_ATTEMPTS,
        in_progress_timeout_s: float = DEFAULT_IN_PROGRESS_TIMEOUT_S,
    ) -> CommandTransaction:
        """Start a command transaction; its bytes come out of the next ``tick``/``data_to_send``."""
        if sysid not in self.vehicles:
            raise UnknownVehicleError(sysid)
        txn = CommandTransaction(sysid, spec, target_component=target_component, own_system=self.config.own_system,
                                 retry_interval_s=retry_interval_s, max_attempts=max_attempts,
                                 in_progress_timeout_s=in_progress_timeout_s)
        for target, msg in self.commands.submit(txn, now_s):
            self._queue(target, msg)
        return txn

    def data_to_send(self) -> list[Outgoing]:
        """Drain what ``receive``/``submit_command`` queued, without running timers."""
        out, self._outbox = self._outbox, []
        return [Outgoing(peer_id, self._codecs[peer_id].pack(msg)) for peer_id, msg in out]

    def tick(self, now_s: float) -> list[Outgoing]:
        """Run the timers (heartbeat, timesync, streams, command retries); return all due datagrams."""
        self._now_s = now_s
        cfg = self.config
        self._check_connections(now_s)
        if now_s >= self._next_heartbeat_s:
            # On a fixed grid (not "now + interval", which drifts late by up to a tick each time),
            # unless behind by a whole interval (the first one, a stalled loop): then from now.
            nxt = self._next_heartbeat_s + cfg.heartbeat_interval_s
            self._next_heartbeat_s = nxt if nxt > now_s else now_s + cfg.heartbeat_interval_s
            heartbeat = mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE, 3
            )
            # To our endpoints and vehicles only: a stranger's source gets nothing (no amplification).
            for peer_id in sorted(self._peers.pinned | self._owners(), key=repr):
                if peer_id in self._codecs:
                    self._outbox.append((peer_id, heartbeat))
        if now_s >= self._next_timesync_s and self._connected:
            self._next_timesync_s = now_s + cfg.timesync_interval_s
            self._send_timesync(now_s)
        for sysid in sorted(self._connected):
            self._streams.service(self.vehicles[sysid], now_s)
        for sysid, msg in self.commands.poll(now_s):
            self._queue(sysid, msg)
        self.drop_log.flush(now_s)
        return self.data_to_send()

    # -- queries ------------------------------------------------------------------------------------
    def vehicle(self, sysid: int) -> Vehicle:
        try:
            return self.vehicles[sysid]
        except KeyError:
            raise UnknownVehicleError(sysid) from None

    def forget_vehicle(self, sysid: int, reason: str = "vehicle forgotten") -> None:
        """Drop what the link knows of ``sysid`` (as after a ground station restart); its commands
        fail with ``reason``. A HEARTBEAT from it discovers it again."""
        self.vehicles.pop(sysid, None)
        self._connected.discard(sysid)
        self.commands.cancel_vehicle(sysid, reason)

    def is_connected(self, sysid: int, now_s: float) -> bool:
        vehicle = self.vehicles.get(sysid)
        return vehicle is not None and vehicle.is_connected(now_s, self.config.heartbeat_timeout_s)

    def message_rate_hz(self, sysid: int, now_s: float) -> float:
        return self.vehicle(sysid).stats.message_rate_hz(now_s, self.config.rate_window_s)

    # -- internals ----------------------------------------------------------------------------------
    def _queue(self, sysid: int, msg: Message) -> None:
        vehicle = self.vehicles.get(sysid)
        if vehicle is not None:
            self._outbox.append((vehicle.peer_id, msg))

    def _check_connections(self, now_s: float) -> None:
        for sysid in list(self._connected):
            vehicle = self.vehicles.get(sysid)  # None: removed from ``vehicles`` by its owner
            if vehicle is None or not vehicle.is_connected(now_s, self.config.heartbeat_timeout_s):
                self._connected.discard(sysid)
                self.commands.cancel_vehicle(sysid, "link lost (no HEARTBEAT)")

    def _send_timesync(self, now_s: float) -> None:
        request = self._timesync.request(now_s)
        for peer_id in sorted({self.vehicles[s].peer_id for s in self._connected}, key=repr):
            self._outbox.append((peer_id, request))
