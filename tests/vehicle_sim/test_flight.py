"""Closed-loop flight tests of the in-process vehicle (dynamics + autopilot + modes)."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import take_off
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import decode_local_ned
from vehicle_sim.vehicle import Vehicle

ACCEPTED, FAILED = mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_FAILED
VEL_YAWRATE = 1479


def vel_cmd(v, vn=0.0, ve=0.0, vd=0.0, yaw_rate=0.0, frame=mavlink2.MAV_FRAME_LOCAL_NED):
    t = v.telemetry()
    return decode_local_ned(frame, VEL_YAWRATE, (0, 0, 0), (vn, ve, vd), (0, 0, 0), 0.0, yaw_rate,
                            t.pos_ned_m, t.attitude_rad[2])


def airborne(alt_m=10.0, **params) -> Vehicle:
    return take_off(1, alt_m=alt_m, settle_s=3.0, **params)


def fly(v: Vehicle, seconds: float, cmd=None, every_s=0.05, probe=None):
    """Run ``seconds``, re-sending ``cmd`` every ``every_s`` (a GCS streaming at 20 Hz)."""
    n = round(seconds / every_s)
    out = []
    for _ in range(n):
        if cmd is not None:
            v.guided_setpoint(cmd(v) if callable(cmd) else cmd)
        v.run(every_s)
        if probe:
            out.append(probe(v))
    return out


def test_takeoff_settles_within_20_cm():
    v = airborne(10.0)
    alts = fly(v, 5.0, probe=lambda v: -v.truth.d_m)
    assert all(abs(a - 10.0) < 0.2 for a in alts)
    assert v.landed_state() == mavlink2.MAV_LANDED_STATE_IN_AIR


def test_hover_holds_altitude_for_30_s():
    v = airborne(10.0)
    alts = fly(v, 30.0, probe=lambda v: -v.truth.d_m)
    assert max(alts) - 10.0 < 0.05 and 10.0 - min(alts) < 0.05


def test_north_velocity_step_rise_and_overshoot():
    v = airborne(10.0)
    t0 = v.time_s
    samples = fly(v, 6.0, cmd=lambda v: vel_cmd(v, vn=2.0), every_s=0.05,
                  probe=lambda v: (v.time_s - t0, v.truth.vn_m_s))
    t90 = next(t for t, vn in samples if vn >= 1.8)
    assert t90 <= 2.5
    assert max(vn for _, vn in samples) <= 2.2
    assert samples[-1][1] == pytest.approx(2.0, abs=0.1)


def test_yaw_rate_tracked_within_5_percent():
    v = airborne(10.0)
    fly(v, 3.0, cmd=lambda v: vel_cmd(v, yaw_rate=0.5))
    rates = fly(v, 3.0, cmd=lambda v: vel_cmd(v, yaw_rate=0.5), probe=lambda v: v.truth.r_rad_s)
    assert all(abs(r - 0.5) <= 0.025 for r in rates)


def test_body_frame_velocity_is_rotated_by_heading():
    v = airborne(10.0)
    fly(v, 4.0, cmd=lambda v: vel_cmd(v, yaw_rate=math.pi / 4 / 2))  # turn to ~45°: yaw ~0.785 after 4 s
    fly(v, 1.0, cmd=lambda v: vel_cmd(v))
    yaw = v.telemetry().attitude_rad[2]
    cmd = vel_cmd(v, vn=2.0, frame=mavlink2.MAV_FRAME_BODY_NED)  # "forward" at receipt
    fly(v, 5.0, cmd=cmd)
    assert math.atan2(v.truth.ve_m_s, v.truth.vn_m_s) == pytest.approx(yaw, abs=0.05)
    assert math.hypot(v.truth.vn_m_s, v.truth.ve_m_s) == pytest.approx(2.0, abs=0.15)


def test_setpoints_stopped_vehicle_stops_within_timeout_plus_3_s():
    v = airborne(10.0)
    fly(v, 4.0, cmd=lambda v: vel_cmd(v, vn=3.0))
    assert v.truth.vn_m_s > 2.5
    speeds = fly(v, v.params["GUID_TIMEOUT"] + 3.0, probe=lambda v: math.hypot(v.truth.vn_m_s, v.truth.ve_m_s))
    assert speeds[-1] < 0.2
    # It kept flying for the timeout (ArduCopter does not stop at once) and is still in GUIDED.
    assert speeds[int(1.0 / 0.05)] > 2.0
    assert v.mode == Mode.GUIDED and v.armed


def test_land_touches_down_and_disarms():
    v = airborne(5.0)
    assert v.set_mode(Mode.LAND) == ACCEPTED
    assert v.landed_state() == mavlink2.MAV_LANDED_STATE_LANDING
    for _ in range(60):
        v.run(0.5)
        if not v.armed:
            break
    assert not v.armed and v.landed and v.truth.d_m == 0.0
    assert v.landed_state() == mavlink2.MAV_LANDED_STATE_ON_GROUND


def test_rtl_climbs_returns_home_and_lands():
    v = airborne(5.0, RTL_ALT=800, RTL_LOIT_TIME=1000)
    fly(v, 6.0, cmd=lambda v: vel_cmd(v, vn=3.0, ve=2.0))
    assert math.hypot(v.truth.n_m, v.truth.e_m) > 10.0
    assert v.set_mode(Mode.RTL) == ACCEPTED
    max_alt = 0.0
    for _ in range(240):
        v.run(0.5)
        max_alt = max(max_alt, -v.truth.d_m)
        if not v.armed:
            break
    assert not v.armed
    assert math.hypot(v.truth.n_m, v.truth.e_m) < 0.5
    assert 7.8 < max_alt < 8.5


def test_brake_stops_faster_than_timeout():
    v = airborne(10.0)
    fly(v, 4.0, cmd=lambda v: vel_cmd(v, vn=4.0))
    assert v.set_mode(Mode.BRAKE) == ACCEPTED
    speeds = fly(v, 3.0, probe=lambda v: math.hypot(v.truth.vn_m_s, v.truth.ve_m_s))
    assert speeds[-1] < 0.1
    # Setpoints outside GUIDED are dropped.
    fly(v, 2.0, cmd=lambda v: vel_cmd(v, vn=2.0))
    assert math.hypot(v.truth.vn_m_s, v.truth.ve_m_s) < 0.1


def test_setpoint_during_takeoff_abandons_it():
    v = Vehicle(1)
    v.run(2.5)
    v.set_mode(Mode.GUIDED)
    v.arm()
    v.takeoff(20.0)
    v.run(3.0)
    assert v.taking_off
    fly(v, 3.0, cmd=lambda v: vel_cmd(v, vn=1.0))
    assert not v.taking_off
    alt = -v.truth.d_m
    fly(v, 3.0, cmd=lambda v: vel_cmd(v, vn=1.0))
    assert alt < 15.0 and abs(-v.truth.d_m - alt) < 1.5  # no longer climbing to 20 m


def test_arming_rules_and_prearm_messages():
    v = Vehicle(3)
    assert v.arm(force=True) == ACCEPTED
    assert v.set_mode(Mode.GUIDED) == FAILED  # armed, no position yet
    assert any("requires position" in t for _, t in v.pop_status_texts())
    assert v.disarm() == ACCEPTED
    assert v.set_mode(Mode.GUIDED) == ACCEPTED  # disarmed: any mode (Copter::set_mode)
    v.pop_status_texts()
    assert v.arm() == FAILED
    texts = [t for _, t in v.pop_status_texts()]
    assert texts and all(t.startswith("Arm: ") for t in texts)  # pre-arm failures while arming
    assert "Arm: Need Position Estimate" in texts
    assert v.telemetry().prearm_ok is False
    assert v.set_mode(Mode.STABILIZE) == ACCEPTED
    v.run(2.5)
    assert v.telemetry().prearm_ok is True
    assert v.takeoff(10.0) == FAILED  # not armed, and STABILIZE has no user takeoff
    assert v.set_mode(Mode.LAND) == ACCEPTED
    assert v.arm() == FAILED and ("Arm: Mode not armable" in [t for _, t in v.pop_status_texts()])
    assert v.arm(force=True) == ACCEPTED and v.arm() == ACCEPTED  # force skips checks; idempotent
    assert v.disarm() == ACCEPTED and v.disarm() == ACCEPTED
    assert v.set_mode(99) == FAILED
    assert v.set_mode(Mode.GUIDED) == ACCEPTED and v.set_mode(Mode.GUIDED) == ACCEPTED


def test_disarm_in_flight_needs_force_and_takeoff_needs_ground():
    v = airborne(5.0)
    assert v.disarm() == FAILED and v.armed
    assert v.takeoff(10.0) == FAILED
    assert v.disarm(force=True) == ACCEPTED and not v.armed


def test_auto_disarm_after_delay():
    v = Vehicle(1, params=ParamStore({"DISARM_DELAY": 4}))
    v.run(2.5)
    v.set_mode(Mode.GUIDED)
    assert v.arm() == ACCEPTED
    v.run(3.5)
    assert v.armed
    v.run(1.0)
    assert not v.armed


def test_gcs_failsafe_lands_after_heartbeat_loss():
    v = airborne(5.0, FS_GCS_ENABLE=5, FS_GCS_TIMEOUT=2.0)
    v.gcs_heartbeat(42)  # not our GCS (MAV_GCS_SYSID = 255): ignored
    v.run(5.0)
    assert v.mode == Mode.GUIDED and not v.failsafe
    for _ in range(3):
        v.gcs_heartbeat(255)
        v.run(1.0)
    assert not v.failsafe
    v.run(2.5)
    assert v.failsafe and v.mode == Mode.LAND
    assert v.telemetry().system_status == mavlink2.MAV_STATE_CRITICAL
    v.gcs_heartbeat(255)
    assert not v.failsafe and v.mode == Mode.LAND  # cleared, but the vehicle stays in LAND


def test_wind_and_noise_are_seeded_and_flyable():
    params = {"SIM_WIND_SPD": 4.0, "SIM_WIND_DIR": 90.0, "SIM_WIND_TURB": 1.0, "SIM_POS_NOISE": 0.1,
              "SIM_VEL_NOISE": 0.05}
    runs = []
    for _ in range(2):
        v = airborne(10.0, **params)
        fly(v, 10.0)
        runs.append((v.truth.n_m, v.truth.e_m, v.truth.d_m))
        # Holding against a 4 m/s east-bound... (wind from the east blows west) within a metre.
        assert math.hypot(v.truth.n_m, v.truth.e_m) < 1.0 and abs(v.truth.d_m + 10.0) < 0.5
    assert runs[0] == runs[1]
    assert v.wind_ned_m_s[1] < -2.0


def test_battery_discharges_in_flight():
    v = airborne(10.0)
    t0 = v.telemetry()
    fly(v, 30.0)
    t1 = v.telemetry()
    assert t1.battery_consumed_mah > t0.battery_consumed_mah + 30.0
    assert 4.0 < t1.battery_current_a < 10.0
    assert t1.battery_voltage_v < 12.6


def test_acceleration_only_setpoint_accelerates_at_the_commanded_rate():
    v = airborne(10.0)
    t = v.telemetry()
    accel = decode_local_ned(mavlink2.MAV_FRAME_LOCAL_NED, 3135, (0, 0, 0), (0, 0, 0), (0.5, 0.0, 0.0), 0.0, 0.0,
                             t.pos_ned_m, t.attitude_rad[2])
    fly(v, 4.0, cmd=accel)
    # 0.5 m/s² for 4 s: the target velocity is 2 m/s; the vehicle lags it by its shaping.
    assert v.guided_state.accel_vel_ned_m_s[0] == pytest.approx(2.0, abs=0.06)
    assert 1.4 < v.truth.vn_m_s < 2.1
