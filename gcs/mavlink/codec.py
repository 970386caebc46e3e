"""Per-peer MAVLink 2 codec: one parser and one sequence counter per peer, no IO.

A *peer* is one transport endpoint (a UDP address, a TCP connection, a serial port).
Each peer gets its own pymavlink parser, because the parser keeps framing state, and its
own outgoing sequence counter, so that every vehicle sees a gap-free ``seq`` from us
(the receiver's loss counter is per (sysid, compid) stream).

MAVLink 2 signing (``signing=Signing(key)``, :mod:`mavwire`'s, shared with vehicle_sim;
one state shared by all peers of a link manager):
outgoing packets are signed with the peer's ``link_id``; incoming unsigned (except RADIO_STATUS
and RADIO, as ArduPilot and MAVProxy accept), badly signed and replayed packets are dropped,
counted in ``stats`` and kept in ``rejects`` for the caller to report. The check is ours, not
pymavlink's: pymavlink records a stream's timestamp before it verifies the signature, so one
forged packet could lock a real sender out. The key never appears in a repr.

Every dropped packet is counted twice: in ``stats`` (totals since the codec was made) and in the
pending drops that ``pop_drops()`` hands to the caller (the link manager turns those into
rate-limited log lines). Drop kinds are ``gcs.mavlink.drops.DropKind``s.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import TypeAlias

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.drops import SIGNING_REJECTS, DropKind
from mavwire import Signing
from mavwire.fastdecode import decode_frame
from mavwire.framing import Framer
from mavwire.header import IFLAG_SIGNED, INCOMPAT_OFFSET, MAGIC_V2, MIN_FRAME_V2, frame_length

GCS_SYSTEM_ID = 255
"""QGC/Mission Planner convention; ArduPilot's MAV_GCS_SYSID defaults to it."""
GCS_COMPONENT_ID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190

SEQ_MODULO = 256

Message: TypeAlias = mavlink2.MAVLink_message
BAD_DATA_TYPE = "BAD_DATA"
_NOT_MESSAGES = (mavlink2.MAVLink_bad_data, mavlink2.MAVLink_unknown)  # what robust parsing makes of bad bytes


@dataclass(frozen=True)
class Drop:
    """Packets of one kind dropped since the caller last asked (``PeerCodec.pop_drops``)."""

    kind: DropKind
    count: int
    detail: str = ""  # about the last one, e.g. pymavlink's reason or the signing reject's message
    error: BaseException | None = None  # the last exception, for DropKind.DECODE_ERROR


@dataclass
class CodecStats:
    """Counters of one peer codec (bytes and packets, both directions)."""

    rx_bytes: int = 0
    rx_messages: int = 0
    rx_bad_data: int = 0
    tx_messages: int = 0
    tx_bytes: int = 0
    rx_unsigned: int = 0  # signing on: dropped, not signed
    rx_bad_signature: int = 0  # signing on: dropped, wrong key or tampered
    rx_replayed: int = 0  # signing on: dropped, timestamp not newer than its stream's
    # The parts of rx_bad_data:
    rx_bad_crc: int = 0
    rx_unknown_id: int = 0
    rx_truncated: int = 0
    rx_decode_errors: int = 0

    @property
    def rx_signing_rejects(self) -> int:
        return self.rx_unsigned + self.rx_bad_signature + self.rx_replayed


class PeerCodec:
    """Decode bytes from one peer; pack messages to it with our identity.

    ``decode`` never raises on malformed input: with robust parsing pymavlink turns bad
    CRCs and bad prefixes into ``BAD_DATA`` pseudo-messages and frames of message ids outside
    the dialect into ``UNKNOWN_<id>`` ones; all are dropped and counted in ``stats.rx_bad_data``
    (and by kind: ``rx_bad_crc``, ``rx_unknown_id``, ...) and in the pending ``pop_drops()``.
    """

    def __init__(self, *, src_system: int = GCS_SYSTEM_ID, src_component: int = GCS_COMPONENT_ID,
                 signing: Signing | None = None, link_id: int = 0) -> None:
        self.signing = signing
        self.link_id = link_id
        self.rejects: list[tuple[DropKind, Message]] = []  # signing rejects since the caller last cleared it
        self._rx = self._new_parser()
        self._tx = mavlink2.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
        self._framer = Framer(src_system, src_component)   # pymavlink's pack, byte for byte, for less
        self.stats = CodecStats()
        self._drops: dict[DropKind, Drop] = {}

    @staticmethod
    def _new_parser() -> mavlink2.MAVLink:
        rx = mavlink2.MAVLink(None)
        rx.robust_parsing = True
        return rx

    @property
    def src_system(self) -> int:
        return int(self._tx.srcSystem)

    @property
    def src_component(self) -> int:
        return int(self._tx.srcComponent)

    @property
    def next_seq(self) -> int:
        """The sequence number the next packed message will carry."""
        return int(self._tx.seq)

    @property
    def factory(self) -> mavlink2.MAVLink:
        """The pymavlink object whose ``*_encode`` methods build messages (never ``*_send``)."""
        return self._tx

    def reset_rx(self) -> None:
        """Forget a partly received packet (a byte stream reconnected: its bytes start afresh)."""
        self._rx = self._new_parser()

    @property
    def has_drops(self) -> bool:
        """Drops are waiting for ``pop_drops``."""
        return bool(self._drops)

    def pop_drops(self) -> list[Drop]:
        """The drops since the last call, one entry per kind (bounded: a handful of kinds)."""
        out = list(self._drops.values())
        self._drops.clear()
        return out

    def _drop(self, kind: DropKind, detail: str = "", error: BaseException | None = None) -> None:
        prev = self._drops.get(kind)
        self._drops[kind] = Drop(kind, 1 if prev is None else prev.count + 1, detail, error)

    def decode(self, data: bytes, *, datagram: bool = False) -> list[Message]:
        """Feed raw bytes; return the complete, valid messages they finish.

        ``datagram``: ``data`` is one whole datagram (UDP), so a packet cut short at its end is
        dropped as truncated instead of waiting for the next datagram to complete it.
        """
        stats = self.stats
        stats.rx_bytes += len(data)
        out: list[Message] = []
        try:
            parsed = self._frames(data) if datagram else None
            if parsed is None:
                parsed = self._rx.parse_buffer(data) or []
        except (mavlink2.MAVError, ValueError, IndexError, TypeError, struct.error) as exc:
            # Robust parsing should not raise; if a corner of pymavlink still does, the rest
            # of this chunk is lost but the parser carries on with the next one.
            stats.rx_bad_data += 1
            stats.rx_decode_errors += 1
            self._drop(DropKind.DECODE_ERROR, f"{type(exc).__name__}: {exc}", exc)
            self.reset_rx()
            return out
        signing = self.signing
        for msg in parsed:
            if isinstance(msg, _NOT_MESSAGES):
                self._drop_bad(msg)
                continue
            if signing is not None:
                reason = signing.check(msg)
                if reason is not None:
                    kind = SIGNING_REJECTS[reason]
                    if kind is DropKind.UNSIGNED:
                        stats.rx_unsigned += 1
                    elif kind is DropKind.BAD_SIGNATURE:
                        stats.rx_bad_signature += 1
                    else:
                        stats.rx_replayed += 1
                    self.rejects.append((kind, msg))
                    self._drop(kind, f"{msg.get_type()} from sysid {msg.get_srcSystem()}")
                    continue
            out.append(msg)
        stats.rx_messages += len(out)
        rx = self._rx
        if datagram and rx.buf and rx.buf_len() > 0:
            stats.rx_bad_data += 1
            stats.rx_truncated += 1
            self._drop(DropKind.TRUNCATED, f"{rx.buf_len()} bytes left at the end of a {len(data)}-byte datagram")
            self.reset_rx()
        return out

    def _drop_bad(self, msg: Message) -> None:
        """Count a BAD_DATA or UNKNOWN_<id> pseudo-message of pymavlink's."""
        stats = self.stats
        stats.rx_bad_data += 1
        if msg.get_type() == BAD_DATA_TYPE:
            why = str(getattr(msg, "reason", ""))
            if "CRC" in why:
                stats.rx_bad_crc += 1
                self._drop(DropKind.BAD_CRC, why)
            else:
                self._drop(DropKind.BAD_DATA, why)
        else:
            stats.rx_unknown_id += 1
            self._drop(DropKind.UNKNOWN_ID, f"{msg.get_type()} from sysid {msg.get_srcSystem()}")

    def _frames(self, data: bytes) -> list[Message] | None:
        """A datagram split into its MAVLink 2 frames by their length bytes (a vehicle may pack all
        the messages due at one instant into one datagram, as ArduPilot SITL does over UDP), each
        decoded without pymavlink's byte-stream parser (``mavwire.fastdecode``; a frame it
        cannot answer exactly, e.g. a bad CRC, goes to pymavlink's ``decode``): the same messages,
        bad-data reasons and counters as ``parse_buffer``. Whatever does not start with a complete
        MAVLink 2 frame with known flags (a MAVLink 1 frame, garbage, a frame cut short) is left to
        the parser from there on, as it would have parsed it. None: a stream's bytes are pending
        (the caller parses it all)."""
        rx = self._rx
        if rx.buf and rx.buf_len() != 0:
            return None
        n = len(data)
        out: list[Message] = []
        i = 0
        while n - i >= MIN_FRAME_V2 and data[i] == MAGIC_V2:
            if data[i + INCOMPAT_OFFSET] & ~IFLAG_SIGNED:
                break  # unknown flags: the parser's bad-data path says so
            size = frame_length(data, i)
            if i + size > n:
                break  # cut short: the parser keeps it, the caller drops it as truncated
            msg = decode_frame(data, i, size)
            if msg is None:
                buf = bytearray(data[i:i + size])
                try:
                    msg = rx.decode(buf)
                except mavlink2.MAVError as reason:
                    rx.total_receive_errors += 1
                    msg = mavlink2.MAVLink_bad_data(buf, reason.message)
            rx.total_packets_received += 1
            out.append(msg)
            i += size
        rx.total_bytes_received += i
        if i < n:
            out.extend(rx.parse_buffer(data[i:] if i else data) or ())
        return out

    def pack(self, msg: Message) -> bytes:
        """Serialise ``msg`` with our sysid/compid and the next sequence number."""
        buf = self._framer.frame(msg, self._tx.seq, self.signing, self.link_id)
        self._tx.seq = (self._tx.seq + 1) % SEQ_MODULO  # pack() does not advance seq
        self.stats.tx_messages += 1
        self.stats.tx_bytes += len(buf)
        return buf
