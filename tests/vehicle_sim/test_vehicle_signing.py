"""MAVLink 2 signing in the vehicle endpoint: byte level, sim time and a fake wall clock.

The ground station side signs with pymavlink's own implementation, so the two are checked
against each other rather than against themselves.
"""

from __future__ import annotations

import hashlib
import itertools

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire import NEW_STREAM_MAX_BEHIND, Signing, key_from_passphrase, wall_timestamp
from tests.support.vsim_wire import GCS_ADDR, FakeClock, Gcs, Sim, decode, of_type
from vehicle_sim.endpoint import Endpoint

M = mavlink2
KEY = key_from_passphrase("swarm-passphrase")
OTHER_KEY = key_from_passphrase("not-it")
OTHER_ADDR = ("10.0.0.2", 40000)
WALL_T0 = 1_800_000_000.0   # 2027-01-15, unix seconds


def signing_sim(key: bytes | None = KEY, clock: FakeClock | None = None) -> Sim:
    sim = Sim()
    clock = clock or FakeClock(WALL_T0)
    sim.clock = clock
    signing = None if key is None else Signing(key, clock=clock)
    sim.endpoint = Endpoint(sim.vehicle, 1, outputs=[GCS_ADDR], signing=signing, signing_clock=clock)
    return sim


def sign(gcs: Gcs, key: bytes | None, timestamp: int | None = None, link_id: int = 0) -> Gcs:
    s = gcs.mav.signing
    s.secret_key, s.sign_outgoing, s.link_id = key, key is not None, link_id
    s.timestamp = wall_timestamp(WALL_T0) if timestamp is None else timestamp
    return gcs


def verifying_parser(key: bytes) -> mavlink2.MAVLink:
    p = mavlink2.MAVLink(None)
    p.signing.secret_key = key
    p.signing.timestamp = wall_timestamp(WALL_T0)
    return p


def arm_command(gcs: Gcs):
    return gcs.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 2989, 0, 0, 0, 0, 0)


def acks(replies) -> list:
    return of_type(replies, "COMMAND_ACK")


def setup_signing(gcs: Gcs, key: bytes, timestamp: int):
    return gcs.mav.setup_signing_encode(1, 1, list(key), timestamp)


# ------------------------------------------------------------------ signed exchange
def test_signed_exchange_every_packet_signed_and_verifiable() -> None:
    sim = signing_sim()
    gcs = sign(Gcs(sim), KEY)
    sim.run(2.5)
    replies = gcs.send(arm_command(gcs))
    assert gcs.ack(replies, M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED
    assert sim.vehicle.armed
    out = sim.run(2.0)
    # Every packet sent is signed with our key (pymavlink's check), link_id 0 on channel 0,
    # timestamps strictly increasing, starting from the wall clock.
    rx = verifying_parser(KEY)
    stamps = []
    for data, _ in sim.sent:
        (msg,) = rx.parse_buffer(data)
        assert msg.get_signed() and msg._link_id == 0
        stamps.append(int.from_bytes(bytes(msg.get_msgbuf()[-12:-6]), "little"))
    assert stamps[0] == wall_timestamp(WALL_T0)
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert of_type(decode(out, GCS_ADDR), "HEARTBEAT")
    st = sim.endpoint.stats
    assert (st.rx_unsigned, st.rx_bad_signature, st.rx_replayed, st.handler_errors) == (0, 0, 0, 0)


def test_timestamps_monotonic_even_if_the_wall_clock_steps_back() -> None:
    clock = FakeClock(WALL_T0)
    sim = signing_sim(clock=clock)
    sim.run(1.0)
    last = max(int.from_bytes(bytes(d[-12:-6]), "little") for d, _ in sim.sent)
    clock.t -= 3600.0
    first_after = int.from_bytes(bytes(sim.run(1.0)[0][0][-12:-6]), "little")
    assert first_after == last + 1
    clock.t += 7200.0   # and it follows the clock forwards
    assert int.from_bytes(bytes(sim.run(1.0)[0][0][-12:-6]), "little") == wall_timestamp(clock.t)


# ------------------------------------------------------------------ rejects
def test_unsigned_command_is_ignored_and_counted() -> None:
    sim = signing_sim()
    sim.run(2.5)
    gcs = Gcs(sim, addr=OTHER_ADDR)   # no key
    assert gcs.heartbeat() == []
    assert gcs.send(arm_command(gcs)) == []
    assert not sim.vehicle.armed
    st = sim.endpoint.stats
    assert st.rx_unsigned == 2 and st.commands == 0
    assert OTHER_ADDR not in sim.endpoint.peers, "an unsigned sender never becomes a peer"
    assert not [d for d, a in sim.run(2.0) if a == OTHER_ADDR]


def test_unsigned_radio_status_is_accepted() -> None:
    sim = signing_sim()
    gcs = Gcs(sim)
    before = sim.endpoint.stats.rx_packets
    gcs.send(gcs.mav.radio_status_encode(200, 190, 100, 10, 5, 0, 0))
    st = sim.endpoint.stats
    assert st.rx_packets == before + 1 and st.rx_unsigned == 0


def test_wrong_key_is_rejected() -> None:
    sim = signing_sim()
    sim.run(2.5)
    gcs = sign(Gcs(sim, addr=OTHER_ADDR), OTHER_KEY)
    assert gcs.send(arm_command(gcs)) == []
    assert not sim.vehicle.armed
    assert sim.endpoint.stats.rx_bad_signature == 1
    assert OTHER_ADDR not in sim.endpoint.peers


def test_replay_is_rejected() -> None:
    sim = signing_sim()
    sim.run(2.5)
    gcs = sign(Gcs(sim), KEY)
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED
    disarm = gcs.pack(gcs.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0))
    assert acks(decode(sim.receive(disarm), GCS_ADDR))   # captured on the way: accepted once
    assert not sim.vehicle.armed
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED
    # The captured DISARM replayed, from the same address and from another one: both dropped.
    assert sim.receive(disarm) == []
    assert sim.receive(disarm, OTHER_ADDR) == []
    assert sim.vehicle.armed
    assert sim.endpoint.stats.rx_replayed == 2


def test_new_stream_more_than_a_minute_behind_is_rejected() -> None:
    sim = signing_sim()
    sim.run(2.5)
    behind = wall_timestamp(WALL_T0) - NEW_STREAM_MAX_BEHIND - 1
    stale = sign(Gcs(sim, addr=OTHER_ADDR, sysid=254), KEY, timestamp=behind)
    assert stale.send(arm_command(stale)) == []
    assert sim.endpoint.stats.rx_replayed == 1
    fresh = sign(Gcs(sim, addr=OTHER_ADDR, sysid=253), KEY, timestamp=wall_timestamp(WALL_T0) - 100_000)
    assert fresh.ack(fresh.send(arm_command(fresh)), M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED


def test_forged_packet_does_not_lock_out_the_real_sender() -> None:
    # pymavlink would record the forged timestamp before checking the signature.
    sim = signing_sim()
    sim.run(2.5)
    forger = sign(Gcs(sim, addr=OTHER_ADDR), OTHER_KEY, timestamp=2**47)
    assert forger.send(arm_command(forger)) == []
    gcs = sign(Gcs(sim), KEY)
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED


# ------------------------------------------------------------------ SETUP_SIGNING
def test_setup_signing_refused_while_armed() -> None:
    sim = signing_sim(key=None)
    gcs = Gcs(sim)
    sim.run(2.5)
    assert gcs.arm(force=True) == M.MAV_RESULT_ACCEPTED
    replies = gcs.send(setup_signing(gcs, KEY, wall_timestamp(WALL_T0)))
    texts = [m.text for m in of_type(replies, "STATUSTEXT")]
    assert texts == ["Won't setup signing when armed"]
    assert not acks(replies)
    assert sim.endpoint.signing is None
    assert gcs.ack(gcs.send(arm_command(gcs)), M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED


def test_setup_signing_disarmed_sets_the_key_for_all_peers() -> None:
    sim = signing_sim(key=None)
    gcs = Gcs(sim)
    other = Gcs(sim, addr=OTHER_ADDR, sysid=254)
    sim.run(2.5)
    other.heartbeat()
    stamp = wall_timestamp(WALL_T0) + 500_000
    assert gcs.send(setup_signing(gcs, KEY, stamp)) == []   # no ACK, as ArduPilot
    assert sim.endpoint.signing is not None and sim.endpoint.stats.signing_setups == 1
    assert gcs.send(arm_command(gcs)) == [] and not sim.vehicle.armed    # unsigned now dropped
    # Everything now goes out signed, to both peers, from the timestamp it was given.
    out = sim.run(1.0)
    rx = verifying_parser(KEY)
    for addr in (GCS_ADDR, OTHER_ADDR):
        data = [d for d, a in out if a == addr]
        assert data
        assert all(rx.parse_buffer(d)[0].get_signed() for d in data)
    assert int.from_bytes(bytes(out[0][0][-12:-6]), "little") >= stamp
    sign(gcs, KEY, timestamp=stamp + 100)
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED


def test_setup_signing_with_zero_key_and_timestamp_disables() -> None:
    sim = signing_sim()
    gcs = sign(Gcs(sim), KEY)
    sim.run(2.5)
    assert gcs.send(setup_signing(gcs, bytes(32), 0)) == []
    assert sim.endpoint.signing is None
    sign(gcs, None)
    out = sim.run(1.0)
    assert out and all(not d[2] & 0x01 for d, _ in out), "outgoing no longer signed"
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED   # unsigned accepted again


def test_setup_signing_unsigned_to_a_signing_vehicle_is_dropped() -> None:
    sim = signing_sim()
    gcs = Gcs(sim)
    gcs.send(setup_signing(gcs, bytes(32), 0))
    assert sim.endpoint.signing is not None and sim.endpoint.stats.rx_unsigned == 1


def test_zero_key_with_a_timestamp_is_a_key() -> None:
    sim = signing_sim(key=None)
    gcs = Gcs(sim)
    gcs.send(setup_signing(gcs, bytes(32), 1))
    assert sim.endpoint.signing is not None


# ------------------------------------------------------------------ the key stays private
def test_key_is_sha256_of_the_passphrase_and_never_in_a_repr() -> None:
    assert hashlib.sha256(b"swarm-passphrase").digest() == KEY
    sim = signing_sim()
    for text in (repr(sim.endpoint.signing), repr(sim.endpoint.stats), str(sim.endpoint.stats.as_dict())):
        assert KEY.hex() not in text and repr(KEY) not in text
    with pytest.raises(ValueError):
        Signing(b"short")
