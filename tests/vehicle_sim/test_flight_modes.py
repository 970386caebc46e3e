"""The flight-mode units (vehicle_sim.flight_modes) and the endpoint boundary (EndpointVehicle)."""

from __future__ import annotations

import inspect
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import RecordingVehicle, take_off
from vehicle_sim import autopilot as ap
from vehicle_sim.endpoint import EndpointVehicle
from vehicle_sim.flight_modes import Inputs, LandStage, RtlPhase, RtlState, land, rtl
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import decode_local_ned
from vehicle_sim.vehicle import Vehicle

M = mavlink2


def _inputs(est: ap.Estimate, now_s: float = 0.0, ref: ap.AutopilotState | None = None, **params: float) -> Inputs:
    store = ParamStore(params)
    return Inputs(est, ref or ap.reset(est), store.values, ap.Gains.from_params(store), now_s, 0.01)


def _est(n: float = 0.0, e: float = 0.0, d: float = 0.0) -> ap.Estimate:
    return ap.Estimate(n, e, d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_rtl_phases_progress_in_order_and_land() -> None:
    v = take_off(1, alt_m=5.0, settle_s=1.0, RTL_ALT=800, RTL_LOIT_TIME=1000)
    for _ in range(60):   # fly away first: the return has somewhere to go
        t = v.telemetry()
        v.guided_setpoint(decode_local_ned(M.MAV_FRAME_LOCAL_NED, 1479, (0, 0, 0), (3.0, 2.0, 0.0), (0, 0, 0), 0.0,
                                           0.0, t.pos_ned_m, t.attitude_rad[2]))
        v.run(0.1)
    assert v.rtl_phase is None
    assert v.set_mode(Mode.RTL) == M.MAV_RESULT_ACCEPTED
    seen: list[RtlPhase] = []
    landing_states = set()
    for _ in range(2400):
        v.run(0.05)
        phase = v.rtl_phase
        assert phase is not None
        if not seen or seen[-1] is not phase:
            seen.append(phase)
        if phase is RtlPhase.LAND:
            landing_states.add(v.landed_state())
        if not v.armed:
            break
    assert seen == [RtlPhase.CLIMB, RtlPhase.RETURN, RtlPhase.LOITER, RtlPhase.LAND]
    assert not v.armed and v.landed
    assert M.MAV_LANDED_STATE_LANDING in landing_states


def test_rtl_unit_is_pure_and_moves_forward_only() -> None:
    inp = _inputs(_est(d=-3.0), RTL_ALT=1500)
    s = rtl.enter(inp.p, inp.est)
    assert s == RtlState(RtlPhase.CLIMB, 15.0)
    s2, req = rtl.request(s, inp)
    assert s2 is s and req.pos_d_m == -15.0          # still climbing: same state
    high = _inputs(_est(n=30.0, d=-14.6), RTL_ALT=1500)
    s3, req = rtl.request(s, high)
    assert s3.phase is RtlPhase.RETURN and req.pos_d_m == -15.0 and req.pos_ne_m is None   # this step still climbs
    home = _inputs(_est(d=-15.0), now_s=42.0, RTL_LOIT_TIME=2000)
    s4, req = rtl.request(s3, home)
    assert s4 == RtlState(RtlPhase.LOITER, 15.0, 44.0) and req.pos_ne_m == (0.0, 0.0)
    s5, _ = rtl.request(s4, home._replace(now_s=44.0))
    assert s5.phase is RtlPhase.LAND
    assert rtl.enter(ParamStore({"RTL_ALT": 500}).values, _est(d=-20.0)).alt_m == 20.0   # higher: stays


def test_land_stage_and_rates() -> None:
    p = ParamStore({"LAND_ALT_LOW": 1000, "LAND_SPEED": 50, "WPNAV_SPEED_DN": 150}).values
    assert land.stage(10.5, p) is LandStage.DESCENT and land.stage(10.0, p) is LandStage.FINAL
    assert land.request(_inputs(_est(d=-20.0), LAND_ALT_LOW=1000, WPNAV_SPEED_DN=150)).vel_d_m_s == 1.5
    assert land.request(_inputs(_est(d=-2.0), LAND_ALT_LOW=1000, LAND_SPEED=50)).vel_d_m_s == 0.5


def test_vehicle_satisfies_the_endpoint_protocol() -> None:
    v = Vehicle(1)
    assert isinstance(v, EndpointVehicle)
    assert isinstance(RecordingVehicle(v), EndpointVehicle)
    members = [n for n in dir(EndpointVehicle) if not n.startswith("_")]
    assert {"telemetry", "arm", "set_mode", "follow_target", "params", "armed"} <= set(members)
    for name in members:   # same signatures as the protocol declares (not only the names)
        declared = getattr(EndpointVehicle, name)
        if callable(declared):
            assert inspect.signature(getattr(Vehicle, name)) == inspect.signature(declared), name


def test_advance_n_is_bit_identical_to_n_steps() -> None:
    """The process loop advances in batches: it must be the same flight as stepping one by one."""
    params = {"SIM_WIND_SPD": 3.0, "SIM_WIND_TURB": 1.0, "SIM_POS_NOISE": 0.05}
    a, b = (Vehicle(1, params=ParamStore(params), seed=4) for _ in range(2))
    for v in (a, b):
        v.run(2.5)
        assert v.set_mode(Mode.GUIDED) == 0 and v.arm() == 0 and v.takeoff(5.0) == 0
    for burst in (1, 3, 7, 200, 13, 1, 400):
        a.advance(burst)
        for _ in range(burst):
            b.step()
        assert a.time_s == b.time_s and a.truth == b.truth and a.estimate == b.estimate
    assert a.telemetry() == b.telemetry() and -a.truth.d_m > 1.0


@pytest.mark.parametrize("mode", [Mode.LOITER, Mode.BRAKE])
def test_hold_modes_stop(mode: Mode) -> None:
    v = take_off(1, alt_m=8.0)
    for _ in range(30):
        t = v.telemetry()
        v.guided_setpoint(decode_local_ned(M.MAV_FRAME_LOCAL_NED, 1479, (0, 0, 0), (3.0, 0.0, 0.0), (0, 0, 0), 0.0,
                                           0.0, t.pos_ned_m, t.attitude_rad[2]))
        v.run(0.1)
    assert v.set_mode(mode) == M.MAV_RESULT_ACCEPTED
    v.run(6.0)
    assert math.hypot(v.truth.vn_m_s, v.truth.ve_m_s) < 0.1
