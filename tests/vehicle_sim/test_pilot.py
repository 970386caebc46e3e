"""A pilot over MAVLink in LOITER: RC_CHANNELS_OVERRIDE and MANUAL_CONTROL (vehicle_sim.pilot), in process."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import Gcs, airborne
from vehicle_sim import pilot
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore

M = mavlink2
P = ParamStore().values
NONE = pilot.UINT16_MAX


def test_sticks_dead_zones_and_scaling() -> None:
    s = pilot.override(pilot.RcState(), (1500, 1515, 1500, 1900), 0.0)
    st = pilot.sticks(s, 1.0, P)
    assert st == (0.0, 0.0, 0.5, 1.0)                       # 15 µs is inside RC2's 20 µs dead zone
    st = pilot.sticks(pilot.override(s, (1100, 1700, 1900, NONE), 1.0), 1.0, P)
    assert st.roll == -1.0 and st.pitch == pytest.approx(180 / 380) and st.throttle == 1.0 and st.yaw == 1.0
    assert pilot.climb_rate_m_s(1.0, P) == pytest.approx(2.5)   # PILOT_SPEED_UP
    assert pilot.climb_rate_m_s(0.55, P) == 0.0                 # inside THR_DZ
    assert pilot.climb_rate_m_s(0.0, P) == pytest.approx(-2.5)  # PILOT_SPEED_DN 0: PILOT_SPEED_UP


def test_override_lapses_and_releases() -> None:
    s = pilot.override(pilot.RcState(), (1600, 1500, 1500, 1500), 10.0)
    assert pilot.sticks(s, 13.0, P) is not None
    assert pilot.sticks(s, 13.1, P) is None                     # RC_OVERRIDE_TIME 3 s
    s = pilot.override(s, (NONE, NONE, NONE, NONE), 13.0)       # UINT16_MAX: unchanged, not renewed
    assert pilot.sticks(s, 13.1, P) is None
    assert pilot.sticks(pilot.override(s, (0, 0, 0, 0), 13.0), 13.0, P) is None   # 0: released


def test_manual_control_maps_as_ardupilot() -> None:
    s = pilot.manual_control(pilot.RcState(), 1000, -500, 500, pilot.INT16_MAX, 0.0)
    assert s.pwm[:3] == (1300, 1100, 1500) and s.pwm[3] == 0   # x forward: RC2 low; r INT16_MAX: none
    st = pilot.sticks(s, 0.0, P)
    assert st.pitch == -1.0 and st.roll == pytest.approx(-180 / 380) and st.throttle == 0.5   # 200 µs less RC1_DZ


def _rc(gcs: Gcs, roll: int = 1500, pitch: int = 1500, thr: int = 1500, yaw: int = 1500) -> None:
    gcs.send(gcs.mav.rc_channels_override_encode(1, 1, roll, pitch, thr, yaw, NONE, NONE, NONE, NONE))


def _fly(sim, gcs: Gcs, seconds: float, **sticks: int) -> None:
    """Hold the sticks for ``seconds``, renewing the override at 10 Hz as a joystick does."""
    for _ in range(round(seconds / 0.1)):
        _rc(gcs, **sticks)
        sim.run(0.1)


def test_rc_override_flies_loiter() -> None:
    sim, gcs = airborne(10.0)
    assert gcs.set_mode(Mode.LOITER) == M.MAV_RESULT_ACCEPTED
    v = sim.vehicle
    _fly(sim, gcs, 6.0, pitch=1100)                            # full forward, nose north
    vn, ve, _ = v.telemetry().vel_ned_m_s
    assert vn == pytest.approx(12.5, abs=0.3) and abs(ve) < 0.2   # LOIT_SPEED
    _fly(sim, gcs, 6.0)                                         # centred: stop and hold
    n0, e0, _ = v.telemetry().pos_ned_m
    _fly(sim, gcs, 2.0)
    assert math.dist(v.telemetry().pos_ned_m[:2], (n0, e0)) < 0.1
    _fly(sim, gcs, 1.0, yaw=1700)                               # yaw right at 180/380 of PILOT_Y_RATE
    assert 1.0 < v.telemetry().attitude_rad[2] < 1.8
    _fly(sim, gcs, 3.0, thr=1900)                               # climb at PILOT_SPEED_UP
    assert -v.telemetry().vel_ned_m_s[2] == pytest.approx(2.5, abs=0.2)


def test_override_timeout_and_other_sysid() -> None:
    sim, gcs = airborne(10.0)
    assert gcs.set_mode(Mode.LOITER) == M.MAV_RESULT_ACCEPTED
    v = sim.vehicle
    other = Gcs(sim, sysid=200)
    for _ in range(30):
        _rc(other, roll=1900)                                   # not our ground station: ignored
        sim.run(0.1)
    assert math.hypot(*v.telemetry().vel_ned_m_s[:2]) < 0.1
    _rc(gcs, roll=1900)                                         # one override, never renewed
    sim.run(2.5)
    assert v.telemetry().vel_ned_m_s[1] > 5.0                   # flying right (east)
    sim.run(9.0)                                                # lapsed after 3 s: stops and holds
    assert math.hypot(*v.telemetry().vel_ned_m_s[:2]) < 0.1


def test_manual_control_flies_loiter() -> None:
    sim, gcs = airborne(10.0)
    assert gcs.set_mode(Mode.LOITER) == M.MAV_RESULT_ACCEPTED
    for _ in range(50):
        gcs.send(gcs.mav.manual_control_encode(1, 0, 500, 500, 0, 0))   # half right, throttle mid
        sim.run(0.1)
    vn, ve, vd = sim.vehicle.telemetry().vel_ned_m_s
    assert ve == pytest.approx(12.5 * 180 / 380, abs=0.3) and abs(vn) < 0.2 and abs(vd) < 0.1   # RC1 1700
