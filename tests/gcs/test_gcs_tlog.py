import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.codec import PeerCodec
from gcs.shell.tlog import TlogWriter
from tests.support.wire import decode, fake_vehicle, heartbeat

T0_S = 1_700_000_000.25


def test_tlog_round_trip_with_mavutil(tmp_path, monkeypatch):
    monkeypatch.setenv("MAVLINK20", "1")
    from pymavlink import mavutil

    path = tmp_path / "run.tlog"
    vehicle = fake_vehicle(3)
    codec = PeerCodec()
    incoming = codec.decode(heartbeat(vehicle, custom_mode=4))
    outgoing = codec.pack(mavlink2.MAVLink_command_long_message(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    with TlogWriter(path) as tlog:
        tlog.write_message(incoming[0], T0_S)
        tlog.write_packet(outgoing, T0_S + 0.5)
    assert tlog.closed and tlog.records == 2

    raw = path.read_bytes()
    (first_us,) = struct.unpack(">Q", raw[:8])
    assert first_us == 1_700_000_000_250_000

    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    msgs = []
    while (m := log.recv_msg()) is not None:
        msgs.append(m)
    assert [(m.get_type(), m.get_srcSystem()) for m in msgs] == [("HEARTBEAT", 3), ("COMMAND_LONG", 255)]
    assert msgs[0].custom_mode == 4 and msgs[1].command == 400
    assert [m._timestamp for m in msgs] == [T0_S, T0_S + 0.5]


def test_tlog_flushes_on_close(tmp_path):
    path = tmp_path / "x.tlog"
    tlog = TlogWriter(path)
    pkt = heartbeat(fake_vehicle(1))
    tlog.write_packet(pkt, 1.0)
    tlog.close()
    assert path.read_bytes() == struct.pack(">Q", 1_000_000) + pkt
    assert decode(path.read_bytes()[8:])[0].get_type() == "HEARTBEAT"
