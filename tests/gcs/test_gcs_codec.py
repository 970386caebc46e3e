from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, PeerCodec
from gcs.mavlink.drops import DropKind
from tests.support.wire import decode, fake_vehicle, packet


def _heartbeat_bytes(sysid: int = 1) -> bytes:
    mav = fake_vehicle(sysid)
    return packet(mav, mav.heartbeat_encode(2, 3, 81, 4, 3))


def test_decodes_valid_packet_split_across_chunks():
    codec = PeerCodec()
    data = _heartbeat_bytes(7)
    assert codec.decode(data[:5]) == []
    msgs = codec.decode(data[5:])
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert msgs[0].get_srcSystem() == 7
    assert codec.stats.rx_messages == 1 and codec.stats.rx_bad_data == 0


def test_garbage_is_counted_not_raised_and_parser_recovers():
    codec = PeerCodec()
    assert codec.decode(b"\x00\x01garbage\xff" * 4) == []
    bad_crc = bytearray(_heartbeat_bytes())
    bad_crc[-1] ^= 0xFF
    assert codec.decode(bytes(bad_crc)) == []
    assert codec.stats.rx_bad_data >= 2
    assert [m.get_type() for m in codec.decode(_heartbeat_bytes())] == ["HEARTBEAT"]


def test_pack_uses_our_identity_and_bumps_seq():
    codec = PeerCodec()
    hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    msgs = decode(codec.pack(hb) + codec.pack(hb) + codec.pack(hb))
    assert [m.get_seq() for m in msgs] == [0, 1, 2]
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in msgs} == {(GCS_SYSTEM_ID, GCS_COMPONENT_ID)}
    assert (GCS_SYSTEM_ID, GCS_COMPONENT_ID) == (255, 190)
    assert codec.stats.tx_messages == 3


def test_seq_wraps_at_256():
    codec = PeerCodec(src_system=42)
    hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    for _ in range(255):
        codec.pack(hb)
    last, wrapped = decode(codec.pack(hb) + codec.pack(hb))
    assert (last.get_seq(), wrapped.get_seq()) == (255, 0)
    assert last.get_srcSystem() == 42


def test_drops_are_counted_by_kind_and_popped_once():
    codec = PeerCodec()
    bad_crc = bytearray(_heartbeat_bytes())
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(_heartbeat_bytes())
    unknown[7:10] = (0xEE, 0xEE, 0x0E)  # a message id outside the dialect: its CRC cannot be checked
    assert codec.decode(bytes(bad_crc) + bytes(bad_crc)) == []
    assert codec.decode(bytes(unknown)) == []
    s = codec.stats
    assert (s.rx_bad_crc, s.rx_unknown_id, s.rx_bad_data, s.rx_messages) == (2, 1, 3, 0)
    drops = {d.kind: d for d in codec.pop_drops()}
    assert drops[DropKind.BAD_CRC].count == 2 and "CRC" in drops[DropKind.BAD_CRC].detail
    assert drops[DropKind.UNKNOWN_ID].count == 1 and drops[DropKind.UNKNOWN_ID].detail.startswith("UNKNOWN_")
    assert codec.pop_drops() == []


def test_a_datagram_cut_short_is_dropped_but_a_stream_waits_for_the_rest():
    data = _heartbeat_bytes()
    udp = PeerCodec()
    assert udp.decode(data[:9], datagram=True) == []
    assert [m.get_type() for m in udp.decode(data, datagram=True)] == ["HEARTBEAT"]  # not joined to the stub
    assert udp.stats.rx_truncated == 1 and [d.kind for d in udp.pop_drops()] == [DropKind.TRUNCATED]
    tcp = PeerCodec()
    assert tcp.decode(data[:9]) == []
    assert [m.get_type() for m in tcp.decode(data[9:])] == ["HEARTBEAT"]
    assert tcp.stats.rx_truncated == 0 and tcp.pop_drops() == []


def _frames() -> list[bytes]:
    mav = fake_vehicle(3)
    signed = fake_vehicle(4)
    signed.signing.secret_key = bytes(range(32))
    signed.signing.link_id = 1
    signed.signing.sign_outgoing = True
    signed.signing.timestamp = 1_000_000
    msgs = [mav.heartbeat_encode(2, 3, 81, 4, 3), mav.global_position_int_encode(1000, 1, 2, 3, 4, 5, 6, 7, 8),
            mav.attitude_encode(10, 0.1, 0.2, 0.3, 0.0, 0.0, 0.5), mav.statustext_encode(6, b"PreArm: hello"),
            mav.sys_status_encode(1, 1, 1, 100, 12600, -1, 90, 0, 0, 0, 0, 0, 0)]
    return [packet(mav, m) for m in msgs] + [packet(signed, signed.heartbeat_encode(2, 3, 81, 4, 3))]


def _seen(codec: PeerCodec, data: bytes) -> tuple[object, ...]:
    msgs = codec.decode(data, datagram=True)
    return (tuple((m.get_type(), m.get_srcSystem(), m.get_seq(), bytes(m.get_msgbuf()), m.to_dict().__repr__())
                  for m in msgs), codec.stats, sorted((d.kind, d.count, d.detail) for d in codec.pop_drops()))


def test_a_datagram_decodes_as_the_stream_parser_decodes_it():
    """The datagram fast path (PeerCodec._frames) against pymavlink's byte parser: valid,
    signed, corrupted and cut datagrams give the same messages, counters and drop reasons."""
    import random

    rng = random.Random(11)
    cases: list[bytes] = []
    for f in _frames():
        cases.append(f)
        cases.append(f + f)  # two frames in one datagram: the parser's path
        cases.append(f[:-3])  # cut short
        for _ in range(40):
            b = bytearray(f)
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)  # one flipped bit anywhere (CRC, length, id, flags)
            cases.append(bytes(b))
    fast, slow = PeerCodec(), PeerCodec()
    slow._frames = lambda data: None  # type: ignore[method-assign]  # always the byte parser
    for data in cases:
        assert _seen(fast, data) == _seen(slow, data), data.hex()
    assert fast.stats.rx_messages > 10 and fast.stats.rx_bad_crc > 10
