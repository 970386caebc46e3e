"""VehicleProxy telemetry decoding and readiness, and the formation frame."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import NotReady
from gcs.mavlink.fleet import Fleet, Geodetic, VehicleProxy
from gcs.mavlink.link import LinkManager
from tests.support.wire import fake_vehicle

PREARM = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
GPS = mavlink2.MAV_SYS_STATUS_SENSOR_GPS


def _msgs(sysid: int):
    mav = fake_vehicle(sysid)
    return mav, [
        mav.heartbeat_encode(2, 3, 217, 4, 4),
        mav.sys_status_encode(GPS | PREARM, GPS | PREARM, GPS, 100, 12300, -1, 77, 0, 0, 0, 0, 0, 0),
        mav.gps_raw_int_encode(0, 3, 0, 0, 0, 100, 100, 0, 0, 10),
        mav.extended_sys_state_encode(0, mavlink2.MAV_LANDED_STATE_IN_AIR),
        mav.home_position_encode(-353632620, 1491652370, 584000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0),
        mav.global_position_int_encode(1000, -353632620, 1491652370, 594000, 10000, 100, -50, 0, 9000),
        mav.attitude_encode(1000, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.1),
    ]



def test_proxy_decodes_telemetry():
    mav, msgs = _msgs(1)
    p = VehicleProxy(1)
    for m in msgs:
        m.pack(mav)
        p.update(m, 1.0)
    assert p.mode_name == "GUIDED" and p.armed and p.in_velocity_control
    assert p.landed_state_name == "IN_AIR" and p.gps_3d_fix
    assert p.prearm_ok is False  # enabled but not healthy
    assert p.battery_voltage_v == pytest.approx(12.3) and p.battery_remaining_pct == 77
    assert p.relative_alt_m == pytest.approx(10.0)
    assert p.yaw_rad == pytest.approx(math.pi / 2)
    assert p.home == Geodetic(-35.363262, 149.165237, 584.0)
    # ArduPilot: no EKF_STATUS_REPORT yet is no position estimate (GUIDED needs one to arm).
    assert p.not_ready() == (NotReady.PREARM_FAILING, NotReady.NO_POSITION_ESTIMATE)
    assert VehicleProxy(2).not_ready() == (NotReady.NOT_HEARD,)


def test_readiness_as_each_autopilot_reports_it():
    from gcs.mavlink.adapters import ArduPilotAdapter, PX4Adapter

    ap, px4 = ArduPilotAdapter(), PX4Adapter()
    prearm, gps = mavlink2.MAV_SYS_STATUS_PREARM_CHECK, mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    px4_style = mavlink2.MAVLink_sys_status_message(gps, gps, gps | prearm, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ap_style = mavlink2.MAVLink_sys_status_message(gps | prearm, gps | prearm, gps, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    # PX4 sets the bit only in _health: healthy there is ready (the real PX4 SITL finding).
    assert px4.prearm_ok(px4_style) is True and ap.prearm_ok(px4_style) is None
    assert ap.prearm_ok(ap_style) is False and px4.prearm_ok(ap_style) is False
    # ArduPilot's position estimate: absolute horizontal position, not in constant-position mode.
    good = mavlink2.EKF_ATTITUDE | mavlink2.EKF_POS_HORIZ_ABS | mavlink2.EKF_PRED_POS_HORIZ_ABS
    assert ap.position_estimate_ok(good) is True
    assert ap.position_estimate_ok(good | mavlink2.EKF_CONST_POS_MODE) is False
    assert ap.position_estimate_ok(mavlink2.EKF_ATTITUDE | mavlink2.EKF_PRED_POS_HORIZ_ABS) is False
    assert ap.position_estimate_ok(None) is False and px4.position_estimate_ok(None) is None
    booting = mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, mavlink2.MAV_STATE_BOOT, 3)
    assert not px4.system_ready(booting) and ap.system_ready(booting)


def test_fleet_frame_is_the_leaders_home_and_states_extrapolate():
    link = LinkManager()
    fleet = Fleet(link, [1, 2], 1)
    mav, msgs = _msgs(1)
    for m in msgs:
        m.pack(mav)
        fleet.on_message(m, 1.0)
    st = fleet.state(1)
    assert st.north_m == pytest.approx(0.0, abs=1e-6) and st.down_m == pytest.approx(-10.0, abs=1e-6)
    assert (st.vn_m_s, st.ve_m_s) == (1.0, -0.5)
    fleet.lock_reference()
    later = fleet.state(1, now_s=1.1)  # 0.1 s after the sample
    assert later.north_m == pytest.approx(0.1, abs=1e-6) and later.east_m == pytest.approx(-0.05, abs=1e-6)
    assert fleet.yaw(1, now_s=1.1) == pytest.approx(math.pi / 2 + 0.01)
    assert fleet.state(2) is None
    mav2 = fake_vehicle(2)  # vehicle 2 heard, but its EKF origin not set yet: 0, 0 is no position
    m = mav2.global_position_int_encode(1000, 0, 0, 0, 0, 0, 0, 0, 65535)
    m.pack(mav2)
    fleet.on_message(m, 1.0)
    assert fleet.state(2) is None and fleet.state(2, now_s=1.1) is None


def test_a_late_sample_is_carried_forward_by_its_age_up_to_the_cap():
    """A burst of late telemetry (a starved vehicle process, a radio that buffers) is flown on as
    where the vehicle is now, not where it was: carried forward by its age up to
    MAX_EXTRAPOLATION_S (at --speedup 8 a 60 ms wall hole is 0.5 sim s)."""
    from gcs.mavlink.fleet import MAX_EXTRAPOLATION_S

    assert MAX_EXTRAPOLATION_S == 0.5
    link = LinkManager()
    fleet = Fleet(link, [1], 1)
    mav, msgs = _msgs(1)
    for m in msgs:
        m.pack(mav)
        fleet.on_message(m, 1.0)
    fleet.lock_reference()
    assert fleet.state(1, now_s=1.4).north_m == pytest.approx(0.4, abs=1e-6)  # 1 m/s north, 0.4 s late
    assert fleet.state(1, now_s=3.0).north_m == pytest.approx(0.5, abs=1e-6)  # 2 s late: no further than the cap
    assert fleet.yaw(1, now_s=1.4) == pytest.approx(math.pi / 2 + 0.04)


def test_a_tracked_leader_is_observed_and_published_as_estimated_others_as_reported():
    """kind "external": the leader's pose in the observations and on the bus is its estimate (with
    the acceleration its telemetry lacks and the estimate's age); a follower's is its telemetry."""
    from gcs.bus.bridge import vehicle_state
    from gcs.mavlink.observe import observe

    link = LinkManager()
    fleet = Fleet(link, [1, 2], 1, track_leader=True)
    mav, msgs = _msgs(1)
    for m in msgs[:5]:
        m.pack(mav)
        fleet.on_message(m, 1.0)
    for k in range(30):   # north at 1 + 2t m/s, 10 Hz on the leader's clock, received 20 ms later
        t = 0.1 * k
        att = mav.attitude_encode(1000 + round(t * 1000), 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0)
        n = 1.0 * t + t * t
        gpi = mav.global_position_int_encode(1000 + round(t * 1000), -353632620 + round(n / 111_320 * 1e7),
                                             1491652370, 594000, 10000, round(100 * (1.0 + 2.0 * t)), 0, 0, 9000)
        for m in (att, gpi):
            m.pack(mav)
            fleet.on_message(m, 1.02 + t)
    leader = observe(fleet, 1.02 + 2.9 + 0.1).vehicles[1]   # 0.1 s after the last sample
    assert leader.accel_ned_m_s2 is not None and leader.accel_ned_m_s2[0] == pytest.approx(2.0, abs=0.2)
    assert leader.pose is not None and leader.pose.vn_m_s == pytest.approx(1.0 + 2.0 * 3.0, abs=0.1)
    bus = vehicle_state(fleet, 1, 1.02 + 3.0)
    assert bus.estimate is not None and bus.estimate.an_m_s2 == pytest.approx(2.0, abs=0.2)
    assert bus.estimate.age_s == pytest.approx(0.1, abs=0.03)
    assert vehicle_state(fleet, 2, 1.02 + 3.0).estimate is None
    untracked = Fleet(LinkManager(), [1, 2], 1)
    assert untracked.leader_estimate(1.0) is None
