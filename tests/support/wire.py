"""Byte-level helpers for the gcs tests."""

from __future__ import annotations

from collections.abc import Iterable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.link import Outgoing


def fake_vehicle(sysid: int, compid: int = mavlink2.MAV_COMP_ID_AUTOPILOT1) -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def packet(mav: mavlink2.MAVLink, msg: mavlink2.MAVLink_message, *, seq: int | None = None) -> bytes:
    """Pack with ``mav``'s identity; advance its seq (or force ``seq``)."""
    if seq is not None:
        mav.seq = seq
    buf = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return buf


def heartbeat(mav: mavlink2.MAVLink, *, mav_type: int = mavlink2.MAV_TYPE_QUADROTOR,
              autopilot: int = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode: int = 0) -> bytes:  # fmt: skip
    return packet(mav, mav.heartbeat_encode(mav_type, autopilot, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                            custom_mode, mavlink2.MAV_STATE_STANDBY))  # fmt: skip


def decode(data: bytes) -> list[mavlink2.MAVLink_message]:
    parser = mavlink2.MAVLink(None)
    return [m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]


def decode_all(outgoing: Iterable[Outgoing]) -> list[mavlink2.MAVLink_message]:
    return [m for o in outgoing for m in decode(o.data)]


def of_type(msgs: Iterable[mavlink2.MAVLink_message], msg_type: str) -> list[mavlink2.MAVLink_message]:
    return [m for m in msgs if m.get_type() == msg_type]
