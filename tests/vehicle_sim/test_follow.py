"""FOLLOW mode (ArduCopter mode 23, AP_Follow): two in-process vehicles, the leader's
GLOBAL_POSITION_INT fed to the follower, plus one byte-level endpoint test."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import RecordingVehicle, Sim, take_off
from vehicle_sim import messages
from vehicle_sim.messages import Context
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import decode_local_ned
from vehicle_sim.telemetry import Home
from vehicle_sim.vehicle import Vehicle

M = mavlink2
ACCEPTED, FAILED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_FAILED
VEL_YAW = 2503      # velocity + yaw angle (MAVSDK set_velocity_ned)
FEED_S = 0.1        # the leader's GLOBAL_POSITION_INT at 10 Hz
FOLLOWER_EAST_M = 15.0   # the follower's home is this far east of the leader's


def airborne(sysid: int, home: Home | None = None, alt_m: float = 10.0, **params) -> Vehicle:
    return take_off(sysid, home=home, alt_m=alt_m, **params)


def follower_home() -> Home:
    lat, lon, alt = Vehicle(1).geodetic(0.0, FOLLOWER_EAST_M, 0.0)
    return Home(lat, lon, alt)


def pair(**follow_params) -> tuple[Vehicle, Vehicle]:
    leader = airborne(1)
    follower = airborne(2, home=follower_home(), FOLL_ENABLE=1, **follow_params)
    assert leader.time_s == follower.time_s   # one sim clock
    return leader, follower


def feed(leader: Vehicle, follower: Vehicle) -> None:
    """The leader's GLOBAL_POSITION_INT, as its endpoint would send it, to the follower."""
    m = messages.global_position_int(leader.telemetry(), Context(leader.sysid, leader.time_s, leader.params))
    follower.follow_target(leader.sysid, m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, m.vx / 100.0, m.vy / 100.0,
                           m.vz / 100.0, math.radians(m.hdg / 100.0), follower.time_s,
                           rel_alt_m=m.relative_alt / 1000.0)


def leader_cmd(v: Vehicle, vn: float, ve: float, yaw_rad: float):
    t = v.telemetry()
    return decode_local_ned(M.MAV_FRAME_LOCAL_NED, VEL_YAW, (0, 0, 0), (vn, ve, 0.0), (0, 0, 0), yaw_rad, 0.0,
                            t.pos_ned_m, t.attitude_rad[2])


def fly(leader: Vehicle, follower: Vehicle, seconds: float, vn=0.0, ve=0.0, yaw_rad=0.0, feeding=True,
        probe=None) -> list:
    out = []
    for _ in range(round(seconds / FEED_S)):
        leader.guided_setpoint(leader_cmd(leader, vn, ve, yaw_rad))
        leader.run(FEED_S)
        follower.run(FEED_S)
        if feeding:
            feed(leader, follower)
        if probe is not None:
            out.append(probe(leader, follower))
    return out


def offset(leader: Vehicle, follower: Vehicle) -> tuple[float, float, float]:
    """Follower − leader (true positions), NED metres, in the follower's frame."""
    lt, ft = leader.truth, follower.truth
    ln, le, ld = follower.local_ned(*leader.geodetic(lt.n_m, lt.e_m, lt.d_m))
    return ft.n_m - ln, ft.e_m - le, ft.d_m - ld


def speed(v: Vehicle) -> float:
    return math.hypot(v.truth.vn_m_s, v.truth.ve_m_s)


def test_local_ned_inverts_geodetic() -> None:
    v = Vehicle(2, home=follower_home())
    n, e, d = v.local_ned(*v.geodetic(123.4, -56.7, -8.9))
    assert (n, e, d) == pytest.approx((123.4, -56.7, -8.9), abs=1e-6)
    assert Vehicle(1).local_ned(*v.geodetic(0.0, 0.0, 0.0)) == pytest.approx((0.0, FOLLOWER_EAST_M, 0.0), abs=1e-3)


def test_ned_offset_settles_while_leader_flies() -> None:
    leader, follower = pair(FOLL_OFS_X=-10.0, FOLL_OFS_Y=5.0, FOLL_OFS_Z=-2.0, FOLL_POS_P=0.5)
    feed(leader, follower)
    assert follower.set_mode(Mode.FOLLOW) == ACCEPTED
    fly(leader, follower, 25.0, vn=2.0)
    offsets = fly(leader, follower, 10.0, vn=2.0, probe=offset)
    for dn, de, dd in offsets:
        assert (dn, de, dd) == pytest.approx((-10.0, 5.0, -2.0), abs=0.3)
    assert speed(follower) == pytest.approx(2.0, abs=0.2)
    # FOLL_YAW_BEHAVE = 1 (default): the follower faces the leader.
    dn, de, _ = offsets[-1]
    assert abs(math.remainder(follower.estimate.yaw_rad - math.atan2(-de, -dn), math.tau)) < 0.1
    t = follower.telemetry()
    assert t.mode == 23 and t.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED


def test_heading_relative_offset_settles() -> None:
    # 5 m behind and 3 m right of a leader flying east with its nose east: 3 m south, 5 m west.
    leader, follower = pair(FOLL_OFS_TYPE=1, FOLL_OFS_X=-5.0, FOLL_OFS_Y=3.0, FOLL_POS_P=0.5, FOLL_YAW_BEHAVE=2)
    fly(leader, follower, 3.0, yaw_rad=math.pi / 2)   # the leader turns east first
    assert follower.set_mode(Mode.FOLLOW) == ACCEPTED
    fly(leader, follower, 25.0, ve=2.0, yaw_rad=math.pi / 2)
    offsets = fly(leader, follower, 10.0, ve=2.0, yaw_rad=math.pi / 2, probe=offset)
    for dn, de, _ in offsets:
        assert (dn, de) == pytest.approx((-3.0, -5.0), abs=0.3)
    # FOLL_YAW_BEHAVE = 2: same heading as the leader.
    assert abs(math.remainder(follower.estimate.yaw_rad - math.pi / 2, math.tau)) < 0.1


def test_zero_offsets_capture_the_offset_at_entry() -> None:
    leader, follower = pair(FOLL_POS_P=0.5)
    feed(leader, follower)
    start = offset(leader, follower)
    assert start == pytest.approx((0.0, FOLLOWER_EAST_M, 0.0), abs=0.3)
    assert follower.set_mode(Mode.FOLLOW) == ACCEPTED
    offsets = fly(leader, follower, 30.0, vn=2.0, probe=offset)
    assert offsets[-1] == pytest.approx(start, abs=0.5)
    assert speed(follower) == pytest.approx(2.0, abs=0.2)
    assert follower.params["FOLL_OFS_Y"] == 0.0   # captured internally, parameters untouched


def test_foll_enable_0_fails_with_text() -> None:
    v = airborne(2)
    v.pop_status_texts()
    assert v.set_mode(Mode.FOLLOW) == FAILED
    assert v.mode == Mode.GUIDED
    assert (M.MAV_SEVERITY_WARNING, "Set FOLL_ENABLE = 1") in v.pop_status_texts()


def test_follow_needs_position_and_is_not_armable() -> None:
    v = Vehicle(2, params=ParamStore({"FOLL_ENABLE": 1}))
    assert v.arm(force=True) == ACCEPTED
    assert v.set_mode(Mode.FOLLOW) == FAILED   # armed, no position yet (disarmed any mode is allowed)
    assert any("requires position" in t for _, t in v.pop_status_texts())
    assert v.disarm() == ACCEPTED
    v.run(2.5)
    assert v.set_mode(Mode.FOLLOW) == ACCEPTED
    assert v.arm() == FAILED
    assert (M.MAV_SEVERITY_CRITICAL, "Arm: Mode not armable") in v.pop_status_texts()


def test_timeout_holds_position() -> None:
    leader, follower = pair(FOLL_OFS_X=-10.0, FOLL_POS_P=0.5)
    feed(leader, follower)
    assert follower.set_mode(Mode.FOLLOW) == ACCEPTED
    fly(leader, follower, 15.0, vn=2.0)
    assert speed(follower) > 1.5
    # The leader goes silent: extrapolated for 3 s, then the follower stops and holds.
    fly(leader, follower, 2.5, vn=2.0, feeding=False)
    assert follower.leader_estimate() is not None and speed(follower) > 1.5
    fly(leader, follower, 6.0, vn=2.0, feeding=False)
    assert follower.leader_estimate() is None
    held = (follower.truth.n_m, follower.truth.e_m)
    fly(leader, follower, 5.0, vn=2.0, feeding=False)
    assert math.dist(held, (follower.truth.n_m, follower.truth.e_m)) < 0.2
    assert speed(follower) < 0.1
    assert follower.mode == Mode.FOLLOW


def test_never_heard_or_too_far_holds() -> None:
    leader, follower = pair(FOLL_OFS_X=-5.0, FOLL_DIST_MAX=25.0, FOLL_POS_P=0.5)
    assert follower.set_mode(Mode.FOLLOW) == ACCEPTED
    start = (follower.truth.n_m, follower.truth.e_m)
    fly(leader, follower, 10.0, vn=-3.0, feeding=False)   # never heard: hold
    assert speed(follower) < 0.1 and math.dist(start, (follower.truth.n_m, follower.truth.e_m)) < 0.2
    fly(leader, follower, 5.0, vn=-3.0)   # heard, but farther than FOLL_DIST_MAX
    assert math.hypot(*offset(leader, follower)) > 25.0
    assert follower.leader_estimate() is not None
    assert speed(follower) < 0.1 and math.dist(start, (follower.truth.n_m, follower.truth.e_m)) < 0.2
    fly(leader, follower, 30.0, vn=2.0)   # back within range: followed again
    assert offset(leader, follower)[:2] == pytest.approx((-5.0, 0.0), abs=0.5)


def test_leader_selection() -> None:
    v = Vehicle(2, params=ParamStore({"FOLL_ENABLE": 1}))
    lat, lon, alt = v.geodetic(10.0, 0.0, -5.0)
    v.follow_target(2, lat, lon, alt, 0, 0, 0, None, v.time_s)   # our own sysid: ignored
    assert v.leader_estimate() is None
    v.follow_target(9, 0.0, 0.0, alt, 0, 0, 0, None, v.time_s)   # lat = lon = 0: ignored
    assert v.leader_estimate() is None
    v.follow_target(5, lat, lon, alt, 1.0, 0, 0, None, v.time_s)  # FOLL_SYSID = 0: the first heard
    v.follow_target(6, lat, lon, alt + 50, 0, 0, 0, None, v.time_s)   # another system: ignored
    v.run(1.0)
    assert v.leader_estimate() == pytest.approx((11.0, 0.0, -5.0, 1.0, 0.0, 0.0), abs=1e-6)   # extrapolated
    v.run(10.5)   # silent for more than 10 s: the automatic choice is forgotten
    v.follow_target(6, lat, lon, alt, 0, 0, 0, None, v.time_s)
    assert v.leader_estimate() == pytest.approx((10.0, 0.0, -5.0, 0.0, 0.0, 0.0), abs=1e-6)
    v.params.set("FOLL_SYSID", 7)
    assert v.leader_estimate() is None
    v.params.set("FOLL_ENABLE", 0)
    v.follow_target(7, lat, lon, alt, 0, 0, 0, None, v.time_s)   # not enabled: ignored
    assert v.leader_estimate() is None


def test_endpoint_passes_other_systems_positions() -> None:
    sim = Sim(wrap=RecordingVehicle, params=ParamStore({"FOLL_ENABLE": 1}))
    assert isinstance(sim.link_vehicle, RecordingVehicle)
    lat, lon = -35.3632621, 149.1652374

    def send(sysid: int, compid: int, msg) -> None:
        mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        sim.receive(bytes(msg.pack(mav)), addr=("10.0.0.7", 14550 + sysid))

    gpi = M.MAVLink_global_position_int_message(1234, round(lat * 1e7), round(lon * 1e7), 594000, 10000,
                                                200, -100, 50, 9000)
    send(7, 1, gpi)
    send(1, 2, gpi)   # our own sysid (another component): not a leader
    calls = sim.link_vehicle.of("follow_target")
    assert len(calls) == 1
    args, kw = calls[0]
    assert args[0] == 7
    assert args[1:8] == pytest.approx((lat, lon, 594.0, 2.0, -1.0, 0.5, math.pi / 2))
    assert args[8] == sim.now and kw == {"rel_alt_m": pytest.approx(10.0)}
    send(7, 1, M.MAVLink_global_position_int_message(1, 1, 1, 0, 0, 0, 0, 0, 65535))
    calls = sim.link_vehicle.of("follow_target")
    assert calls[-1][0][7] is None   # hdg UINT16_MAX: unknown
    q = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))   # yaw 90°
    send(7, 1, M.MAVLink_follow_target_message(0, 1 | 2 | 8, round(lat * 1e7), round(lon * 1e7), 600.0,
                                               [1.0, 2.0, 3.0], [0, 0, 0], q, [0, 0, 0], [0, 0, 0], 0))
    calls = sim.link_vehicle.of("follow_target")
    args, kw = calls[-1]
    assert args[:8] == pytest.approx((7, lat, lon, 600.0, 1.0, 2.0, 3.0, math.pi / 2)) and kw == {}
    assert len(calls) == 3
    assert sim.endpoint.stats.handler_errors == 0


def test_endpoint_feeds_follow_mode_estimate() -> None:
    sim = Sim(params=ParamStore({"FOLL_ENABLE": 1}))
    lat, lon, alt = sim.vehicle.geodetic(30.0, -20.0, -12.0)
    mav = M.MAVLink(None, srcSystem=7, srcComponent=1)
    msg = M.MAVLink_global_position_int_message(1, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                                                12000, 0, 0, 0, 65535)
    sim.receive(bytes(msg.pack(mav)), addr=("10.0.0.7", 14550))
    est = sim.vehicle.leader_estimate()
    assert est is not None and est[:3] == pytest.approx((30.0, -20.0, -12.0), abs=0.02)
