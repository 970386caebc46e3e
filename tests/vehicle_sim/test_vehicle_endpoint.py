"""Byte-level tests of the vehicle's MAVLink endpoint: real Vehicle, fake (sim) clock, no sockets."""

from __future__ import annotations

import itertools
import math
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import GCS_ADDR, Gcs, Sim, airborne, decode, of_type
from vehicle_sim.messages import CAPABILITIES
from vehicle_sim.modes import Mode

M = mavlink2
OTHER_ADDR = ("10.0.0.2", 40000)
PROTOCOL_VERSION_ID = 300   # not in the ardupilotmega dialect; ArduPilot cannot send it either


def test_heartbeat_content_and_rate(sim: Sim) -> None:
    sim.run(0.5)
    msgs = decode(sim.run(10.0), GCS_ADDR)
    hbs = of_type(msgs, "HEARTBEAT")
    assert len(hbs) == 10
    hb = hbs[0]
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.base_mode == 81 and hb.custom_mode == Mode.STABILIZE
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (1, 1) for m in msgs)
    seqs = [m.get_seq() for m in msgs]
    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(seqs)), "seq bumped per packet"


def test_heartbeat_armed_in_guided(sim: Sim, gcs: Gcs) -> None:
    sim.run(2.5)
    assert gcs.set_mode(Mode.GUIDED) == M.MAV_RESULT_ACCEPTED
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED
    hb = of_type(decode(sim.run(1.0), GCS_ADDR), "HEARTBEAT")[-1]
    assert (hb.base_mode, hb.custom_mode) == (217, Mode.GUIDED)


@pytest.mark.parametrize(("target", "answered"), [((1, 1), True), ((0, 0), True), ((1, 0), True),
                                                  ((2, 1), False), ((1, 50), False), ((255, 0), False)])
def test_target_filtering(sim: Sim, gcs: Gcs, target, answered: bool) -> None:
    replies = gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HEARTBEAT, target=target)
    assert bool(of_type(replies, "COMMAND_ACK")) is answered
    assert sim.endpoint.stats.ignored_target == (0 if answered else 1)


def test_unknown_command_is_unsupported_with_one_ack(gcs: Gcs) -> None:
    servo = M.MAV_CMD_DO_SET_SERVO
    assert gcs.ack(gcs.command_long(servo, 1, 1500), servo) == M.MAV_RESULT_UNSUPPORTED
    assert gcs.ack(gcs.command_long(42424), 42424) == M.MAV_RESULT_UNSUPPORTED
    replies = gcs.command_int(M.MAV_CMD_DO_SET_SERVO, M.MAV_FRAME_GLOBAL, 1, 1500)
    assert gcs.ack(replies, M.MAV_CMD_DO_SET_SERVO) == M.MAV_RESULT_UNSUPPORTED


def test_arm_disarm(sim: Sim, gcs: Gcs) -> None:
    replies = gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)   # still starting up
    assert gcs.ack(replies, M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_FAILED
    texts = [m.text for m in of_type(replies, "STATUSTEXT")]
    assert texts and all(t.startswith("Arm: ") for t in texts)
    assert gcs.arm(force=True) == M.MAV_RESULT_ACCEPTED
    assert sim.vehicle.armed
    assert gcs.ack(gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0), M.MAV_CMD_COMPONENT_ARM_DISARM) == 0
    assert not sim.vehicle.armed
    assert gcs.ack(gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 3), M.MAV_CMD_COMPONENT_ARM_DISARM) \
        == M.MAV_RESULT_UNSUPPORTED


def test_force_disarm_in_flight() -> None:
    sim, gcs = airborne()
    cmd = M.MAV_CMD_COMPONENT_ARM_DISARM
    assert gcs.ack(gcs.command_long(cmd, 0), cmd) == M.MAV_RESULT_FAILED
    assert gcs.ack(gcs.command_long(cmd, 0, 21196), cmd) == M.MAV_RESULT_ACCEPTED
    assert not sim.vehicle.armed


def test_do_set_mode(sim: Sim, gcs: Gcs) -> None:
    sim.run(2.5)
    cmd = M.MAV_CMD_DO_SET_MODE
    assert gcs.ack(gcs.command_long(cmd, 0, Mode.GUIDED), cmd) == M.MAV_RESULT_DENIED   # no custom flag
    assert sim.vehicle.telemetry().mode == Mode.STABILIZE
    assert gcs.ack(gcs.command_long(cmd, 1, 99), cmd) == M.MAV_RESULT_FAILED            # no such mode
    assert gcs.ack(gcs.command_long(cmd, 1, math.nan), cmd) == M.MAV_RESULT_DENIED
    assert gcs.set_mode(Mode.GUIDED) == M.MAV_RESULT_ACCEPTED
    assert of_type(decode(sim.run(1.0), GCS_ADDR), "HEARTBEAT")[-1].custom_mode == Mode.GUIDED
    # COMMAND_INT works too
    assert gcs.ack(gcs.command_int(cmd, M.MAV_FRAME_GLOBAL, 1, Mode.LOITER), cmd) == M.MAV_RESULT_ACCEPTED
    assert sim.vehicle.telemetry().mode == Mode.LOITER


def test_set_mode_message_has_no_ack(sim: Sim, gcs: Gcs) -> None:
    sim.run(2.5)
    assert gcs.send(gcs.mav.set_mode_encode(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.GUIDED)) == []
    assert sim.vehicle.telemetry().mode == Mode.GUIDED
    gcs.send(gcs.mav.set_mode_encode(1, 0, Mode.LOITER))   # no custom flag: ignored
    assert sim.vehicle.telemetry().mode == Mode.GUIDED
    gcs.send(gcs.mav.set_mode_encode(2, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.LOITER))  # not for us
    assert sim.vehicle.telemetry().mode == Mode.GUIDED


def test_takeoff_results(sim: Sim, gcs: Gcs) -> None:
    sim.run(2.5)
    cmd = M.MAV_CMD_NAV_TAKEOFF
    assert gcs.takeoff(5.0) == M.MAV_RESULT_FAILED                       # disarmed
    assert gcs.set_mode(Mode.GUIDED) == M.MAV_RESULT_ACCEPTED
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED
    assert gcs.ack(gcs.command_int(cmd, M.MAV_FRAME_GLOBAL, z=5.0), cmd) == M.MAV_RESULT_DENIED
    assert gcs.ack(gcs.command_long(cmd, 0, 0, 0, 0, 0, 0, math.nan), cmd) == M.MAV_RESULT_DENIED
    assert gcs.ack(gcs.command_int(cmd, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, z=5.0), cmd) == M.MAV_RESULT_ACCEPTED
    sim.run(8.0)
    assert sim.vehicle.telemetry().rel_alt_m == pytest.approx(5.0, abs=0.3)


def test_retries_are_idempotent(sim: Sim, gcs: Gcs) -> None:
    sim.run(2.5)
    assert gcs.set_mode(Mode.GUIDED) == M.MAV_RESULT_ACCEPTED
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED
    cmd = M.MAV_CMD_NAV_TAKEOFF
    first = gcs.command_long(cmd, 0, 0, 0, 0, 0, 0, 10.0)
    assert gcs.ack(first, cmd) == M.MAV_RESULT_ACCEPTED
    sim.run(1.0)   # now climbing: a fresh takeoff would fail
    for confirmation in (1, 2):
        retry = gcs.command_long(cmd, 0, 0, 0, 0, 0, 0, 10.0, confirmation=confirmation)
        assert gcs.ack(retry, cmd) == M.MAV_RESULT_ACCEPTED
    assert sim.endpoint.stats.command_retries == 2
    assert gcs.ack(gcs.command_long(cmd, 0, 0, 0, 0, 0, 0, 10.0), cmd) == M.MAV_RESULT_FAILED  # new command
    # arm retries and mode retries are plain re-ACKs too
    assert gcs.ack(gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, confirmation=1),
                   M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED
    assert gcs.set_mode(Mode.GUIDED) == M.MAV_RESULT_ACCEPTED


def test_land_and_rtl_commands() -> None:
    sim, gcs = airborne()
    assert gcs.ack(gcs.command_long(M.MAV_CMD_NAV_RETURN_TO_LAUNCH), M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
    assert sim.vehicle.telemetry().mode == Mode.RTL
    assert gcs.ack(gcs.command_long(M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan), M.MAV_CMD_NAV_LAND) == 0
    assert sim.vehicle.telemetry().mode == Mode.LAND
    for _ in range(60):
        sim.run(1.0)
        if not sim.vehicle.armed:
            break
    t = sim.vehicle.telemetry()
    assert not t.armed and t.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    hb = of_type(decode(sim.run(1.0), GCS_ADDR), "HEARTBEAT")[-1]
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED == 0


def test_request_message(sim: Sim, gcs: Gcs) -> None:
    replies = gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert [m.get_type() for m in replies] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    assert replies[0].result == M.MAV_RESULT_ACCEPTED
    caps = replies[1].capabilities
    assert caps == CAPABILITIES
    assert caps & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 and caps & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    assert bytes(replies[1].flight_custom_version).isascii()
    for unknown in (PROTOCOL_VERSION_ID, 397, 435, 77777, -1):
        replies = gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, unknown)
        assert gcs.ack(replies, M.MAV_CMD_REQUEST_MESSAGE) == M.MAV_RESULT_FAILED and len(replies) == 1
    replies = gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
    assert of_type(replies, "EXTENDED_SYS_STATE")[0].landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_autopilot_capabilities_and_legacy_request(gcs: Gcs) -> None:
    cmd = M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    replies = gcs.command_long(cmd, 1)
    assert gcs.ack(replies, cmd) == M.MAV_RESULT_ACCEPTED and of_type(replies, "AUTOPILOT_VERSION")
    replies = gcs.command_long(cmd, 0)
    assert gcs.ack(replies, cmd) == M.MAV_RESULT_FAILED and not of_type(replies, "AUTOPILOT_VERSION")
    assert of_type(gcs.send(gcs.mav.autopilot_version_request_encode(1, 1)), "AUTOPILOT_VERSION")
    assert gcs.ack(gcs.command_long(M.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1), M.MAV_CMD_REQUEST_PROTOCOL_VERSION) \
        == M.MAV_RESULT_FAILED


def test_get_home_position(sim: Sim, gcs: Gcs) -> None:
    replies = gcs.command_long(M.MAV_CMD_GET_HOME_POSITION)   # no EKF origin yet: no home (ArduPilot)
    assert [m.get_type() for m in replies] == ["COMMAND_ACK"] and replies[0].result == M.MAV_RESULT_FAILED
    sim.run(1.5)
    replies = gcs.command_long(M.MAV_CMD_GET_HOME_POSITION)
    assert [m.get_type() for m in replies] == ["COMMAND_ACK", "HOME_POSITION", "GPS_GLOBAL_ORIGIN"]
    home = sim.vehicle.telemetry().home
    for m in replies[1:]:
        assert m.latitude == round(home.lat_deg * 1e7) and m.longitude == round(home.lon_deg * 1e7)
        assert m.altitude == round(home.alt_msl_m * 1000)


def _rate_hz(sim: Sim, name: str, seconds: float = 4.0, addr=GCS_ADDR) -> float:
    return len(of_type(decode(sim.run(seconds), addr), name)) / seconds


def test_default_rates_come_from_sr0(sim: Sim) -> None:
    p = sim.vehicle.params
    assert _rate_hz(sim, "ATTITUDE") == pytest.approx(p["SR0_EXTRA1"], abs=0.3)
    assert _rate_hz(sim, "GLOBAL_POSITION_INT") == pytest.approx(p["SR0_POSITION"], abs=0.3)
    assert _rate_hz(sim, "SYS_STATUS") == pytest.approx(p["SR0_EXT_STAT"], abs=0.3)
    assert _rate_hz(sim, "EKF_STATUS_REPORT") == pytest.approx(p["SR0_EXTRA3"], abs=0.3)
    assert _rate_hz(sim, "HOME_POSITION") == 0


def test_set_message_interval(sim: Sim, gcs: Gcs) -> None:
    cmd = M.MAV_CMD_SET_MESSAGE_INTERVAL
    assert gcs.ack(gcs.command_long(cmd, M.MAVLINK_MSG_ID_ATTITUDE, 50_000), cmd) == M.MAV_RESULT_ACCEPTED
    assert _rate_hz(sim, "ATTITUDE") == pytest.approx(20.0, abs=0.5)
    assert gcs.ack(gcs.command_long(cmd, M.MAVLINK_MSG_ID_ATTITUDE, -1), cmd) == M.MAV_RESULT_ACCEPTED
    assert _rate_hz(sim, "ATTITUDE") == 0
    assert gcs.ack(gcs.command_long(cmd, M.MAVLINK_MSG_ID_ATTITUDE, 0), cmd) == M.MAV_RESULT_ACCEPTED
    assert _rate_hz(sim, "ATTITUDE") == pytest.approx(sim.vehicle.params["SR0_EXTRA1"], abs=0.5)
    assert gcs.ack(gcs.command_long(cmd, M.MAVLINK_MSG_ID_HOME_POSITION, 1_000_000), cmd) == M.MAV_RESULT_ACCEPTED
    assert _rate_hz(sim, "HOME_POSITION") == pytest.approx(1.0, abs=0.25)
    assert gcs.ack(gcs.command_long(cmd, PROTOCOL_VERSION_ID, 1e6), cmd) == M.MAV_RESULT_DENIED
    assert gcs.ack(gcs.command_long(cmd, M.MAVLINK_MSG_ID_ATTITUDE, 1e6, 1), cmd) == M.MAV_RESULT_DENIED
    replies = gcs.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert of_type(replies, "MESSAGE_INTERVAL")[0].interval_us == 1_000_000


def test_request_data_stream_is_per_peer(sim: Sim, gcs: Gcs) -> None:
    other = Gcs(sim, addr=OTHER_ADDR, sysid=254)
    other.heartbeat()
    assert _rate_hz(sim, "ATTITUDE", addr=OTHER_ADDR) == 0          # SR1_* default 0, as ArduPilot
    assert _rate_hz(sim, "HEARTBEAT", addr=OTHER_ADDR) == pytest.approx(1.0, abs=0.3)
    other.send(other.mav.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_ALL, 10, 1))
    assert _rate_hz(sim, "ATTITUDE", addr=OTHER_ADDR) == pytest.approx(10.0, abs=0.5)
    assert _rate_hz(sim, "GLOBAL_POSITION_INT", addr=OTHER_ADDR) == pytest.approx(10.0, abs=0.5)
    assert _rate_hz(sim, "ATTITUDE") == pytest.approx(sim.vehicle.params["SR0_EXTRA1"], abs=0.3)   # untouched
    other.send(other.mav.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_POSITION, 10, 0))
    assert _rate_hz(sim, "GLOBAL_POSITION_INT", addr=OTHER_ADDR) == 0
    assert _rate_hz(sim, "ATTITUDE", addr=OTHER_ADDR) == pytest.approx(10.0, abs=0.5)


def test_sr_param_change_applies_at_once(sim: Sim, gcs: Gcs) -> None:
    gcs.send(gcs.mav.param_set_encode(1, 1, b"SR0_EXTRA1", 10.0, M.MAV_PARAM_TYPE_INT16))
    assert _rate_hz(sim, "ATTITUDE") == pytest.approx(10.0, abs=0.5)


def test_timesync(sim: Sim, gcs: Gcs) -> None:
    sim.run(1.0)
    replies = gcs.send(gcs.mav.timesync_encode(0, 123456789))
    assert len(replies) == 1 and replies[0].get_type() == "TIMESYNC"
    assert replies[0].ts1 == 123456789 and replies[0].tc1 == round(sim.now * 1e9)
    assert gcs.send(gcs.mav.timesync_encode(5, 1)) == []    # a reply to someone's request: ignored


def test_status_texts_go_to_all_peers(sim: Sim, gcs: Gcs) -> None:
    other = Gcs(sim, addr=OTHER_ADDR, sysid=254)
    other.heartbeat()
    sim.run(2.5)
    out = sim.receive(gcs.pack(gcs.mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0,
                                                           M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.GUIDED,
                                                           0, 0, 0, 0, 0)))
    for addr in (GCS_ADDR, OTHER_ADDR):
        assert "Mode GUIDED" in [m.text for m in of_type(decode(out, addr), "STATUSTEXT")]


def test_gcs_heartbeat_reaches_vehicle(recording_sim: Sim) -> None:
    gcs = Gcs(recording_sim)
    gcs.heartbeat()
    Gcs(recording_sim, addr=OTHER_ADDR, sysid=7).send(gcs.mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, 3, 0, 0, 0))
    assert recording_sim.link_vehicle.of("gcs_heartbeat") == [((255,), {})]


def test_learned_peers_get_telemetry_and_replies_go_to_asker(sim: Sim, gcs: Gcs) -> None:
    other = Gcs(sim, addr=OTHER_ADDR, sysid=254)
    replies = sim.receive(other.pack(other.mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                                   M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)),
                          OTHER_ADDR)
    assert {addr for _, addr in replies} == {OTHER_ADDR}
    assert set(sim.endpoint.peers) == {GCS_ADDR, OTHER_ADDR}


# ------------------------------------------------------------------ parameter protocol
def _param_values(msgs):
    return of_type(msgs, "PARAM_VALUE")


def test_param_request_list_banner_then_paced_values(sim: Sim, gcs: Gcs) -> None:
    n = len(sim.vehicle.params)
    first = gcs.send(gcs.mav.param_request_list_encode(1, 1))
    assert first and all(m.get_type() == "STATUSTEXT" for m in first)
    assert first[0].text.startswith("ArduCopter V4")
    sim.vehicle.step()
    burst = _param_values(decode(sim.endpoint.tick(sim.now), GCS_ADDR))
    assert 0 < len(burst) < n, "paced, not all in one burst"
    values = burst + _param_values(decode(sim.run(1.0), GCS_ADDR))
    assert sorted(v.param_index for v in values) == list(range(n))
    assert all(v.param_count == n for v in values)
    by_name = {v.param_id: v for v in values}
    assert by_name["DISARM_DELAY"].param_type == M.MAV_PARAM_TYPE_INT8
    assert by_name["DISARM_DELAY"].param_value == 10.0                       # C-cast float
    assert by_name["MAV_SYSID"].param_value == 1.0


def test_param_request_read(sim: Sim, gcs: Gcs) -> None:
    (v,) = gcs.send(gcs.mav.param_request_read_encode(1, 1, b"FOLL_SYSID", -1))
    assert (v.param_id, v.param_index, v.param_value) == ("FOLL_SYSID", 65535, 0.0)
    (v,) = gcs.send(gcs.mav.param_request_read_encode(1, 1, b"SYSID_THISMAV", -1))
    assert (v.param_id, v.param_value) == ("SYSID_THISMAV", 1.0)
    (v,) = gcs.send(gcs.mav.param_request_read_encode(1, 1, b"", 3))
    assert v.param_index == 3 and v.param_id == sim.vehicle.params.name_at(3)
    assert gcs.send(gcs.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1)) == []
    assert gcs.send(gcs.mav.param_request_read_encode(1, 1, b"", 30000)) == []
    assert gcs.send(gcs.mav.param_request_read_encode(2, 1, b"FOLL_SYSID", -1)) == []   # other vehicle


def test_param_set(sim: Sim, gcs: Gcs) -> None:
    other = Gcs(sim, addr=OTHER_ADDR, sysid=254)
    other.heartbeat()
    out = sim.receive(gcs.pack(gcs.mav.param_set_encode(1, 1, b"GUID_TIMEOUT", 2.0, M.MAV_PARAM_TYPE_REAL32)))
    for addr in (GCS_ADDR, OTHER_ADDR):          # echoed to every peer, index −1
        (v,) = decode(out, addr)
        assert (v.param_id, v.param_value, v.param_index) == ("GUID_TIMEOUT", 2.0, 65535)
        assert v.param_count == len(sim.vehicle.params)
    assert sim.vehicle.params["GUID_TIMEOUT"] == 2.0
    (v,) = gcs.send(gcs.mav.param_set_encode(1, 1, b"FOLL_SYSID", 3.0, M.MAV_PARAM_TYPE_REAL32))
    assert v.param_type == M.MAV_PARAM_TYPE_INT16 and v.param_value == 3.0   # type from the table
    assert gcs.send(gcs.mav.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1.0, 9)) == []
    assert gcs.send(gcs.mav.param_set_encode(1, 1, b"GUID_TIMEOUT", math.nan, 9)) == []
    assert gcs.send(gcs.mav.param_set_encode(1, 1, b"GUID_TIMEOUT", math.inf, 9)) == []
    assert sim.vehicle.params["GUID_TIMEOUT"] == 2.0


def test_param_set_read_only(sim: Sim, gcs: Gcs) -> None:
    other = Gcs(sim, addr=OTHER_ADDR, sysid=254)
    other.heartbeat()
    out = sim.receive(gcs.pack(gcs.mav.param_set_encode(1, 1, b"MAV_SYSID", 7.0, M.MAV_PARAM_TYPE_INT16)))
    assert decode(out, OTHER_ADDR) == []
    text, value = decode(out, GCS_ADDR)
    assert text.get_type() == "STATUSTEXT" and text.text.startswith("Param write denied")
    assert (value.param_id, value.param_value) == ("MAV_SYSID", 1.0)
    assert sim.vehicle.params["MAV_SYSID"] == 1


# ------------------------------------------------------------------ FTP and missions
def _ftp(gcs: Gcs, opcode: int, seq: int = 7):
    payload = bytearray(251)
    struct.pack_into("<HBBBBBxI", payload, 0, seq, 0, opcode, 0, 0, 0, 0)
    name = b"@PARAM/param.pck"
    payload[4] = len(name)
    payload[12:12 + len(name)] = name
    return gcs.send(gcs.mav.file_transfer_protocol_encode(0, 1, 1, list(payload)))


@pytest.mark.parametrize(("opcode", "error"), [(M.MAV_FTP_OPCODE_OPENFILERO, M.MAV_FTP_ERR_FILENOTFOUND),
                                               (M.MAV_FTP_OPCODE_READFILE, M.MAV_FTP_ERR_UNKNOWNCOMMAND),
                                               (M.MAV_FTP_OPCODE_TERMINATESESSION, M.MAV_FTP_ERR_UNKNOWNCOMMAND)])
def test_ftp_nak(gcs: Gcs, opcode: int, error: int) -> None:
    (reply,) = _ftp(gcs, opcode)
    p = bytes(reply.payload)
    seq, _session, op, size, req_opcode = struct.unpack_from("<HBBBB", p)
    assert (seq, op, size, req_opcode, p[12]) == (8, M.MAV_FTP_OPCODE_NAK, 1, opcode, error)
    assert (reply.target_system, reply.target_component) == (255, 190)


def test_mission_count_echoes_type(gcs: Gcs) -> None:
    for mission_type, count in ((M.MAV_MISSION_TYPE_MISSION, 1), (M.MAV_MISSION_TYPE_FENCE, 0),
                                (M.MAV_MISSION_TYPE_RALLY, 0)):
        (reply,) = gcs.send(gcs.mav.mission_request_list_encode(1, 1, mission_type))
        assert reply.get_type() == "MISSION_COUNT"
        assert (reply.count, reply.mission_type, reply.target_system) == (count, mission_type, 255)


def test_mission_item_zero_is_home(sim: Sim, gcs: Gcs) -> None:
    (item,) = gcs.send(gcs.mav.mission_request_int_encode(1, 1, 0, M.MAV_MISSION_TYPE_MISSION))
    home = sim.vehicle.telemetry().home
    assert item.get_type() == "MISSION_ITEM_INT" and item.seq == 0 and item.command == M.MAV_CMD_NAV_WAYPOINT
    assert (item.x, item.y) == (round(home.lat_deg * 1e7), round(home.lon_deg * 1e7))
    (ack,) = gcs.send(gcs.mav.mission_request_int_encode(1, 1, 1, M.MAV_MISSION_TYPE_MISSION))
    assert ack.get_type() == "MISSION_ACK" and ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    (ack,) = gcs.send(gcs.mav.mission_count_encode(1, 1, 0, M.MAV_MISSION_TYPE_FENCE))
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == M.MAV_MISSION_TYPE_FENCE


# ------------------------------------------------------------------ telemetry content
def test_telemetry_consistent_while_flying() -> None:
    sim, gcs = airborne(5.0)
    assert sim.vehicle.telemetry().rel_alt_m == pytest.approx(5.0, abs=0.3)
    assert gcs.velocity(0, 0, 0) == []       # never ACKed
    for _ in range(80):                      # 8 s north at 3 m/s, turning at 0.2 rad/s
        gcs.velocity(3.0, 0.0, 0.0, yaw_rate=0.2)
        sim.run(0.1)
    msgs = decode(sim.run(1.0), GCS_ADDR)  # ≥ one period of every default stream (EXT_STAT is 2 Hz)
    gpi, lpn = of_type(msgs, "GLOBAL_POSITION_INT")[-1], of_type(msgs, "LOCAL_POSITION_NED")[-1]
    assert lpn.x > 15.0 and abs(lpn.y) < 1.0
    home = sim.vehicle.telemetry().home
    assert (gpi.lat - round(home.lat_deg * 1e7)) * 1e-7 * 111_320 == pytest.approx(lpn.x, abs=0.5)
    assert gpi.relative_alt / 1000 == pytest.approx(-lpn.z, abs=0.05)
    assert gpi.alt / 1000 == pytest.approx(home.alt_msl_m - lpn.z, abs=0.05)
    att = of_type(msgs, "ATTITUDE")[-1]
    assert gpi.hdg == round(math.degrees(att.yaw) * 100) % 36000
    assert att.yaw > 1.0
    target = of_type(msgs, "POSITION_TARGET_LOCAL_NED")
    assert target and target[-1].type_mask == 0x0FC7
    sys_status = of_type(msgs, "SYS_STATUS")[-1]
    prearm = M.MAV_SYS_STATUS_PREARM_CHECK
    assert sys_status.onboard_control_sensors_health & prearm
    # No fence is present, and it reads healthy (not breached), as on ArduPilot.
    assert not sys_status.onboard_control_sensors_present & M.MAV_SYS_STATUS_GEOFENCE
    assert sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
    assert sys_status.voltage_battery > 9000
    assert of_type(msgs, "EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_IN_AIR
    assert of_type(msgs, "HEARTBEAT")[-1].system_status == M.MAV_STATE_ACTIVE
    assert of_type(msgs, "VFR_HUD")[-1].groundspeed > 2.0
    assert sim.endpoint.stats.handler_errors == 0


def test_prearm_bit_and_gps_fix(sim: Sim) -> None:
    msgs = decode(sim.run(0.4), GCS_ADDR)   # before the GPS fix (0.48 s by default)
    prearm = M.MAV_SYS_STATUS_PREARM_CHECK
    s = of_type(msgs, "SYS_STATUS")[-1]
    assert s.onboard_control_sensors_present & prearm and s.onboard_control_sensors_enabled & prearm
    assert not s.onboard_control_sensors_health & prearm
    assert of_type(msgs, "GPS_RAW_INT")[-1].fix_type < M.GPS_FIX_TYPE_3D_FIX
    msgs = decode(sim.run(2.0), GCS_ADDR)
    assert of_type(msgs, "SYS_STATUS")[-1].onboard_control_sensors_health & prearm
    assert of_type(msgs, "GPS_RAW_INT")[-1].fix_type == M.GPS_FIX_TYPE_3D_FIX
    assert not of_type(msgs, "POSITION_TARGET_LOCAL_NED")   # not in GUIDED


def test_setpoints_outside_guided_are_dropped(sim: Sim, gcs: Gcs) -> None:
    sim.run(2.5)
    gcs.arm()
    assert gcs.velocity(1.0, 0.0, 0.0) == []
    sim.run(1.0)
    assert sim.vehicle.telemetry().pos_ned_m[0] == pytest.approx(0.0, abs=0.01)
