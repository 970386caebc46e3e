"""mavwire.framing: byte-identical to pymavlink's pack for every message of the dialect."""

from __future__ import annotations

import random
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire import Signing, wall_timestamp
from mavwire.framing import Framer
from vehicle_sim.endpoint import COMPONENT_ID, Endpoint
from vehicle_sim.vehicle import Vehicle

INT_RANGES = {"uint8_t": (0, 0xFF), "int8_t": (-0x80, 0x7F), "uint16_t": (0, 0xFFFF), "int16_t": (-0x8000, 0x7FFF),
              "uint32_t": (0, 0xFFFF_FFFF), "int32_t": (-0x8000_0000, 0x7FFF_FFFF),
              "uint64_t": (0, 0xFFFF_FFFF_FFFF_FFFF), "int64_t": (-0x8000_0000_0000_0000, 0x7FFF_FFFF_FFFF_FFFF)}


def _value(rng: random.Random, kind: str, zero: bool) -> object:
    if kind == "char":
        return b""
    if kind in ("float", "double"):
        return 0.0 if zero else struct.unpack("<f", struct.pack("<f", rng.uniform(-1e6, 1e6)))[0]
    lo, hi = INT_RANGES[kind.replace("_mavlink_version", "")]
    return 0 if zero else rng.randint(lo, hi)


def _args(cls: type[mavlink2.MAVLink_message], rng: random.Random, zero_from: int) -> list[object]:
    """Constructor arguments: random values, zero from field ``zero_from`` on (trailing zeros)."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args: list[object] = []
    for i, (name, kind) in enumerate(zip(cls.fieldnames, cls.fieldtypes, strict=True)):
        zero = i >= zero_from
        n = lengths[name]
        if kind == "char":
            text = "".join(rng.choice("abcXYZ09 ") for _ in range(rng.randint(1, n or 1)))
            args.append(b"" if zero else text.encode()[:n or 1])
        elif n:
            args.append([_value(rng, kind, zero) for _ in range(n)])
        else:
            args.append(_value(rng, kind, zero))
    return args


CLASSES = sorted(mavlink2.mavlink_map.values(), key=lambda c: c.id)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.msgname)
def test_frames_are_pymavlinks_bytes(cls: type[mavlink2.MAVLink_message]) -> None:
    rng = random.Random(cls.id)
    tx = mavlink2.MAVLink(None, srcSystem=7, srcComponent=COMPONENT_ID)
    framer = Framer(7, COMPONENT_ID)
    n = len(cls.fieldnames)
    for zero_from in sorted({n, n - 1, n // 2, 0}):   # none zero, the last, the second half, all (min. 1 byte)
        for seq in (0, 200):
            msg = cls(*_args(cls, rng, zero_from))
            tx.seq = seq
            assert framer.frame(msg, seq) == bytes(msg.pack(tx))


@pytest.mark.parametrize("cls", CLASSES[::7], ids=lambda c: c.msgname)
def test_signed_frames_are_pymavlinks_bytes(cls: type[mavlink2.MAVLink_message]) -> None:
    rng = random.Random(cls.id)
    key = bytes(range(32))
    stamp = wall_timestamp(1.7e9)
    ours = Signing(key, clock=lambda: 1.7e9, timestamp=stamp)
    tx = mavlink2.MAVLink(None, srcSystem=7, srcComponent=COMPONENT_ID)
    tx.signing.secret_key, tx.signing.sign_outgoing, tx.signing.timestamp = key, True, stamp  # pymavlink signs
    framer = Framer(7, COMPONENT_ID)
    for link_id in (0, 3):
        msg = cls(*_args(cls, rng, len(cls.fieldnames) // 2))
        tx.seq, tx.signing.link_id = 9, link_id
        assert framer.frame(msg, 9, ours, link_id) == bytes(msg.pack(tx))
    assert ours.timestamp == tx.signing.timestamp  # both used the next timestamp and moved on by one


def test_framing_leaves_the_message_alone_and_pymavlink_parses_it() -> None:
    v = Vehicle(3)
    ep = Endpoint(v, 3, outputs=[("127.0.0.1", 14550)])
    v.run(2.0)
    msg = ep._build(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, v.time_s)
    before = (msg.get_msgbuf(), msg.get_seq())
    frame = Framer(3, COMPONENT_ID).frame(msg, 42)
    assert (msg.get_msgbuf(), msg.get_seq()) == before
    parsed = mavlink2.MAVLink(None).parse_buffer(frame)
    assert parsed is not None and len(parsed) == 1
    got = parsed[0]
    assert got.get_type() == "GLOBAL_POSITION_INT" and got.get_seq() == 42 and got.get_srcSystem() == 3
    assert got.time_boot_ms == msg.time_boot_ms and got.lat == msg.lat and got.hdg == msg.hdg


# -- what the header says (mavwire.header, read by both sides) ---------------------------------------
@pytest.mark.parametrize("signed", [False, True])
def test_header_reads_length_id_and_sender_of_pymavlinks_frames(signed: bool) -> None:
    from mavwire.header import frame_length, message_id, source_system

    v2 = mavlink2.MAVLink(None, srcSystem=42, srcComponent=1)
    if signed:
        v2.signing.secret_key = bytes(32)
        v2.signing.sign_outgoing = True
    msgs = [mavlink2.MAVLink_heartbeat_message(2, 3, 81, 4, 3, 3),
            mavlink2.MAVLink_airlink_auth_response_message(1),   # id 52001: two id bytes
            mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)]
    stream = b"".join(bytes(m.pack(v2)) for m in msgs)
    at = 0
    for msg in msgs:
        n = frame_length(stream, at)
        assert mavlink2.MAVLink(None).parse_char(stream[at:at + n]).get_msgId() == msg.id
        assert message_id(stream, at) == msg.id and source_system(stream, at) == 42
        at += n
    assert at == len(stream)
    v1 = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    frame = bytes(msgs[0].pack(v1, force_mavlink1=True))
    assert (frame_length(frame), message_id(frame), source_system(frame)) == (len(frame), 0, 7)
    assert frame_length(b"\x00" * 20) == 0 and frame_length(frame[:2]) == 0
