"""MAVLink 2 frames packed straight from a message's fields, without pymavlink's ``_pack``. No IO.

``encode_frame(msg, seq, sysid, compid)`` gives the bytes pymavlink's ``msg.pack(mav)`` gives for an
unsigned MAVLink 2 frame (tested against it on random messages): the payload packed by the
message's own ``struct.Struct`` in wire order, trailing zero bytes cut (MAVLink 2 truncation,
at least one byte kept, as pymavlink does), the header, and the CRC over both plus CRC_EXTRA
(fastcrc's MCRF4XX, pymavlink's own when fastcrc is installed). About a third of the cost: the
control tick packs a setpoint for every vehicle 20 times a second.

Only messages whose fields are all scalars are packed here (``None`` otherwise: arrays and
``char`` fields have their own packing code in pymavlink's generated classes). Unlike
``msg.pack``, the message object is left as it is (its ``_msgbuf``/``_header`` stay those of
when it was received or built).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from operator import attrgetter
from typing import Any, TypeAlias

from fastcrc import crc16
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

Message: TypeAlias = mavlink2.MAVLink_message

_mcrf4xx: Callable[[bytes, int], int] = crc16.mcrf4xx
_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_MAGIC = mavlink2.PROTOCOL_MARKER_V2
CRC_INIT = 0xFFFF


class _Packer:
    __slots__ = ("crc_extra", "fields", "id_hi", "id_lo", "pack")

    def __init__(self, msg_class: Any) -> None:  # a pymavlink MAVLink_*_message class
        self.pack: Callable[..., bytes] = msg_class.unpacker.pack
        names = list(msg_class.ordered_fieldnames)
        get = attrgetter(*names)
        self.fields: Callable[[Any], tuple[Any, ...]] = get if len(names) > 1 else lambda m: (get(m),)
        self.crc_extra = bytes([msg_class.crc_extra])
        self.id_lo, self.id_hi = msg_class.id & 0xFFFF, msg_class.id >> 16


_PACKERS: dict[Any, _Packer | None] = {}


def _packer(cls: Any) -> _Packer | None:
    try:
        return _PACKERS[cls]
    except KeyError:
        ok = (getattr(cls, "unpacker", None) is not None and "char" not in getattr(cls, "fieldtypes", ("char",))
              and all(n == 1 for n in getattr(cls, "lengths", (0,))) and cls.id in mavlink2.mavlink_map
              and mavlink2.mavlink_map[cls.id] is cls)
        out = _PACKERS[cls] = _Packer(cls) if ok else None
        return out


def encode_frame(msg: Message, seq: int, sysid: int, compid: int) -> bytes | None:
    """The unsigned MAVLink 2 frame of ``msg`` from (``sysid``, ``compid``) with sequence ``seq``;
    None if this message type is not packed here (pack it with pymavlink)."""
    p = _packer(type(msg))
    if p is None:
        return None
    payload = p.pack(*p.fields(msg))
    n = len(payload)
    while n > 1 and payload[n - 1] == 0:
        n -= 1
    if n != len(payload):
        payload = payload[:n]
    head = _HEADER.pack(_MAGIC, n, 0, 0, seq, sysid, compid, p.id_lo, p.id_hi)
    crc = _mcrf4xx(p.crc_extra, _mcrf4xx(payload, _mcrf4xx(head[1:], CRC_INIT)))
    return head + payload + _CRC.pack(crc)


__all__ = ["encode_frame"]
