"""The ground station's MAVLink link core: many peers, many vehicles, no IO.

``LinkManager`` is fed ``(peer_id, bytes, now_s)`` by a transport shell and returns the
messages; ``tick(now_s)`` returns the ``(peer_id, bytes)`` datagrams that are due:

- vehicles are discovered from HEARTBEAT sent by compid 1 (MAV_COMP_ID_AUTOPILOT1), with
  QGC's rule: sysid 0 and types GCS/ONBOARD_CONTROLLER/GIMBAL/ADSB are not vehicles;
- the peer that last carried a vehicle's HEARTBEAT owns that sysid; everything addressed
  to the vehicle goes to that peer only (never broadcast);
- per-vehicle statistics: message rate, loss from per-(sysid, compid) sequence gaps, last
  heard, round-trip time from TIMESYNC;
- our own HEARTBEAT (MAV_TYPE_GCS / MAV_AUTOPILOT_INVALID) at 1 Hz to every peer;
- stream requests: SET_MESSAGE_INTERVAL per message id, REQUEST_DATA_STREAM for the
  message's group if the vehicle refuses or does not answer, re-requested when a stream
  goes quiet for ``stream_stale_factor`` × its interval; a stream nobody here reads can be
  turned off (``StreamSpec(id, STREAM_OFF)``: SET_MESSAGE_INTERVAL −1, which ArduPilot and PX4
  both take as "stop sending"), asked again if it keeps coming (a rebooted vehicle, another
  station's REQUEST_DATA_STREAM), at most ``stream_off_attempts`` times in a row; there is no
  group fallback for it (a group request cannot stop one message of the group);
- command transactions (``gcs.mavlink.commands``) routed through the owner peer;
- MAVLink 2 signing when ``LinkConfig.signing_key`` is set: everything sent is signed (one
  timestamp for all peers, link_id = the peer's index), incoming unsigned, badly signed and
  replayed packets are dropped and counted in the peer codec's stats, so such a vehicle is
  never discovered; the first drop of each kind per peer adds a line to ``pop_warnings()``;
- dropped and failing packets are logged, rate-limited (``DropLog``): codec rejects (bad CRC,
  bad data, unknown message id, truncated datagram, decode error, signing rejects) and
  exceptions raised by message handlers give at most one line per (peer, kind) per
  ``LinkConfig.drop_log_interval_s`` of ``now_s``, with the count since the previous line; the
  totals are in ``LinkManager.drop_log.totals``. A failing handler never stops the others.

``peer_id`` is whatever hashable value the shell uses for an endpoint (an address tuple,
a connection name).
"""

from __future__ import annotations

import enum
import functools
import itertools
import logging
import math
import time
from collections import Counter, OrderedDict, deque
from collections.abc import Callable, Hashable, Iterator
from dataclasses import dataclass, field
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.codec import (
    DROP_UNKNOWN_ID,
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    SEQ_MODULO,
    Message,
    PeerCodec,
)
from gcs.mavlink.commands import (
    DEFAULT_IN_PROGRESS_TIMEOUT_S,
    DEFAULT_MAX_ATTEMPTS,
    DEFAULT_RETRY_INTERVAL_S,
    CommandQueue,
    CommandSpec,
    CommandTransaction,
)
from mavsign import Signing
from mavsign.framing import Framer

logger = logging.getLogger(__name__)

PeerId = Hashable

DROP_HANDLER_ERROR = "handler error"  # a message handler (or a command's done callback) raised
DROP_NOT_OURS = "unconfigured sysid"  # a HEARTBEAT from a sysid that is not one of our vehicles
DROP_CLAIM = "address claim"  # a live vehicle's sysid from another source address
DROP_LOG_INTERVAL_S = 5.0
MAX_STRANGERS = 1024  # unconfigured sysids counted one by one (beyond: only the drop log counts them)
DROP_LOG_LEVELS: dict[str, int] = {DROP_UNKNOWN_ID: logging.INFO, DROP_HANDLER_ERROR: logging.ERROR}
"""Log level of a drop-log line by kind (``note(level=...)`` overrides it); WARNING for the others."""

US_PER_S = 1_000_000
NS_PER_S = 1_000_000_000

NOT_VEHICLE_TYPES = frozenset(
    {
        mavlink2.MAV_TYPE_GCS,
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink2.MAV_TYPE_GIMBAL,
        mavlink2.MAV_TYPE_ADSB,
    }
)
"""HEARTBEAT types that QGC does not treat as vehicles (MultiVehicleManager)."""

DATA_STREAM_OF_MESSAGE: dict[int, int] = {
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: mavlink2.MAV_DATA_STREAM_POSITION,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: mavlink2.MAV_DATA_STREAM_POSITION,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: mavlink2.MAV_DATA_STREAM_EXTRA1,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD: mavlink2.MAV_DATA_STREAM_EXTRA2,
    mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME: mavlink2.MAV_DATA_STREAM_EXTRA3,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: mavlink2.MAV_DATA_STREAM_EXTRA3,
    mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT: mavlink2.MAV_DATA_STREAM_EXTRA3,
}
"""ArduPilot's REQUEST_DATA_STREAM groups (GCS_Param.cpp); messages not listed have none."""


STREAM_OFF = -1
"""SET_MESSAGE_INTERVAL's interval for "stop sending it" (ArduPilot GCS_Common.cpp set_message_interval:
−1 → interval 0 = off; PX4 MavlinkReceiver::set_message_interval: interval < 0 → rate 0)."""


@dataclass(frozen=True)
class StreamSpec:
    msg_id: int
    interval_us: int  # STREAM_OFF: turn the message off
    autopilots: frozenset[int] | None = None  # only requested from these (None: from every vehicle)

    def wanted_from(self, autopilot: int) -> bool:
        return self.autopilots is None or autopilot in self.autopilots

    @property
    def off(self) -> bool:
        return self.interval_us < 0

    @property
    def interval_s(self) -> float:
        return self.interval_us / US_PER_S

    @property
    def rate_hz(self) -> float:
        return US_PER_S / self.interval_us

    @property
    def name(self) -> str:
        return str(mavlink2.mavlink_map[self.msg_id].msgname)


FORMATION_RATE_INTERVAL_US = 50_000  # 20 Hz
STATUS_RATE_INTERVAL_US = 1_000_000  # 1 Hz

DEFAULT_STREAMS: tuple[StreamSpec, ...] = (
    # formation frame (position, velocity, heading) and follower yaw for setpoint rotation
    StreamSpec(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, FORMATION_RATE_INTERVAL_US),
    StreamSpec(mavlink2.MAVLINK_MSG_ID_ATTITUDE, FORMATION_RATE_INTERVAL_US),
    # UI and mission: health, GPS fix, landed state, home (the formation's reference)
    StreamSpec(mavlink2.MAVLINK_MSG_ID_SYS_STATUS, STATUS_RATE_INTERVAL_US),
    StreamSpec(mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, STATUS_RATE_INTERVAL_US),
    StreamSpec(mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, STATUS_RATE_INTERVAL_US),
    StreamSpec(mavlink2.MAVLINK_MSG_ID_HOME_POSITION, STATUS_RATE_INTERVAL_US),
    # ArduPilot's position estimate (readiness to arm in GUIDED); PX4 does not send it
    StreamSpec(mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT, STATUS_RATE_INTERVAL_US,
               frozenset({mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA})),
)

UNUSED_STREAMS: tuple[StreamSpec, ...] = tuple(StreamSpec(msg_id, STREAM_OFF) for msg_id in (
    # What the autopilots' default stream rates send and nothing in the gcs reads (not the fleet,
    # the mission, the bus or the TUI; SYS_STATUS carries the battery): at 100 vehicles ~30 % of all
    # it receives. Turned off when no --out station (a QGC would want them) is served.
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD,
    mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS,
    mavlink2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
))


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


@dataclass
class _PendingDrops:
    count: int = 0
    level: int = logging.WARNING
    detail: str = ""
    error: BaseException | None = None


OTHER_SOURCES = "other sources"  # the DropLog key of peers beyond its cap (a flood of addresses)


class DropLog:
    """Rate-limited log lines for dropped or failing packets, keyed by (peer, kind). Sans-IO.

    ``note`` counts; a line is logged at once for the first of a (peer, kind), then at most once
    per ``interval_s`` of ``now_s``, saying how many there were since the previous line. Counts
    that wait when the traffic stops come out of ``flush(now_s)`` (the link calls it in ``tick``)
    once their interval has passed. A kind whose name ends in "error" is a failure (a handler or
    the parser raised), the others are dropped packets; a failure's traceback is attached when
    DEBUG is enabled. ``totals`` counts everything noted, logged or not.

    Bounded against a flood of source addresses: at most ``max_keys`` (peer, kind) pairs are
    tracked (the most recent); the rest count under ``(OTHER_SOURCES, kind)``; and at most
    ``max_lines`` lines are logged per ``interval_s`` in all: the lines over that budget are
    counted and said in one line when the interval has passed.
    """

    def __init__(self, interval_s: float = DROP_LOG_INTERVAL_S, log: logging.Logger = logger, *,
                 max_keys: int = 1024, max_lines: int = 20) -> None:
        self.interval_s = interval_s
        self.log = log
        self.max_keys = max_keys
        self.max_lines = max_lines
        self.totals: Counter[tuple[PeerId, str]] = Counter()
        self.lines = 0
        self.suppressed = 0  # lines not logged because of the budget, in all
        self._pending: dict[tuple[PeerId, str], _PendingDrops] = {}
        self._last_line_s: OrderedDict[tuple[PeerId, str], float] = OrderedDict()
        self._budget_since_s = -math.inf
        self._budget_used = 0
        self._budget_skipped = 0
        self._budget_skipped_keys: set[tuple[PeerId, str]] = set()

    def _key(self, peer_id: PeerId, kind: str) -> tuple[PeerId, str]:
        key = (peer_id, kind)
        if key in self._last_line_s or key in self._pending:
            return key
        if len(self._last_line_s) + len(self._pending) >= self.max_keys:
            return (OTHER_SOURCES, kind)
        return key

    def note(self, peer_id: PeerId, kind: str, now_s: float, *, count: int = 1, detail: str = "",
             error: BaseException | None = None, level: int | None = None) -> None:
        key = self._key(peer_id, kind)
        self.totals[key] += count
        pending = self._pending.get(key)
        if pending is None:
            pending = self._pending[key] = _PendingDrops(level=DROP_LOG_LEVELS.get(kind, logging.WARNING))
        pending.count += count
        if level is not None:
            pending.level = level
        pending.detail = detail or pending.detail
        pending.error = error or pending.error
        self._emit_if_due(key, now_s)

    def flush(self, now_s: float) -> None:
        """Log the waiting counts whose interval has passed (and forget the quiet peers' times)."""
        for key in list(self._pending):
            self._emit_if_due(key, now_s)
        self._spend(now_s, 0)
        while self._last_line_s:  # the oldest first: a line older than the interval changes nothing
            key, t = next(iter(self._last_line_s.items()))
            if now_s - t < self.interval_s or key in self._pending:
                break
            del self._last_line_s[key]
        if len(self.totals) > 4 * self.max_keys:  # fold the totals of forgotten sources
            for key in [k for k in self.totals if k not in self._last_line_s and k[0] != OTHER_SOURCES]:
                self.totals[(OTHER_SOURCES, key[1])] += self.totals.pop(key)

    def _spend(self, now_s: float, lines: int) -> bool:
        """Take ``lines`` from this interval's budget; False if over it. A new interval first says
        what the last one suppressed."""
        if now_s - self._budget_since_s >= self.interval_s:
            if self._budget_skipped:
                self.log.warning("drop log: %d more line%s suppressed in the last %.1f s (%d source/kind pairs; "
                                 "counted in the totals)", self._budget_skipped, "s" if self._budget_skipped != 1
                                 else "", now_s - self._budget_since_s, len(self._budget_skipped_keys))
                self.lines += 1
            self._budget_since_s, self._budget_used, self._budget_skipped = now_s, 0, 0
            self._budget_skipped_keys = set()
        if lines == 0:
            return True
        if self._budget_used + lines > self.max_lines:
            self._budget_skipped += lines
            self.suppressed += lines
            return False
        self._budget_used += lines
        return True

    def _emit_if_due(self, key: tuple[PeerId, str], now_s: float) -> None:
        last_s = self._last_line_s.get(key)
        if last_s is not None and last_s <= now_s < last_s + self.interval_s:
            return
        pending = self._pending.pop(key)
        self._last_line_s[key] = now_s
        self._last_line_s.move_to_end(key)
        if not self.log.isEnabledFor(pending.level):
            return
        if not self._spend(now_s, 1):
            self._budget_skipped_keys.add(key)
            return
        peer_id, kind = key
        n = pending.count
        if kind.endswith("error"):
            what = f"{n} failure{'s' if n != 1 else ''} on"
        else:
            what = f"{n} packet{'s' if n != 1 else ''} dropped from"
        since = "" if last_s is None else f" in the last {now_s - last_s:.1f} s"
        detail = f" (last: {pending.detail})" if pending.detail else ""
        exc_info = pending.error if pending.error is not None and self.log.isEnabledFor(logging.DEBUG) else None
        self.log.log(pending.level, "%s: %s %r%s%s", kind, what, peer_id, since, detail, exc_info=exc_info)
        self.lines += 1


class Outgoing(NamedTuple):
    peer_id: PeerId
    data: bytes


class UnknownVehicleError(KeyError):
    def __init__(self, sysid: int) -> None:
        super().__init__(sysid)
        self.sysid = sysid

    def __str__(self) -> str:
        return f"no vehicle with sysid {self.sysid} has been heard"


class StreamMethod(enum.Enum):
    MESSAGE_INTERVAL = "SET_MESSAGE_INTERVAL"
    DATA_STREAM = "REQUEST_DATA_STREAM"


class StreamStatus(enum.Enum):
    IDLE = "idle"  # to be requested at the next tick
    REQUESTING = "requesting"  # SET_MESSAGE_INTERVAL in flight
    WATCHING = "watching"  # requested; re-requested if it goes quiet


@dataclass
class StreamState:
    spec: StreamSpec
    method: StreamMethod = StreamMethod.MESSAGE_INTERVAL
    status: StreamStatus = StreamStatus.IDLE
    requested_at_s: float = -math.inf
    last_rx_s: float = -math.inf
    rx_count: int = 0
    request_count: int = 0
    quiet_periods: int = 0  # stale periods since the last message of this id
    off_attempts: int = 0  # an off stream: requests in a row that have not stopped it
    given_up: bool = False  # an off stream the vehicle refused (or kept sending): left alone

    @property
    def data_stream(self) -> int | None:
        return DATA_STREAM_OF_MESSAGE.get(self.spec.msg_id)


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
        self.config = config or LinkConfig()
        key = self.config.signing_key
        self.signing: Signing | None = None if key is None else Signing(key, clock=signing_clock)
        self._warnings: list[str] = []
        self._warned: set[tuple[PeerId, str]] = set()
        self.drop_log = DropLog(self.config.drop_log_interval_s)
        self.vehicles: dict[int, Vehicle] = {}
        self.commands = CommandQueue()
        self._codecs: dict[PeerId, PeerCodec] = {}
        self._pinned: set[PeerId] = set()  # endpoints registered by the shell: never evicted
        self._unsigned_ok: set[PeerId] = set()  # trusted peers whose packets skip the signing check
        # (sysid, compid) -> framer and sequence numbers for signed_copy
        self._forward: dict[tuple[int, int], tuple[Framer, Iterator[int]]] = {}
        self._peer_seen_s: dict[PeerId, float] = {}
        self._next_link_id = 0
        self.strangers: dict[int, int] = {}  # unconfigured sysid -> HEARTBEATs (bounded)
        self.evicted_peers = 0
        self._last_seq: dict[tuple[int, int], int] = {}
        # Messages are packed when drained, not when queued: the signing timestamp and the seq then
        # follow the order of sending even when the shell sends other messages (send_to) in between.
        self._outbox: list[tuple[PeerId, Message]] = []
        self._next_heartbeat_s = -math.inf
        self._next_timesync_s = -math.inf
        self._timesync_sent: dict[int, float] = {}  # ts1 ns -> sent at (s)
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
        self._pinned.add(peer_id)
        return self._peer(peer_id)

    def _peer(self, peer_id: PeerId) -> PeerCodec:
        codec = self._codecs.get(peer_id)
        if codec is None:
            if len(self._codecs) >= self.config.max_peers:
                self._evict_one()
            signing = None if peer_id in self._unsigned_ok else self.signing
            codec = PeerCodec(src_system=self.config.own_system, src_component=self.config.own_component,
                              signing=signing, link_id=self._next_link_id & 0xFF)
            self._next_link_id += 1
            self._codecs[peer_id] = codec
        self._peer_seen_s[peer_id] = self._now_s
        return codec

    def _owners(self) -> set[PeerId]:
        return {v.peer_id for v in self.vehicles.values()}

    def _evict_one(self) -> None:
        """Forget the least recently heard source that is neither an endpoint nor a vehicle's."""
        keep = self._pinned | self._owners()
        candidates = [p for p in self._codecs if p not in keep]
        if not candidates:
            return
        victim = min(candidates, key=lambda p: self._peer_seen_s.get(p, -math.inf))
        del self._codecs[victim]
        self._peer_seen_s.pop(victim, None)
        self.evicted_peers += 1

    def accept_unsigned_from(self, peer_id: PeerId) -> None:
        """With signing on, take ``peer_id``'s packets without the signing check (an ``--out``
        station the operator trusts though it cannot sign: ``link.out_commands = "any"``)."""
        self._unsigned_ok.add(peer_id)
        codec = self._codecs.get(peer_id)
        if codec is not None:
            codec.signing = None

    def signed_copy(self, msg: Message, via: PeerId) -> bytes:
        """``msg`` packed again and signed with our key on ``via``'s link id, keeping its source
        sysid/compid: what a trusted unsigned ``--out`` station sends, for signing vehicles.
        Without signing: ``msg``'s own bytes."""
        if self.signing is None:
            return bytes(msg.get_msgbuf())
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        fwd = self._forward.get(src)
        if fwd is None:
            if len(self._forward) >= 16:  # a handful of stations; never unbounded
                self._forward.clear()
            fwd = self._forward[src] = (Framer(*src), itertools.count())
        framer, seq = fwd
        return framer.frame(msg, next(seq), self.signing, self._peer(via).link_id)

    def codec(self, peer_id: PeerId) -> PeerCodec:
        return self._codecs[peer_id]

    @property
    def peers(self) -> list[PeerId]:
        return list(self._codecs)

    def pop_warnings(self) -> list[str]:
        """Lines for the operator since the last call (a signing mismatch, once per peer and kind)."""
        out, self._warnings = self._warnings, []
        return out

    def _note_rejects(self, peer_id: PeerId, codec: PeerCodec) -> None:
        for reason, msg in codec.rejects:
            if (peer_id, reason) in self._warned:
                continue
            self._warned.add((peer_id, reason))
            self._warnings.append(
                f"signing: dropping {reason} packets from {peer_id!r} (first: {msg.get_type()} from sysid "
                f"{msg.get_srcSystem()}); a vehicle there is ignored until it signs with our key")
        codec.rejects.clear()

    def note_drop(self, peer_id: PeerId, kind: str, now_s: float, *, count: int = 1, detail: str = "",
                  error: BaseException | None = None, level: int | None = None) -> None:
        """Count a dropped or failing packet (or a shell's own failure, e.g. a message callback
        that raised) in the rate-limited drop log (``DropLog``)."""
        self.drop_log.note(peer_id, kind, now_s, count=count, detail=detail, error=error, level=level)

    # -- receive --------------------------------------------------------------------------------
    def receive(self, peer_id: PeerId, data: bytes, now_s: float, *, datagram: bool = False) -> list[Message]:
        """Decode ``data`` from ``peer_id``; update vehicles and statistics; return the messages.

        ``datagram``: ``data`` is one whole UDP datagram (a packet cut short is dropped). A handler
        that raises is logged and counted (``DROP_HANDLER_ERROR``); the message is still returned.
        """
        self._now_s = now_s
        codec = self._peer(peer_id)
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
                self.note_drop(peer_id, DROP_HANDLER_ERROR, now_s, error=exc,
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
        self.drop_log.note(peer_id, DROP_CLAIM, now_s, detail=f"{msg.get_type()} as sysid {vehicle.sysid}, "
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
        if stream is not None:
            stream.last_rx_s = now_s
            stream.rx_count += 1
            stream.quiet_periods = 0
            if stream.spec.off and not stream.given_up:
                vehicle.streams_quiet_until_s = -math.inf  # still coming: the next tick looks at it

    def _on_heartbeat(self, peer_id: PeerId, msg: Message, now_s: float) -> None:
        sysid = msg.get_srcSystem()
        if sysid == 0 or msg.get_srcComponent() != mavlink2.MAV_COMP_ID_AUTOPILOT1 or msg.type in NOT_VEHICLE_TYPES:
            return
        allowed = self.config.vehicle_sysids
        if allowed is not None and sysid not in allowed:
            if sysid in self.strangers or len(self.strangers) < MAX_STRANGERS:
                self.strangers[sysid] = self.strangers.get(sysid, 0) + 1
            self.drop_log.note(peer_id, DROP_NOT_OURS, now_s, detail=f"HEARTBEAT from sysid {sysid}, not a "
                                                                      "configured vehicle: ignored")
            return
        vehicle = self.vehicles.get(sysid)
        if vehicle is None:
            vehicle = Vehicle(sysid, peer_id, msg.autopilot, msg.type, now_s, now_s, msg)
            vehicle.streams = {s.msg_id: StreamState(s) for s in self.config.streams if s.wanted_from(msg.autopilot)}
            self.vehicles[sysid] = vehicle
        elif not vehicle.is_connected(now_s, self.config.heartbeat_timeout_s):
            # Back after a link loss (maybe rebooted): ask for every stream again.
            for stream in vehicle.streams.values():
                stream.status = StreamStatus.IDLE
                stream.method = StreamMethod.MESSAGE_INTERVAL
                stream.off_attempts, stream.given_up = 0, False
            vehicle.streams_quiet_until_s = -math.inf
        vehicle.peer_id = peer_id
        vehicle.autopilot = msg.autopilot
        vehicle.mav_type = msg.type
        vehicle.heartbeat = msg
        vehicle.last_heartbeat_s = now_s
        self._connected.add(sysid)

    def _on_timesync(self, peer_id: PeerId, msg: Message, now_s: float) -> None:
        if msg.tc1 == 0:
            allowed = self.config.vehicle_sysids
            if allowed is not None and msg.get_srcSystem() not in allowed:
                return  # a stranger gets nothing back
            # A request from the vehicle (PX4 sends these): answer on the same peer.
            reply = mavlink2.MAVLink_timesync_message(_ns(now_s), msg.ts1)
            self._outbox.append((peer_id, reply))
            return
        if msg.ts1 not in self._timesync_sent:
            return  # a reply to somebody else's request
        vehicle = self.vehicles.get(msg.get_srcSystem())
        if vehicle is None:
            return
        rtt_s = now_s - msg.ts1 / NS_PER_S
        if rtt_s < 0:
            return
        stats = vehicle.stats
        stats.rtt_s = rtt_s
        alpha = self.config.rtt_smoothing
        stats.rtt_smoothed_s = (
            rtt_s if stats.rtt_smoothed_s is None else ((1 - alpha) * stats.rtt_smoothed_s + alpha * rtt_s)
        )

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
            for peer_id in sorted(self._pinned | self._owners(), key=repr):
                if peer_id in self._codecs:
                    self._outbox.append((peer_id, heartbeat))
        if now_s >= self._next_timesync_s and self._connected:
            self._next_timesync_s = now_s + cfg.timesync_interval_s
            self._send_timesync(now_s)
        for sysid in sorted(self._connected):
            self._service_streams(self.vehicles[sysid], now_s)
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
        cutoff_s = now_s - self.config.timesync_max_age_s
        self._timesync_sent = {ts: t for ts, t in self._timesync_sent.items() if t >= cutoff_s}
        ts1 = _ns(now_s)
        self._timesync_sent[ts1] = now_s
        request = mavlink2.MAVLink_timesync_message(0, ts1)
        for peer_id in sorted({self.vehicles[s].peer_id for s in self._connected}, key=repr):
            self._outbox.append((peer_id, request))

    def _service_streams(self, vehicle: Vehicle, now_s: float) -> None:
        if now_s <= vehicle.streams_quiet_until_s:
            return
        self._service_streams_now(vehicle, now_s)
        # Every stream watched: the next one can go stale only after its own staleness limit.
        cfg = self.config
        quiet = math.inf
        for stream in vehicle.streams.values():
            if stream.status is not StreamStatus.WATCHING:
                quiet = -math.inf
                break
            if stream.spec.off:
                if not stream.given_up and stream.last_rx_s > stream.requested_at_s + cfg.stream_off_grace_s:
                    quiet = -math.inf  # still heard well after the request: ask again
                    break
                continue  # otherwise only a message of it (``_account``) wakes it
            stale_s = max(cfg.stream_stale_factor * stream.spec.interval_s, cfg.stream_min_stale_s)
            quiet = min(quiet, max(stream.last_rx_s, stream.requested_at_s) + stale_s)
        vehicle.streams_quiet_until_s = quiet

    def _service_streams_now(self, vehicle: Vehicle, now_s: float) -> None:
        cfg = self.config
        group_rates_hz: dict[int, float] = {}
        # One SET_MESSAGE_INTERVAL in flight per vehicle (the ACK does not say which id).
        requesting = any(s.status is StreamStatus.REQUESTING for s in vehicle.streams.values())
        for stream in vehicle.streams.values():
            if stream.spec.off:
                requesting = self._service_off_stream(vehicle, stream, now_s, requesting)
                continue
            if stream.status is StreamStatus.WATCHING:
                stale_s = max(cfg.stream_stale_factor * stream.spec.interval_s, cfg.stream_min_stale_s)
                if now_s - max(stream.last_rx_s, stream.requested_at_s) <= stale_s:
                    continue
                stream.quiet_periods += 1
                if stream.method is StreamMethod.MESSAGE_INTERVAL and stream.quiet_periods >= cfg.stream_fallback_after:
                    self._fall_back(stream)
                stream.status = StreamStatus.IDLE
            if stream.status is not StreamStatus.IDLE:
                continue
            if stream.method is StreamMethod.MESSAGE_INTERVAL and vehicle.message_interval_supported is False:
                self._fall_back(stream)
            if stream.method is StreamMethod.MESSAGE_INTERVAL:
                if requesting:
                    continue
                requesting = True
                stream.request_count += 1
                stream.status = StreamStatus.REQUESTING
                spec = CommandSpec.make(
                    mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, stream.spec.msg_id, stream.spec.interval_us
                )
                txn = self.submit_command(vehicle.sysid, spec, now_s)
                txn.add_done_callback(functools.partial(self._on_interval_done, vehicle, stream))
            else:
                group = stream.data_stream
                assert group is not None
                stream.request_count += 1
                group_rates_hz[group] = max(group_rates_hz.get(group, 0.0), stream.spec.rate_hz)
                stream.status = StreamStatus.WATCHING
                stream.requested_at_s = now_s
        for group, rate_hz in sorted(group_rates_hz.items()):
            msg = mavlink2.MAVLink_request_data_stream_message(
                vehicle.sysid, mavlink2.MAV_COMP_ID_AUTOPILOT1, group, max(1, math.ceil(rate_hz)), 1
            )
            self._queue(vehicle.sysid, msg)

    def _service_off_stream(self, vehicle: Vehicle, stream: StreamState, now_s: float, requesting: bool) -> bool:
        """Ask (again) for an off stream to stop; returns whether a SET_MESSAGE_INTERVAL is in flight."""
        cfg = self.config
        if stream.given_up:
            return requesting
        if stream.status is StreamStatus.WATCHING:
            # A message of it after the request's grace: it is on again (a reboot, another station).
            if stream.last_rx_s <= stream.requested_at_s + cfg.stream_off_grace_s:
                return requesting  # silent since (or only what was under way when it was asked)
            if stream.off_attempts >= cfg.stream_off_attempts:
                stream.given_up = True  # it does not stop: leave it on rather than ask forever
                logger.info("vehicle %d: %s still streams after %d requests to stop it: left on",
                            vehicle.sysid, stream.spec.name, stream.off_attempts)
                return requesting
            stream.status = StreamStatus.IDLE
        if stream.status is not StreamStatus.IDLE or requesting:
            return requesting
        if vehicle.message_interval_supported is False:
            stream.given_up = True  # only groups work here, and a group cannot stop one message
            stream.status = StreamStatus.WATCHING
            return requesting
        stream.request_count += 1
        stream.off_attempts += 1
        stream.status = StreamStatus.REQUESTING
        spec = CommandSpec.make(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, stream.spec.msg_id, STREAM_OFF)
        txn = self.submit_command(vehicle.sysid, spec, now_s)
        txn.add_done_callback(functools.partial(self._on_interval_done, vehicle, stream))
        return True

    @staticmethod
    def _fall_back(stream: StreamState) -> None:
        if stream.data_stream is not None:
            stream.method = StreamMethod.DATA_STREAM

    def _on_interval_done(self, vehicle: Vehicle, stream: StreamState, txn: CommandTransaction) -> None:
        vehicle.streams_quiet_until_s = -math.inf
        stream.status = StreamStatus.WATCHING
        stream.requested_at_s = self._now_s
        if txn.accepted:
            vehicle.message_interval_supported = True
            return
        if stream.spec.off:
            stream.given_up = True  # refused or unanswered: it stays on (no group can stop it alone)
            return
        if txn.result in (None, mavlink2.MAV_RESULT_UNSUPPORTED) and not vehicle.message_interval_supported:
            # No answer or not implemented: every stream of this vehicle uses the groups.
            vehicle.message_interval_supported = False
        if stream.data_stream is not None:
            # UNSUPPORTED / DENIED / FAILED / no answer: fall back to the legacy group request now.
            self._fall_back(stream)
            stream.status = StreamStatus.IDLE


def _ns(now_s: float) -> int:
    return round(now_s * NS_PER_S)
