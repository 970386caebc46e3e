"""Start-up as ArduCopter 4.7 SITL was measured to do it (vehicle_sim.startup): in process, sim time.

The realistic setting (SIM_EKF_WARMUP_S = 41.6): STATUSTEXTs in ArduCopter's order and wording,
EKF_STATUS_REPORT flags 0x0400 → 0x00a7 → 0x033f, no HOME_POSITION before the EKF origin,
HEARTBEAT BOOT → STANDBY, the pre-arm bit healthy (STABILIZE) before the position estimate, and
arming in GUIDED refused with MAV_RESULT_FAILED and "Arm: Need Position Estimate" before the ACK.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import GCS_ADDR, Gcs, Sim, decode
from vehicle_sim import startup
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.startup import REALISTIC_WARMUP_S, Stage
from vehicle_sim.vehicle import Vehicle

M = mavlink2
ARDUCOPTER_TEXTS = [
    "Barometer 1 calibration complete", "Barometer 2 calibration complete",
    "ArduPilot Ready", "AHRS: DCM active",
    "EKF3 IMU0 initialised", "EKF3 IMU1 initialised", "AHRS: EKF3 active",
    "EKF3 IMU0 tilt alignment complete", "EKF3 IMU1 tilt alignment complete",
    "EKF3 IMU0 MAG0 initial yaw alignment complete", "EKF3 IMU1 MAG0 initial yaw alignment complete",
    "GPS 1: probing for u-blox at 230400 baud", "GPS 1: detected u-blox",
    "EKF3 IMU0 origin set", "Field Elevation Set: 584m", "EKF3 IMU1 origin set",
    "EKF3 IMU0 is using GPS", "EKF3 IMU1 is using GPS",
]


def realistic_sim() -> Sim:
    sim = Sim()
    sim.vehicle.params.force("SIM_EKF_WARMUP_S", REALISTIC_WARMUP_S)
    return sim


def timeline(sim: Sim, seconds: float) -> list[tuple[float, mavlink2.MAVLink_message]]:
    """Every message to the ground station with the sim time it left at, 0.1 s resolution."""
    out = []
    for _ in range(round(seconds / 0.1)):
        out += [(round(sim.now, 1), m) for m in decode(sim.run(0.1), GCS_ADDR)]
    return out


@pytest.fixture(scope="module")
def realistic() -> list[tuple[float, mavlink2.MAVLink_message]]:
    sim = realistic_sim()
    Gcs(sim).heartbeat()
    return timeline(sim, 44.0)


def test_statustexts_in_arducopter_order_and_wording(realistic) -> None:
    texts = [(t, m.text) for t, m in realistic if m.get_type() == "STATUSTEXT" and m.severity == M.MAV_SEVERITY_INFO]
    boot = [text for _, text in texts if text in ARDUCOPTER_TEXTS]
    assert boot == ARDUCOPTER_TEXTS
    when = dict((text, t) for t, text in reversed(texts))
    # Measured on ArduCopter 4.7 SITL (s after boot), ±0.2 s.
    for text, measured in [("EKF3 IMU0 initialised", 4.5), ("EKF3 IMU0 MAG0 initial yaw alignment complete", 5.9),
                           ("GPS 1: detected u-blox", 9.8), ("EKF3 IMU0 origin set", 20.0),
                           ("EKF3 IMU0 is using GPS", 41.6)]:
        assert abs(when[text] - measured) <= 0.2, (text, when[text])


def test_ekf_flags_follow_the_stages(realistic) -> None:
    flags = [(t, m.flags) for t, m in realistic if m.get_type() == "EKF_STATUS_REPORT"]
    assert {f for t, f in flags if t < 5.8} == {0x0400}                  # UNINITIALIZED
    assert {f for t, f in flags if 6.0 <= t < 41.6} == {0x00A7}          # attitude, CONST_POS_MODE
    assert {f for t, f in flags if t >= 41.7} == {0x033F}                # position estimate
    assert [f for _, f in flags] == sorted((f for _, f in flags), key=[0x0400, 0x00A7, 0x033F].index)


def test_home_position_only_once_the_origin_is_set(realistic) -> None:
    homes = [t for t, m in realistic if m.get_type() in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN")]
    assert homes and min(homes) >= 20.0 and min(homes) <= 20.2
    early = [m for t, m in realistic if m.get_type() == "GLOBAL_POSITION_INT" and t < 19.9]
    assert early and all((m.lat, m.lon) == (0, 0) for m in early)    # no origin, no location
    assert not [t for t, m in realistic if m.get_type() == "LOCAL_POSITION_NED" and t < 41.6]


def test_heartbeat_boot_then_standby_and_gps_then_prearm(realistic) -> None:
    status = [(t, m.system_status) for t, m in realistic if m.get_type() == "HEARTBEAT"]
    assert {s for t, s in status if t < 3.0} == {M.MAV_STATE_BOOT}
    assert {s for t, s in status if t >= 3.2} == {M.MAV_STATE_STANDBY}
    gps = [(t, m.fix_type) for t, m in realistic if m.get_type() == "GPS_RAW_INT"]
    assert {f for t, f in gps if t < 9.8} == {M.GPS_FIX_TYPE_NO_GPS}
    assert {f for t, f in gps if t >= 10.1} == {M.GPS_FIX_TYPE_3D_FIX}
    bit = M.MAV_SYS_STATUS_PREARM_CHECK
    prearm = [(t, bool(m.onboard_control_sensors_health & bit)) for t, m in realistic if m.get_type() == "SYS_STATUS"]
    healthy_from = min(t for t, ok in prearm if ok)
    assert all(ok for t, ok in prearm if t >= healthy_from)
    assert 24.0 <= healthy_from <= 24.7 < REALISTIC_WARMUP_S   # STABILIZE: before the position estimate


def test_arm_in_guided_refused_with_the_reason_before_the_ack() -> None:
    sim = realistic_sim()
    gcs = Gcs(sim)
    sim.run(25.0)                         # origin set, pre-arm checks pass in STABILIZE
    assert gcs.set_mode(Mode.GUIDED) == M.MAV_RESULT_ACCEPTED   # disarmed: any mode
    replies = gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    kinds = [m.get_type() for m in replies]
    assert kinds == ["STATUSTEXT", "COMMAND_ACK"]
    assert (replies[0].severity, replies[0].text) == (M.MAV_SEVERITY_CRITICAL, "Arm: Need Position Estimate")
    assert replies[1].result == M.MAV_RESULT_FAILED
    assert not sim.vehicle.armed
    sim.run(REALISTIC_WARMUP_S - 25.0)
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED


def test_arm_before_the_origin_names_home() -> None:
    v = Vehicle(1, params=ParamStore({"SIM_EKF_WARMUP_S": REALISTIC_WARMUP_S}))
    v.run(12.0)
    assert v.set_mode(Mode.LOITER) == 0
    v.pop_status_texts()
    assert v.arm() == M.MAV_RESULT_FAILED
    texts = [t for _, t in v.pop_status_texts()]
    assert texts == ["Arm: AHRS: waiting for home", "Arm: Gyros inconsistent", "Arm: Need Position Estimate"]


def test_default_keeps_the_order_scaled_to_two_seconds() -> None:
    times = startup.stage_times_s(2.0)
    assert list(times) == sorted(times) and times[Stage.POSITION] == 2.0
    assert times[Stage.BOOTED] < 0.5 and times[Stage.ORIGIN] < 1.0 < times[Stage.CHECKS_PASS] < 2.0
    v = Vehicle(1)
    assert not v.position_ok
    v.run(1.99)
    assert not v.position_ok
    v.run(0.02)
    assert v.position_ok and v.prearm_failures() == []


def test_old_parameter_name_still_works() -> None:
    p = ParamStore({"SIM_GPS_LOCK_S": 5.0})
    assert p["SIM_EKF_WARMUP_S"] == 5.0
