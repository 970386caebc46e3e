"""MAVLink 2 frames decoded straight from a datagram, without pymavlink's byte parser. No IO.

``decode_frame(data, start, size)`` builds the same message object that pymavlink's
``MAVLink.decode`` builds for the frame ``data[start:start + size]`` (same class, header, field
values, ``_msgbuf``, ``_payload``, ``_crc``; tested against it on random valid and corrupted
frames), at about half its cost: per message id, precompiled once, the payload's
``struct.Struct`` (a zero-truncated MAVLink 2 payload is padded, a longer one cut, as pymavlink
does), the CRC_EXTRA byte (pymavlink's tables), the field order and the array slices; the CRC
is fastcrc's MCRF4XX (pymavlink's own, when fastcrc is installed).

It answers only what it can answer exactly: ``None`` for a frame whose CRC does not match, for a
message id outside the dialect and for messages with ``char`` fields (pymavlink turns those into
``str`` in the generated constructors); the caller hands such a frame to pymavlink, which says why
it is bad (the same reason text and counters as before). Signed frames are decoded as pymavlink
decodes them without a key (``_signed`` False); the signature is checked by the caller
(``mavwire``), as for pymavlink's messages.
"""

from __future__ import annotations

from collections.abc import Callable
from operator import itemgetter
from typing import Any, TypeAlias

from fastcrc import crc16
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire.framing import HEADER
from mavwire.header import HEADER_LEN_V2, message_id

Message: TypeAlias = mavlink2.MAVLink_message

HEADER_LEN = HEADER_LEN_V2  # 10: magic, len, incompat, compat, seq, sysid, compid, msgid (3)
PAYLOAD_OFFSET_QUIRK = 6  # pymavlink's ``_payload`` is ``msgbuf[6:-2]`` also for MAVLink 2 (a v1 offset)
CRC_INIT = 0xFFFF

_mcrf4xx: Callable[[bytes, int], int] = crc16.mcrf4xx
_new = object.__new__
_Header = mavlink2.MAVLink_header


class MessageLayout:
    """One message id's decoding, compiled once from pymavlink's generated class."""

    __slots__ = ("_values", "crc_extra", "fieldnames", "msg_class", "size", "template", "unpack")

    def __init__(self, msg_class: Any) -> None:  # a pymavlink MAVLink_*_message class
        self.msg_class = msg_class
        self.unpack: Callable[[bytes], tuple[Any, ...]] = msg_class.unpacker.unpack
        self.size: int = msg_class.unpacker.size
        self.crc_extra = bytes([msg_class.crc_extra])
        self.fieldnames: list[str] = msg_class.fieldnames
        orders, lengths = list(msg_class.orders), list(msg_class.lengths)
        if all(n == 1 for n in lengths):
            get = itemgetter(*orders)
            self._values: Callable[[tuple[Any, ...]], tuple[Any, ...]] = (
                get if len(orders) > 1 else lambda t: (get(t),))
        else:
            # As pymavlink's decode: field i starts at the sum of the wire lengths before it; an
            # array (length > 1) becomes a list.
            starts = [sum(lengths[:o]) for o in orders]
            spans = [(s, lengths[o]) for s, o in zip(starts, orders, strict=True)]
            self._values = lambda t: tuple(t[s] if n == 1 else list(t[s:s + n]) for s, n in spans)
        # What MAVLink_message.__init__ and the generated __init__ set besides the fields.
        self.template: dict[str, Any] = {
            "_payload": None, "_msgbuf": None, "_crc": None, "_fieldnames": msg_class.fieldnames,
            "_type": msg_class.msgname, "_signed": False, "_link_id": None, "_instances": None,
            "_instance_field": msg_class.instance_field, "_instance_offset": msg_class.instance_offset,
        }

    def build(self, data: bytes, start: int, size: int, crc: int, payload: bytes) -> Message:
        if len(payload) != self.size:
            payload = payload[:self.size] if len(payload) > self.size else payload + bytes(self.size - len(payload))
        d = self.template.copy()
        d.update(zip(self.fieldnames, self._values(self.unpack(payload)), strict=True))
        _, mlen, incompat, compat, seq, sysid, compid, id_lo, id_hi = HEADER.unpack_from(data, start)
        header = _new(_Header)
        header.__dict__ = {"mlen": mlen, "seq": seq, "srcSystem": sysid, "srcComponent": compid,
                           "msgId": id_lo | id_hi << 16, "incompat_flags": incompat, "compat_flags": compat}
        d["_header"] = header
        buf = bytearray(data[start:start + size])
        d["_msgbuf"] = buf
        d["_payload"] = buf[PAYLOAD_OFFSET_QUIRK:HEADER_LEN + mlen]
        d["_crc"] = crc
        msg: Message = _new(self.msg_class)
        msg.__dict__ = d
        return msg


def _compile(msg_id: int) -> MessageLayout | None:
    msg_class = mavlink2.mavlink_map.get(msg_id)
    if msg_class is None or "char" in msg_class.fieldtypes:
        return None
    return MessageLayout(msg_class)


_LAYOUTS: dict[int, MessageLayout | None] = {}


def layout(msg_id: int) -> MessageLayout | None:
    """The compiled layout of ``msg_id`` (None: pymavlink decodes it)."""
    try:
        return _LAYOUTS[msg_id]
    except KeyError:
        out = _LAYOUTS[msg_id] = _compile(msg_id)
        return out


def decode_frame(data: bytes, start: int, size: int) -> Message | None:
    """The message of the well-framed MAVLink 2 frame ``data[start:start + size]`` (magic 0xFD,
    known incompat flags, ``size`` = header + payload + CRC [+ signature]); None if its CRC is wrong
    or its id is not one this module decodes (pymavlink's decode then says what it is)."""
    mlen = data[start + 1]
    msg_id = message_id(data, start)
    spec = _LAYOUTS[msg_id] if msg_id in _LAYOUTS else layout(msg_id)
    if spec is None:
        return None
    end = start + HEADER_LEN + mlen
    body = data[start + 1:end]
    crc = _mcrf4xx(spec.crc_extra, _mcrf4xx(body, CRC_INIT))
    if crc != data[end] | data[end + 1] << 8:
        return None
    return spec.build(data, start, size, crc, body[HEADER_LEN - 1:])


__all__ = ["MessageLayout", "decode_frame", "layout"]
