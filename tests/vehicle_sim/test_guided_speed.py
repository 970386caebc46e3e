"""How fast a GUIDED velocity target is flown: as ArduCopter 4.7 (no parameter limits it; measured
on its SITL: WPNAV_SPEED 200, 6 m/s asked, 6.0 m/s flown), as PX4 (MPC_XY_VEL_MAX limits offboard
velocity), and a slower airframe (SIM_SPEED_MAX: no mode flies it faster)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import take_off
from vehicle_sim import autopilot as ap
from vehicle_sim.flight_modes import Inputs, guided
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.px4.params import px4_store
from vehicle_sim.px4.vehicle import Px4Vehicle
from vehicle_sim.setpoint import decode_local_ned
from vehicle_sim.vehicle import Vehicle

M = mavlink2


def _fly_north(v: Vehicle, speed_m_s: float, seconds: float) -> float:
    """Stream a ``speed_m_s`` north velocity setpoint at 10 Hz for ``seconds``; the peak horizontal speed."""
    peak = 0.0
    for _ in range(round(seconds * 10)):
        t = v.telemetry()
        v.guided_setpoint(decode_local_ned(M.MAV_FRAME_LOCAL_NED, 1479, (0, 0, 0), (speed_m_s, 0.0, 0.0), (0, 0, 0),
                                           0.0, 0.0, t.pos_ned_m, t.attitude_rad[2]))
        v.run(0.1)
        peak = max(peak, math.hypot(v.truth.vn_m_s, v.truth.ve_m_s))
    return peak


def test_ardupilot_flies_a_guided_velocity_faster_than_wpnav_speed() -> None:
    v = take_off(1, alt_m=10.0, WPNAV_SPEED=200)
    assert _fly_north(v, 6.0, 12.0) == pytest.approx(6.0, abs=0.3)


def test_sim_speed_max_holds_a_slow_airframe_in_guided_and_rtl() -> None:
    v = take_off(1, alt_m=10.0, SIM_SPEED_MAX=1.0)
    peak = _fly_north(v, 5.0, 10.0)
    assert 0.9 < peak <= 1.05
    assert v.set_mode(Mode.RTL) == M.MAV_RESULT_ACCEPTED
    rtl_peak = 0.0
    for _ in range(100):
        v.run(0.1)
        rtl_peak = max(rtl_peak, math.hypot(v.truth.vn_m_s, v.truth.ve_m_s))
    assert rtl_peak <= 1.05


def _inputs(**params: float) -> Inputs:
    est = ap.Estimate(0.0, 0.0, -10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    store = ParamStore(params)
    return Inputs(est, ap.reset(est), store.values, ap.Gains.from_params(store), 0.0, 0.01)


def test_the_guided_request_carries_the_limit_each_autopilot_applies() -> None:
    cmd = decode_local_ned(M.MAV_FRAME_LOCAL_NED, 1479, (0, 0, 0), (6.0, 0.0, 0.0), (0, 0, 0), 0.0, 0.0,
                           (0.0, 0.0, -10.0), 0.0)
    s = guided.GuidedState(cmd, 0.0)
    inp = _inputs(WPNAV_SPEED=200)
    assert guided.request(s, inp)[1].speed_xy_m_s == math.inf            # ArduCopter: not limited
    assert guided.request(s, inp, velocity_limited=True)[1].speed_xy_m_s is None  # PX4: the cascade's limit
    assert inp.gains.speed_xy_m_s == 2.0
    slow = _inputs(WPNAV_SPEED=200, SIM_SPEED_MAX=1.0)
    assert guided.request(s, slow)[1].speed_xy_m_s == 1.0
    assert slow.gains.speed_xy_m_s == 1.0                                # every mode's limit
    # PX4's MPC_XY_VEL_MAX is the cascade's limit of an offboard velocity setpoint; SIM_SPEED_MAX is shared.
    px4 = Px4Vehicle(1, params=px4_store({"MPC_XY_VEL_MAX": 2.0, "SIM_SPEED_MAX": 1.5}))
    assert px4.inner.guided_velocity_limited and not Vehicle(1).guided_velocity_limited
    assert ap.Gains.from_params(px4.inner.params).speed_xy_m_s == 1.5
