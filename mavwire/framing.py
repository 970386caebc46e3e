"""MAVLink 2 framing of pymavlink message objects: the bytes pymavlink's ``pack`` makes, for less.

pymavlink's ``pack`` builds a header object, a CRC object and several intermediate buffers per
frame, trims trailing zeros one byte at a time and mutates the message (its ``_header``,
``_msgbuf``); at a vehicle's 60–90 frames a second that is a good part of the endpoint's time.
:class:`Framer` compiles once per message class the payload struct and a getter of its fields in
wire order, and writes header, payload (MAVLink 2 trailing-zero truncation, at least one byte
kept) and CRC-16/MCRF4XX with the message's CRC extra in one go; the message is not touched.
A signed frame gets its signature block from :meth:`mavwire.Signing.sign`.

Byte-identical to pymavlink's ``pack`` for every message (tests/vehicle_sim/test_framing.py).
Pure: no IO. Shared by vehicle_sim's endpoint and the gcs's codec (neither imports the other).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from operator import attrgetter
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire import Signing

HEADER = struct.Struct("<BBBBBBBHB")   # magic, len, incompat, compat, seq, sysid, compid, id low 16, id high 8
MAGIC_V2 = mavlink2.PROTOCOL_MARKER_V2
SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED

_fast_crc: Callable[[bytes], int] | None = getattr(mavlink2, "mcrf4xx", None)   # fastcrc, as pymavlink uses it


def crc16(data: bytes) -> int:
    """CRC-16/MCRF4XX (MAVLink's X.25 checksum) of ``data``."""
    if _fast_crc is not None:
        return _fast_crc(data)
    return int(mavlink2.x25crc(data).crc)


def _getter(cls: type[mavlink2.MAVLink_message]) -> Callable[[Any], Sequence[Any]]:
    """``msg -> field values in wire order``, arrays expanded (a char array is one bytes value),
    as the generated ``pack`` of ``cls`` passes them to its struct."""
    native = bytes(cls.native_format)[1:]   # one type letter per wire-order field after the byte order
    packs = cls.pack.__code__.co_names       # the attributes the generated pack reads
    attrs, expand = [], []
    for i, name in enumerate(cls.ordered_fieldnames):
        if native[i:i + 1] == b"c":           # text: pymavlink packs the raw bytes it was given
            attrs.append(f"_{name}_raw" if f"_{name}_raw" in packs else name)
            expand.append(0)
        else:
            attrs.append(name)
            expand.append(cls.array_lengths[i])
    get = attrgetter(*attrs)
    if len(attrs) == 1:
        n = expand[0]
        return (lambda m: get(m)[:n]) if n else (lambda m: (get(m),))
    if not any(expand):
        return get   # a tuple of the fields
    pairs = tuple(zip(range(len(attrs)), expand, strict=True))

    def flat(m: Any) -> list[Any]:
        values = get(m)
        out: list[Any] = []
        for i, n in pairs:
            if n:
                out += values[i][:n]
            else:
                out.append(values[i])
        return out
    return flat


class _Spec:
    __slots__ = ("crc_extra", "get", "msg_id", "payload")

    def __init__(self, cls: type[mavlink2.MAVLink_message]) -> None:
        self.msg_id: int = cls.id
        self.payload = cls.unpacker
        self.get = _getter(cls)
        self.crc_extra = bytes((cls.crc_extra,))


class Framer:
    """Frames messages from one (sysid, compid); the sequence number is the caller's (one per
    channel, as ArduPilot keeps it)."""

    def __init__(self, sysid: int, compid: int) -> None:
        self.sysid = sysid
        self.compid = compid
        self._specs: dict[type, _Spec] = {}

    def spec(self, cls: type[mavlink2.MAVLink_message]) -> _Spec:
        spec = self._specs.get(cls)
        if spec is None:
            spec = self._specs[cls] = _Spec(cls)
        return spec

    def frame(self, msg: mavlink2.MAVLink_message, seq: int, signing: Signing | None = None,
              link_id: int = 0) -> bytes:
        """``msg`` as one MAVLink 2 frame with sequence number ``seq``; signed with ``signing``
        (and ``link_id``) if given."""
        spec = self._specs.get(type(msg)) or self.spec(type(msg))
        payload = spec.payload.pack(*spec.get(msg)).rstrip(b"\0") or b"\0"
        msg_id = spec.msg_id
        head = HEADER.pack(MAGIC_V2, len(payload), 0 if signing is None else SIGNED, 0, seq & 0xFF,
                           self.sysid, self.compid, msg_id & 0xFFFF, msg_id >> 16)
        body = head + payload
        frame = body + crc16(body[1:] + spec.crc_extra).to_bytes(2, "little")
        return frame if signing is None else signing.sign(frame, link_id)
