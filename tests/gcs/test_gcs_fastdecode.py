"""The datagram fast path (mavwire.fastdecode, PeerCodec._frames) against pymavlink's own
decoder and byte parser: every message it decodes is the object pymavlink builds, and a datagram
of any frames (valid, signed, zero-truncated, corrupted, cut, mixed with garbage and MAVLink 1)
gives the same messages, counters and drop reasons as the parser."""

from __future__ import annotations

import struct

from fastcrc import crc16
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.codec import PeerCodec
from mavwire.fastdecode import decode_frame, layout

ALL_IDS = sorted(mavlink2.mavlink_map)
FAST_IDS = [i for i in ALL_IDS if layout(i) is not None]
HOT = [getattr(mavlink2, f"MAVLINK_MSG_ID_{name}") for name in (
    "HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE", "HOME_POSITION",
    "BATTERY_STATUS", "COMMAND_ACK", "TIMESYNC", "LOCAL_POSITION_NED", "VFR_HUD")]


def frame(msg_id: int, payload: bytes, *, seq: int = 0, sysid: int = 1, compid: int = 1, compat: int = 0,
          signature: bytes | None = None, crc_extra: int | None = None) -> bytes:
    """A MAVLink 2 frame of ``payload`` as sent (any length: a zero-truncated or longer payload)."""
    incompat = mavlink2.MAVLINK_IFLAG_SIGNED if signature is not None else 0
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), incompat, compat, seq, sysid, compid,
                       msg_id & 0xFFFF, msg_id >> 16)
    extra = mavlink2.mavlink_map[msg_id].crc_extra if crc_extra is None else crc_extra
    crc = crc16.mcrf4xx(bytes([extra]), crc16.mcrf4xx(head[1:] + payload, 0xFFFF))
    return head + payload + struct.pack("<H", crc) + (signature or b"")


def state(msg: mavlink2.MAVLink_message) -> str:
    """Everything the object holds (its header's too), NaN-safe: repr of the sorted attributes."""
    d = dict(vars(msg))
    d["_header"] = sorted(vars(d["_header"]).items())
    return repr((type(msg), sorted(d.items())))


def test_hot_messages_are_decoded_here_and_char_messages_left_to_pymavlink():
    assert set(HOT) <= set(FAST_IDS)
    assert layout(mavlink2.MAVLINK_MSG_ID_STATUSTEXT) is None and layout(0xEEEEEE) is None
    assert len(FAST_IDS) > 150


headers = st.fixed_dictionaries({"seq": st.integers(0, 255), "sysid": st.integers(0, 255),
                                 "compid": st.integers(0, 255), "compat": st.integers(0, 255)})


@settings(max_examples=600, suppress_health_check=[HealthCheck.too_slow])
@given(msg_id=st.sampled_from(FAST_IDS), data=st.data(), hdr=headers,
       signature=st.none() | st.binary(min_size=13, max_size=13))
def test_a_valid_frame_decodes_to_the_object_pymavlink_builds(msg_id, data, hdr, signature):
    size = mavlink2.mavlink_map[msg_id].unpacker.size
    payload = data.draw(st.binary(min_size=0, max_size=min(255, size + 8)), label="payload")  # cut, full, longer
    f = frame(msg_id, payload, signature=signature, **hdr)
    fast = decode_frame(f, 0, len(f))
    slow = mavlink2.MAVLink(None).decode(bytearray(f))
    assert fast is not None
    assert state(fast) == state(slow)
    padded = b"xyz" + f + b"\xfd\x01"  # the frame inside a longer datagram
    assert state(decode_frame(padded, 3, len(f))) == state(slow)


@given(msg_id=st.sampled_from(FAST_IDS), payload=st.binary(max_size=40), hdr=headers, flip=st.integers(0, 7))
def test_a_wrong_crc_is_left_to_pymavlink(msg_id, payload, hdr, flip):
    good = mavlink2.mavlink_map[msg_id].crc_extra
    f = frame(msg_id, payload, crc_extra=good ^ (1 << flip), **hdr)
    assert decode_frame(f, 0, len(f)) is None


def _frames_strategy():
    def build(args):
        kind, msg_id, payload, hdr, extra = args
        if kind == "mavlink1":
            mav = mavlink2.MAVLink(None, srcSystem=hdr["sysid"], srcComponent=hdr["compid"])
            return bytes(mavlink2.MAVLink_heartbeat_message(2, 3, 81, 4, 4, 3).pack(mav, force_mavlink1=True))
        if kind == "garbage":
            return payload
        if kind == "statustext":
            msg_id = mavlink2.MAVLINK_MSG_ID_STATUSTEXT
        signature = extra if kind == "signed" else None
        return frame(msg_id, payload, signature=signature, **hdr)

    return st.tuples(st.sampled_from(["valid", "valid", "valid", "signed", "statustext", "garbage", "mavlink1"]),
                     st.sampled_from(HOT + FAST_IDS[:20]), st.binary(max_size=60), headers,
                     st.binary(min_size=13, max_size=13)).map(build)


mutations = st.lists(st.tuples(st.sampled_from(["flip", "cut", "insert", "delete"]), st.integers(0, 10_000),
                               st.integers(0, 255)), max_size=3)


def _apply(data: bytes, muts) -> bytes:
    b = bytearray(data)
    for kind, where, value in muts:
        if not b:
            break
        i = where % len(b)
        if kind == "flip":
            b[i] ^= 1 << (value % 8)
        elif kind == "cut":
            del b[i:]
        elif kind == "insert":
            b.insert(i, value)
        else:
            del b[i]
    return bytes(b)


def _seen(codec: PeerCodec, data: bytes):
    msgs = codec.decode(data, datagram=True)
    return [state(m) for m in msgs], codec.stats, sorted((d.kind, d.count, d.detail) for d in codec.pop_drops())


@settings(max_examples=500, suppress_health_check=[HealthCheck.too_slow])
@given(frames=st.lists(_frames_strategy(), min_size=1, max_size=6), muts=mutations)
def test_a_datagram_of_many_frames_decodes_as_the_byte_parser_decodes_it(frames, muts):
    """Coalesced datagrams (what ArduPilot SITL sends over UDP), corrupted or not: the fast path
    drops exactly what the parser drops, with the same counters and reasons."""
    data = _apply(b"".join(frames), muts)
    fast, slow = PeerCodec(), PeerCodec()
    slow._frames = lambda data: None  # type: ignore[method-assign]  # always the byte parser
    assert _seen(fast, data) == _seen(slow, data), data.hex()


def test_a_coalesced_datagram_gives_every_frame_and_a_bad_one_drops_only_itself():
    mav = mavlink2.MAVLink(None, srcSystem=3, srcComponent=1)
    msgs = [mavlink2.MAVLink_heartbeat_message(2, 3, 81, 4, 4, 3),
            mavlink2.MAVLink_global_position_int_message(1000, 1, 2, 3, 4, 5, 6, 7, 8),
            mavlink2.MAVLink_attitude_message(1000, 0.1, 0.2, 0.3, 0.0, 0.0, 0.5)]
    frames = []
    for m in msgs:
        frames.append(bytes(m.pack(mav)))
        mav.seq += 1
    codec = PeerCodec()
    assert [m.get_type() for m in codec.decode(b"".join(frames), datagram=True)] == [
        "HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE"]
    bad = bytearray(frames[1])
    bad[15] ^= 0x10  # the payload: its CRC no longer matches
    got = codec.decode(frames[0] + bytes(bad) + frames[2], datagram=True)
    assert [m.get_type() for m in got] == ["HEARTBEAT", "ATTITUDE"]
    assert (codec.stats.rx_bad_crc, codec.stats.rx_messages) == (1, 5)
    got = codec.decode(frames[0] + frames[1][:-4], datagram=True)  # the last frame cut short
    assert [m.get_type() for m in got] == ["HEARTBEAT"] and codec.stats.rx_truncated == 1


# -- the other way: the frames the codec packs (mavwire.framing, shared with vehicle_sim) ---------
from mavwire.framing import Framer  # noqa: E402

_INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-2**15, 2**15 - 1), "uint16_t": (0, 2**16 - 1),
               "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
               "uint64_t": (0, 2**64 - 1)}
SCALAR_CLASSES = [c for i, c in sorted(mavlink2.mavlink_map.items())
                  if "char" not in c.fieldtypes and all(n == 1 for n in c.lengths)]


def _value(ftype: str):
    if ftype in _INT_RANGES:
        lo, hi = _INT_RANGES[ftype]
        return st.one_of(st.just(0), st.integers(lo, hi))  # zeros: the payload's tail is truncated
    width = 32 if ftype == "float" else 64
    return st.one_of(st.just(0.0), st.floats(width=width, allow_nan=True, allow_infinity=True))


@st.composite
def scalar_messages(draw):
    cls = draw(st.sampled_from(SCALAR_CLASSES))
    return cls(*[draw(_value(t)) for t in cls.fieldtypes])


@settings(max_examples=600, suppress_health_check=[HealthCheck.too_slow])
@given(msg=scalar_messages(), seq=st.integers(0, 255), sysid=st.integers(0, 255), compid=st.integers(0, 255))
def test_a_frame_packed_here_is_the_frame_pymavlink_packs(msg, seq, sysid, compid):
    ours = Framer(sysid, compid).frame(msg, seq)
    theirs = bytes(msg.pack(_at_seq(mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid), seq)))
    assert ours == theirs


def _at_seq(mav, seq):
    mav.seq = seq
    return mav


def test_the_codec_packs_text_arrays_and_setpoints_as_pymavlink_does():
    codec = PeerCodec(src_system=255, src_component=190)
    home = mavlink2.MAVLink_home_position_message(1, 2, 3, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
    setpoint = mavlink2.MAVLink_set_position_target_local_ned_message(
        10, 1, 1, mavlink2.MAV_FRAME_BODY_NED, 1479, 0, 0, 0, 1.0, 0.5, 0.0, 0, 0, 0, 0, 0.1)
    for seq, msg in enumerate((mavlink2.MAVLink_statustext_message(6, b"hi"), home, setpoint)):
        assert codec.pack(msg) == bytes(msg.pack(_at_seq(mavlink2.MAVLink(None, 255, 190), seq)))
