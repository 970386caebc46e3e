"""Garbage in, nothing out of place: random and mutated datagrams never raise and never wedge."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import GCS_ADDR, Gcs, Sim, decode, of_type

M = mavlink2


def _valid_packets(gcs: Gcs) -> list[bytes]:
    mav = gcs.mav
    msgs = [
        mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0),
        mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0),
        mav.command_int_encode(1, 1, 3, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0, 5.0),
        mav.param_request_read_encode(1, 1, b"FOLL_SYSID", -1),
        mav.param_set_encode(1, 1, b"FOLL_OFS_X", 1.5, 9),
        mav.set_position_target_local_ned_encode(0, 1, 1, 1, 1479, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0.1),
        mav.timesync_encode(0, 42),
        mav.mission_request_list_encode(1, 1, 0),
        mav.request_data_stream_encode(1, 1, 0, 4, 1),
        mav.file_transfer_protocol_encode(0, 1, 1, [0, 0, 0, 4] + [0] * 247),
    ]
    return [gcs.pack(m) for m in msgs]


def _mutate(rng: random.Random, pkt: bytes) -> bytes:
    b = bytearray(pkt)
    kind = rng.randrange(6)
    if kind == 0:                       # bit flips
        for _ in range(rng.randint(1, 4)):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
    elif kind == 1:                     # truncation
        b = b[:rng.randrange(len(b))]
    elif kind == 2:                     # corrupt the length byte
        b[1] = rng.randrange(256)
    elif kind == 3:                     # splice two packets and garbage
        b = b + bytes(rng.randrange(256) for _ in range(rng.randrange(20))) + pkt[rng.randrange(len(pkt)):]
    elif kind == 4:                     # signed / incompat flags
        b[2] = rng.randrange(256)
    else:                               # random message id, fields untouched (CRC will fail)
        b[7:10] = bytes(rng.randrange(256) for _ in range(3))
    return bytes(b)


def test_ten_thousand_random_and_mutated_datagrams() -> None:
    sim = Sim()
    gcs = Gcs(sim)
    rng = random.Random(20260601)
    valid = _valid_packets(gcs)
    for i in range(10_000):
        kind = rng.random()
        if kind < 0.3:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(300)))
        elif kind < 0.4:
            data = bytes([0xFD]) + bytes(rng.randrange(256) for _ in range(rng.randrange(300)))
        elif kind < 0.95:
            data = _mutate(rng, rng.choice(valid))
        else:
            data = rng.choice(valid)
        addr = GCS_ADDR if i % 3 else (f"10.9.{rng.randrange(256)}.{rng.randrange(256)}", 1000 + i)
        sim.receive(data, addr)
        if i % 100 == 0:
            sim.run(0.01)
    st_ = sim.endpoint.stats
    assert st_.rx_datagrams == 10_000
    assert st_.bad_data > 1000 and st_.truncated > 100
    assert st_.handler_errors == 0
    # still alive: heartbeats flow, commands are answered
    assert of_type(decode(sim.run(1.5), GCS_ADDR), "HEARTBEAT")
    replies = gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert gcs.ack(replies, M.MAV_CMD_REQUEST_MESSAGE) == M.MAV_RESULT_ACCEPTED
    assert gcs.ack(gcs.command_long(31337), 31337) == M.MAV_RESULT_UNSUPPORTED


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=400), min_size=1, max_size=5))
def test_arbitrary_bytes_never_raise(datagrams: list[bytes]) -> None:
    sim = Sim()
    gcs = Gcs(sim)
    for data in datagrams:
        sim.receive(data)
        sim.receive(data + gcs.pack(gcs.mav.heartbeat_encode(6, 8, 0, 0, 0)))
    assert sim.endpoint.stats.handler_errors == 0
    assert gcs.ack(gcs.command_long(31337), 31337) == M.MAV_RESULT_UNSUPPORTED
