"""The endpoint's receive path: one UDP datagram → the MAVLink messages in it that count. Without IO.

Each datagram is framed on its own with its sender's pymavlink parser (robust parsing): a
datagram that is exactly one frame (the usual case: ArduPilot and ground stations put one frame
in each datagram) goes straight to the parser's ``decode``; anything else is parsed byte-wise and
a partial packet at its end is dropped, never glued to the next datagram (a packet never spans
UDP datagrams). Dropped and counted (``stats``) and logged (rate-limited, ``log``), never raised:
parser exceptions, partial packets, BAD_DATA (CRC, prefix, unknown id …) and, with signing on
(:mod:`mavwire`), unsigned packets (RADIO_STATUS and RADIO excepted), badly signed ones and
replays.
"""

from __future__ import annotations

import logging
from collections.abc import Hashable, Iterator
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire import BAD_SIGNATURE, UNSIGNED, Signing
from mavwire.fastdecode import decode_frame
from mavwire.header import frame_length
from vehicle_sim.messages import Message
from vehicle_sim.ratelog import RateLimitedLog

logger = logging.getLogger(__name__)   # tracebacks; the drops go to the endpoint's rate-limited ``log``


class RxCounts(Protocol):
    """The counters the receive path keeps (vehicle_sim.endpoint.EndpointStats has them)."""

    bad_data: int
    parse_errors: int
    truncated: int
    rx_unsigned: int
    rx_bad_signature: int
    rx_replayed: int


def drop_partial(parser: mavlink2.MAVLink) -> bool:
    """Discard bytes of an incomplete packet (UDP: a packet never spans datagrams)."""
    partial: bool = parser.buf_len() > 0
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink2.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False
    return partial


def one_frame(data: bytes) -> bool:
    """``data`` is exactly one MAVLink frame with no incompat flag but signing (what an autopilot
    and a ground station send: ArduPilot puts one frame in each UDP datagram)."""
    size = frame_length(data)
    return size > 0 and size == len(data) and (data[0] != mavlink2.PROTOCOL_MARKER_V2
                                               or not data[2] & ~mavlink2.MAVLINK_IFLAG_SIGNED)


def frames(data: bytes, addr: Hashable, parser: mavlink2.MAVLink, stats: RxCounts,
           log: RateLimitedLog) -> Iterator[Message]:
    """The well-formed messages of one datagram from ``addr``, one at a time (a generator: the
    caller handles each before the next is looked at, as pymavlink's own loop would)."""
    msgs = None
    if one_frame(data):   # the usual datagram: decoded directly, without pymavlink's byte-wise framing
        fast = decode_frame(data, 0, len(data)) if data[0] == mavlink2.PROTOCOL_MARKER_V2 else None
        if fast is not None:
            msgs = [fast]
        else:
            try:
                msgs = [parser.decode(bytearray(data))]
            except Exception:  # a bad CRC, signature …: the general path below gives the same verdict
                msgs = None
    if msgs is None:
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception as e:  # pymavlink can still raise on pathological input: never let it out
            stats.parse_errors += 1
            log.event("parse_error", logging.WARNING, "MAVLink parser raised %s on a datagram from %s: %s",
                      type(e).__name__, addr, e)
            logger.debug("parser exception on a datagram from %s", addr, exc_info=True)
            msgs = []
        if drop_partial(parser):
            stats.truncated += 1
            log.event("truncated", logging.WARNING, "dropped a partial packet at the end of a datagram from %s", addr)
    for msg in msgs:
        if msg.get_type() == "BAD_DATA":
            stats.bad_data += 1
            log.event("bad_data", logging.WARNING, "dropped malformed MAVLink data from %s: %s", addr,
                      getattr(msg, "reason", "bad data"))
            continue
        yield msg


def signed(msg: Message, addr: Hashable, signing: Signing, stats: RxCounts, log: RateLimitedLog) -> bool:
    """Whether ``msg`` passes the signing check; if not it is counted and logged as a drop."""
    reason = signing.check(msg)
    if reason is None:
        return True
    if reason == UNSIGNED:
        stats.rx_unsigned += 1
        kind, what = "unsigned", "an unsigned"
    elif reason == BAD_SIGNATURE:
        stats.rx_bad_signature += 1
        kind, what = "bad_signature", "a badly signed"
    else:
        stats.rx_replayed += 1
        kind, what = "replayed", "a replayed or stale"
    log.event(kind, logging.WARNING, "dropped %s %s from %s (signing on)", what, msg.get_type(), addr)
    return False
