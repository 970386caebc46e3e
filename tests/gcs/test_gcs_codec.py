from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from wire import decode, fake_vehicle, packet

from gcs.mavlink.codec import GCS_COMPONENT_ID, GCS_SYSTEM_ID, PeerCodec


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
