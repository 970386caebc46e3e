"""The mission protocol and AUTO, in process: real Vehicle + Endpoint in sim time, a scripted GCS."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support import missions
from tests.support.vsim_wire import GCS_ADDR, Gcs, Sim, airborne, decode, of_type
from vehicle_sim.modes import Mode

M = mavlink2
OTHER = ("10.0.0.9", 4444)


def _count(gcs: Gcs) -> int:
    (reply,) = gcs.send(gcs.mav.mission_request_list_encode(1, 1, M.MAV_MISSION_TYPE_MISSION))
    return int(reply.count)


def _download(gcs: Gcs) -> list:
    items = []
    for seq in range(_count(gcs)):
        (item,) = gcs.send(gcs.mav.mission_request_int_encode(1, 1, seq, M.MAV_MISSION_TYPE_MISSION))
        assert item.get_type() == "MISSION_ITEM_INT" and item.seq == seq
        items.append(item)
    return items


def test_upload_download_round_trip(sim: Sim, gcs: Gcs) -> None:
    sim.run(2.5)
    items = missions.square(sim.vehicle.home, land=True)
    items[0] = items[0]._replace(x=0, y=0)   # what a planner sends as item 0 is not kept: home is
    assert missions.upload(gcs.send, items) == M.MAV_MISSION_ACCEPTED
    assert "Flight plan received" in [m.text for m in of_type(decode(sim.sent, GCS_ADDR), "STATUSTEXT")]
    got = _download(gcs)
    assert len(got) == len(items)
    home = sim.vehicle.home
    assert (got[0].x, got[0].y) == (round(home.lat_deg * 1e7), round(home.lon_deg * 1e7))
    for sent, back in zip(items[1:], got[1:], strict=True):
        # frames as ArduCopter reports them: above home 3 (uploaded as 6), DO commands 0
        frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT if sent.frame == missions.REL else M.MAV_FRAME_GLOBAL
        assert (back.command, back.frame, back.x, back.y) == (sent.command, frame, sent.x, sent.y)
        assert (back.param1, back.param2, back.z) == pytest.approx((sent.param1, sent.param2, sent.z))
    (legacy,) = gcs.send(gcs.mav.mission_request_encode(1, 1, 3, M.MAV_MISSION_TYPE_MISSION))
    assert legacy.get_type() == "MISSION_ITEM" and legacy.x == pytest.approx(items[3].x / 1e7)


def test_clear_all_and_count_zero_clear(sim: Sim, gcs: Gcs) -> None:
    items = missions.square(sim.vehicle.home)
    assert missions.upload(gcs.send, items) == M.MAV_MISSION_ACCEPTED
    assert _count(gcs) == len(items)
    (ack,) = gcs.send(gcs.mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_MISSION))
    assert ack.type == M.MAV_MISSION_ACCEPTED and _count(gcs) == 1   # home stays
    assert missions.upload(gcs.send, items) == M.MAV_MISSION_ACCEPTED
    (ack,) = gcs.send(gcs.mav.mission_count_encode(1, 1, 0, M.MAV_MISSION_TYPE_MISSION))
    assert ack.type == M.MAV_MISSION_ACCEPTED and _count(gcs) == 1


def test_upload_errors_as_ardupilot(sim: Sim, gcs: Gcs) -> None:
    other = Gcs(sim, addr=OTHER, sysid=254, compid=1)
    items = missions.square(sim.vehicle.home)
    (req,) = gcs.send(gcs.mav.mission_count_encode(1, 1, len(items), M.MAV_MISSION_TYPE_MISSION))
    assert (req.get_type(), req.seq) == ("MISSION_REQUEST", 0)     # ArduCopter asks with MISSION_REQUEST
    (ack,) = gcs.send(missions.message(items[1], 1))                   # not the one asked for
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    (ack,) = other.send(other.mav.mission_count_encode(1, 1, 2, M.MAV_MISSION_TYPE_MISSION))
    assert ack.type == M.MAV_MISSION_DENIED                            # someone else is uploading
    (ack,) = other.send(other.mav.mission_request_list_encode(1, 1, M.MAV_MISSION_TYPE_MISSION))
    assert ack.type == M.MAV_MISSION_DENIED
    (ack,) = gcs.send(gcs.mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_MISSION))
    assert ack.type == M.MAV_MISSION_ERROR
    (req,) = gcs.send(missions.message(items[0], 0))
    assert req.seq == 1
    servo = missions.Item(M.MAV_CMD_DO_SET_SERVO, M.MAV_FRAME_MISSION, 5, 1500)
    (ack,) = gcs.send(missions.message(servo, 1))                      # not flown by vehicle_sim: ends it
    assert ack.type == M.MAV_MISSION_UNSUPPORTED
    assert _count(gcs) == 1                                            # nothing was stored
    local = missions.Item(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_LOCAL_NED)
    assert missions.upload(gcs.send, [items[0], local]) == M.MAV_MISSION_UNSUPPORTED_FRAME


def test_upload_resends_requests_then_times_out(sim: Sim, gcs: Gcs) -> None:
    gcs.send(gcs.mav.mission_count_encode(1, 1, 3, M.MAV_MISSION_TYPE_MISSION))
    got = of_type(decode(sim.run(9.0), GCS_ADDR), "MISSION_REQUEST")
    assert 6 <= len(got) <= 8 and all(r.seq == 0 for r in got)        # about once a second
    (ack,) = of_type(decode(sim.sent, GCS_ADDR), "MISSION_ACK")
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert of_type(decode(sim.run(3.0), GCS_ADDR), "MISSION_REQUEST") == []


def test_auto_refused_without_mission_or_takeoff(sim: Sim, gcs: Gcs) -> None:
    sim.run(2.5)
    assert gcs.set_mode(Mode.AUTO) == M.MAV_RESULT_FAILED
    assert missions.upload(gcs.send, missions.square(sim.vehicle.home, takeoff=False)) == M.MAV_MISSION_ACCEPTED
    assert gcs.set_mode(Mode.GUIDED) == M.MAV_RESULT_ACCEPTED
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED
    replies = gcs.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.AUTO)
    assert gcs.ack(replies, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_FAILED
    assert [(m.severity, m.text) for m in of_type(replies, "STATUSTEXT")] == [
        (M.MAV_SEVERITY_CRITICAL, "Auto: Missing Takeoff Cmd")]


def _fly(sim: Sim, seconds: float, times: dict | None = None) -> tuple[list, list]:
    """Step ``seconds``; the vehicle's (t, n, e, d, speed, yaw) every 0.1 s and the messages sent
    (``times``: filled with each message's sim time, by id)."""
    path, msgs = [], []
    for _ in range(round(seconds / 0.1)):
        got = decode(sim.run(0.1), GCS_ADDR)
        msgs += got
        if times is not None:
            times.update({id(m): sim.now for m in got})
        t = sim.vehicle.telemetry()
        path.append((sim.now, *t.pos_ned_m, math.hypot(*t.vel_ned_m_s[:2]), t.attitude_rad[2]))
    return path, msgs


def test_auto_square_in_the_air() -> None:
    """GUIDED takeoff, upload, AUTO: the legs are flown straight at DO_CHANGE_SPEED's 5 m/s, nose
    along the leg, corners rounded without a stop, every waypoint reached in order; then it holds."""
    sim, gcs = airborne(10.0)
    assert missions.upload(gcs.send, missions.square(sim.vehicle.home, takeoff=False)) == M.MAV_MISSION_ACCEPTED
    assert gcs.set_mode(Mode.AUTO) == M.MAV_RESULT_ACCEPTED
    path, msgs = _fly(sim, 60.0)
    assert [m.seq for m in of_type(msgs, "MISSION_ITEM_REACHED")] == [1, 2, 3, 4, 5]   # 1: DO_CHANGE_SPEED
    texts = [m.text for m in of_type(msgs, "STATUSTEXT")]
    assert "Mission: 3 WP" in texts and "Reached command #5" in texts
    # 20..30 m along each leg: back on the line after the corner, at speed, nose along the leg
    legs = [((0, 0), (40, 0)), ((40, 0), (40, 40)), ((40, 40), (0, 40)), ((0, 40), (0, 0))]
    for (a, b) in legs:
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        mid = [p for p in path if _along(p, a, b) is not None]
        assert len(mid) > 15
        assert max(abs(_cross(p, a, b)) for p in mid) < 0.1
        assert all(p[4] == pytest.approx(5.0, abs=0.2) for p in mid)
        assert all(abs(math.remainder(p[5] - heading, math.tau)) < 0.05 for p in mid)
        assert all(p[3] == pytest.approx(-10.0, abs=0.2) for p in mid)
    corner = min((p for p in path if 15 < p[0] < 30), key=lambda p: math.hypot(p[1] - 40, p[2]))
    assert corner[4] > 1.5, "corners are flown through, not stopped at"
    end = path[-1]
    assert math.hypot(end[1], end[2]) < 1.0 and end[4] < 0.1
    cur = of_type(msgs, "MISSION_CURRENT")[-1]
    assert (cur.seq, cur.total, cur.mission_state, cur.mission_mode) == (5, 5, M.MISSION_STATE_COMPLETE, 1)
    assert sim.vehicle.mode == Mode.AUTO and sim.vehicle.armed


def _along(p, a, b) -> float | None:
    length = math.dist(a, b)
    s = ((p[1] - a[0]) * (b[0] - a[0]) + (p[2] - a[1]) * (b[1] - a[1])) / length
    return s if 20.0 <= s <= length - 10.0 and abs(_cross(p, a, b)) < 5.0 else None


def _cross(p, a, b) -> float:
    length = math.dist(a, b)
    return (-(p[1] - a[0]) * (b[1] - a[1]) + (p[2] - a[1]) * (b[0] - a[0])) / length


def test_mission_start_takes_off_loiters_and_lands() -> None:
    """MISSION_START from the ground: NAV_TAKEOFF, a waypoint, LOITER_TIME 3 s, LAND; disarmed at the end."""
    sim = Sim()
    gcs = Gcs(sim)
    sim.run(2.5)
    home = sim.vehicle.home
    items = [missions.square(home)[0], missions.Item(M.MAV_CMD_NAV_TAKEOFF, z=6.0),
             missions.at(home, 10.0, 0.0, 6.0), missions.at(home, 10.0, 0.0, 6.0, M.MAV_CMD_NAV_LOITER_TIME, 3.0),
             missions.Item(M.MAV_CMD_NAV_LAND)]
    assert missions.upload(gcs.send, items) == M.MAV_MISSION_ACCEPTED
    assert gcs.set_mode(Mode.GUIDED) == M.MAV_RESULT_ACCEPTED and gcs.arm() == M.MAV_RESULT_ACCEPTED
    replies = gcs.command_long(M.MAV_CMD_MISSION_START)
    assert gcs.ack(replies, M.MAV_CMD_MISSION_START) == M.MAV_RESULT_ACCEPTED
    times: dict = {}
    path, msgs = _fly(sim, 60.0, times)
    reached = [(m.seq, times[id(m)]) for m in of_type(msgs, "MISSION_ITEM_REACHED")]
    assert [s for s, _t in reached] == [1, 2, 3, 4]
    assert reached[2][1] - reached[1][1] >= 3.0                       # the loiter held its 3 s
    assert max(-p[3] for p in path) == pytest.approx(6.0, abs=0.3)
    assert not sim.vehicle.armed and sim.vehicle.landed
    n, e, _d = sim.vehicle.telemetry().pos_ned_m
    assert math.hypot(n - 10.0, e) < 1.0


def test_leaving_and_reentering_auto_resumes() -> None:
    sim, gcs = airborne(10.0)
    assert missions.upload(gcs.send, missions.square(sim.vehicle.home, takeoff=False)) == M.MAV_MISSION_ACCEPTED
    assert gcs.set_mode(Mode.AUTO) == M.MAV_RESULT_ACCEPTED
    _fly(sim, 14.0)                                                    # on the second leg
    assert gcs.set_mode(Mode.LOITER) == M.MAV_RESULT_ACCEPTED
    _path, msgs = _fly(sim, 3.0)
    assert of_type(msgs, "MISSION_CURRENT")[-1].mission_state == M.MISSION_STATE_PAUSED
    assert gcs.set_mode(Mode.AUTO) == M.MAV_RESULT_ACCEPTED
    _path, msgs = _fly(sim, 50.0)
    assert [m.seq for m in of_type(msgs, "MISSION_ITEM_REACHED")] == [3, 4, 5]   # at its current command, speed kept


def test_rtl_item_returns_home_and_lands() -> None:
    sim, gcs = airborne(10.0)
    home = sim.vehicle.home
    items = [missions.square(home)[0], missions.at(home, 15.0, 5.0, 10.0),
             missions.Item(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    assert missions.upload(gcs.send, items) == M.MAV_MISSION_ACCEPTED
    assert gcs.set_mode(Mode.AUTO) == M.MAV_RESULT_ACCEPTED
    _path, msgs = _fly(sim, 60.0)
    assert [m.seq for m in of_type(msgs, "MISSION_ITEM_REACHED")] == [1, 2]
    assert not sim.vehicle.armed
    n, e, _d = sim.vehicle.telemetry().pos_ned_m
    assert math.hypot(n, e) < 1.0
