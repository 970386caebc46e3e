"""Per-peer MAVLink 2 codec: one parser and one sequence counter per peer, no IO.

A *peer* is one transport endpoint (a UDP address, a TCP connection, a serial port).
Each peer gets its own pymavlink parser, because the parser keeps framing state, and its
own outgoing sequence counter, so that every vehicle sees a gap-free ``seq`` from us
(the receiver's loss counter is per (sysid, compid) stream).
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

GCS_SYSTEM_ID = 255
"""QGC/Mission Planner convention; ArduPilot's MAV_GCS_SYSID defaults to it."""
GCS_COMPONENT_ID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190

SEQ_MODULO = 256

Message = mavlink2.MAVLink_message
BAD_DATA_TYPE = "BAD_DATA"


@dataclass
class CodecStats:
    """Counters of one peer codec (bytes and packets, both directions)."""

    rx_bytes: int = 0
    rx_messages: int = 0
    rx_bad_data: int = 0
    tx_messages: int = 0
    tx_bytes: int = 0


class PeerCodec:
    """Decode bytes from one peer; pack messages to it with our identity.

    ``decode`` never raises on malformed input: with robust parsing pymavlink turns bad
    CRCs, bad prefixes and unknown frames into ``BAD_DATA`` pseudo-messages; those are
    dropped and counted in ``stats.rx_bad_data``.
    """

    def __init__(self, *, src_system: int = GCS_SYSTEM_ID, src_component: int = GCS_COMPONENT_ID) -> None:
        self._rx = mavlink2.MAVLink(None)
        self._rx.robust_parsing = True
        self._tx = mavlink2.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
        self.stats = CodecStats()

    @property
    def src_system(self) -> int:
        return self._tx.srcSystem

    @property
    def src_component(self) -> int:
        return self._tx.srcComponent

    @property
    def next_seq(self) -> int:
        """The sequence number the next packed message will carry."""
        return self._tx.seq

    @property
    def factory(self) -> mavlink2.MAVLink:
        """The pymavlink object whose ``*_encode`` methods build messages (never ``*_send``)."""
        return self._tx

    def reset_rx(self) -> None:
        """Forget a partly received packet (a byte stream reconnected: its bytes start afresh)."""
        self._rx = mavlink2.MAVLink(None)
        self._rx.robust_parsing = True

    def decode(self, data: bytes) -> list[Message]:
        """Feed raw bytes; return the complete, valid messages they finish."""
        self.stats.rx_bytes += len(data)
        out: list[Message] = []
        try:
            parsed = self._rx.parse_buffer(data) or []
        except (mavlink2.MAVError, ValueError, IndexError, TypeError):
            # Robust parsing should not raise; if a corner of pymavlink still does, the rest
            # of this chunk is lost but the parser carries on with the next one.
            self.stats.rx_bad_data += 1
            return out
        for msg in parsed:
            if msg.get_type() == BAD_DATA_TYPE:
                self.stats.rx_bad_data += 1
                continue
            self.stats.rx_messages += 1
            out.append(msg)
        return out

    def pack(self, msg: Message) -> bytes:
        """Serialise ``msg`` with our sysid/compid and the next sequence number."""
        buf = bytes(msg.pack(self._tx))
        self._tx.seq = (self._tx.seq + 1) % SEQ_MODULO  # pack() does not advance seq
        self.stats.tx_messages += 1
        self.stats.tx_bytes += len(buf)
        return buf
