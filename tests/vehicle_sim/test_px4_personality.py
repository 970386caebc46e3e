"""The PX4 personality (vehicle_sim --autopilot px4) against what PX4 SITL was measured to do.

Every expectation here was seen on the wire of a real PX4 SITL (SIH quadrotor, PX4 main of
2026-03) driven by the same sequence: see vehicle_sim/px4/startup.py and the report of that run.
"""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import GCS_ADDR, decode, of_type
from vehicle_sim.px4.endpoint import Px4Endpoint, bytewise
from vehicle_sim.px4.modes import Main, Nav, custom_mode
from vehicle_sim.px4.params import px4_store
from vehicle_sim.px4.vehicle import Px4Vehicle

M = mavlink2
LOITER = custom_mode(Nav.AUTO_LOITER)
TAKEOFF = custom_mode(Nav.AUTO_TAKEOFF)
OFFBOARD = custom_mode(Nav.OFFBOARD)
RTL = custom_mode(Nav.AUTO_RTL)
LAND = custom_mode(Nav.AUTO_LAND)


class Px4Sim:
    """A Px4Vehicle + Px4Endpoint in sim time, and a ground station (255/190) talking to it."""

    def __init__(self, **params: float) -> None:
        self.vehicle = Px4Vehicle(1, params=px4_store(params))
        self.endpoint = Px4Endpoint(self.vehicle, 1, outputs=[GCS_ADDR])
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.got: list[M.MAVLink_message] = []
        self.streaming = False
        self.setpoint = None   # what is streamed (None: zero velocity in LOCAL_NED, mask 1479)
        self.gcs_alive = True

    def run(self, seconds: float) -> list[M.MAVLink_message]:
        out = []
        steps = round(seconds / self.vehicle.dt_s)
        for i in range(steps):
            self.vehicle.step()
            if i % 8 == 0:   # 50 Hz
                out += self.endpoint.tick(self.vehicle.time_s)
                if self.streaming and i % 20 == 0:
                    self.send(self.setpoint or self.mav.set_position_target_local_ned_encode(
                        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
            if i % 400 == 0 and self.gcs_alive:
                self.send(self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        msgs = decode(out, GCS_ADDR)
        self.got += msgs
        return msgs

    def send(self, msg) -> list[M.MAVLink_message]:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        msgs = decode(self.endpoint.receive(buf, GCS_ADDR, self.vehicle.time_s), GCS_ADDR)
        msgs += decode(self.endpoint.tick(self.vehicle.time_s), GCS_ADDR)
        self.got += msgs
        return msgs

    def command(self, command: int, *params: float) -> list[M.MAVLink_message]:
        p = list(params) + [math.nan] * (7 - len(params))
        return self.send(self.mav.command_long_encode(1, 1, command, 0, *p))

    def results(self, replies, command: int) -> list[int]:
        return [a.result for a in of_type(replies, "COMMAND_ACK") if a.command == command]

    def texts(self, replies) -> list[str]:
        """Whole texts (PX4 sends a longer one in 50-character chunks of one id)."""
        out: list[str] = []
        last_id = None
        for t in of_type(replies, "STATUSTEXT"):
            if t.chunk_seq > 0 and t.id == last_id:
                out[-1] += t.text
            else:
                out.append(t.text)
            last_id = t.id
        return out

    def heartbeat(self) -> M.MAVLink_message:
        return of_type(self.got, "HEARTBEAT")[-1]

    def hello(self) -> None:
        self.send(self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def ready(self) -> None:
        self.run(5.5)
        assert self.heartbeat().system_status == M.MAV_STATE_STANDBY

    def airborne(self) -> None:
        self.ready()
        assert self.results(self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), 400) == [M.MAV_RESULT_ACCEPTED]
        r = self.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, self.vehicle.home.alt_msl_m + 5.0)
        assert self.results(r, M.MAV_CMD_NAV_TAKEOFF) == [M.MAV_RESULT_ACCEPTED]
        self.run(12.0)
        assert self.heartbeat().custom_mode == LOITER


def test_starts_up_as_measured_on_px4_sitl():
    s = Px4Sim()
    assert s.run(1.5) == []                      # PX4's MAVLink module is not up yet
    s.run(0.2)
    hb = s.heartbeat()
    assert (hb.autopilot, hb.type) == (M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR)
    assert (hb.custom_mode, hb.base_mode, hb.system_status) == (0x03040000, 29, M.MAV_STATE_UNINIT)
    assert of_type(s.got, "GLOBAL_POSITION_INT") == []   # no position yet
    assert of_type(s.got, "EKF_STATUS_REPORT") == []
    s.run(1.7)
    assert of_type(s.got, "GLOBAL_POSITION_INT")          # from 3.2 s
    assert s.heartbeat().system_status == M.MAV_STATE_UNINIT
    status = of_type(s.got, "SYS_STATUS")[-1]
    assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    s.run(1.7)                                    # 4.85 s: STANDBY and the pre-arm bit together (1 Hz)
    assert s.heartbeat().system_status == M.MAV_STATE_STANDBY
    status = of_type(s.got, "SYS_STATUS")[-1]
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert not (status.onboard_control_sensors_present | status.onboard_control_sensors_enabled) \
        & M.MAV_SYS_STATUS_PREARM_CHECK
    assert (status.onboard_control_sensors_present, status.onboard_control_sensors_enabled,
            status.onboard_control_sensors_health) == (0x300402F, 0x301402F, 0x1320C83F)


def test_an_early_arm_is_temporarily_rejected_with_px4s_text_in_chunks():
    s = Px4Sim()
    s.run(2.0)
    s.hello()   # PX4 sends STATUSTEXT only once it has heard a ground station
    r = s.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)   # forced: the checks still run (external)
    assert s.results(r, 400) == [M.MAV_RESULT_TEMPORARILY_REJECTED]
    assert s.texts(r) == ["Arming denied: Resolve system health failures first\t"]
    chunks = of_type(r, "STATUSTEXT")
    assert [c.chunk_seq for c in chunks] == [0, 1] and chunks[0].id == chunks[1].id
    assert chunks[0].severity == M.MAV_SEVERITY_CRITICAL
    assert not s.vehicle.armed


def test_do_set_mode_is_acked_twice_and_offboard_needs_setpoints_first():
    s = Px4Sim()
    s.airborne()
    r = s.command(M.MAV_CMD_DO_SET_MODE, 1, Main.OFFBOARD, 0)
    assert s.results(r, M.MAV_CMD_DO_SET_MODE) == [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED]
    assert s.texts(r) == ["Switching to Offboard is currently not available\t"]
    s.run(1.0)
    assert s.heartbeat().custom_mode == LOITER
    s.streaming = True
    s.run(1.0)
    r = s.command(M.MAV_CMD_DO_SET_MODE, 1, Main.OFFBOARD, 0)
    assert s.results(r, M.MAV_CMD_DO_SET_MODE) == [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_ACCEPTED]
    s.run(1.5)
    hb = s.heartbeat()
    assert (hb.custom_mode, hb.base_mode) == (OFFBOARD, 145)


def test_losing_the_setpoints_is_a_failsafe_return_then_landing_and_disarm():
    s = Px4Sim()
    _offboard(s)
    s.streaming = False
    got = s.run(2.5)                             # COM_OF_LOSS_T 1 s, no RC: NAV_RCL_ACT = Return
    assert "Failsafe activated\t" in s.texts(got)
    assert any(t.startswith("RTL: start return at") for t in s.texts(got))
    hb = s.heartbeat()
    assert (hb.custom_mode, hb.system_status) == (RTL, M.MAV_STATE_CRITICAL)
    got = s.run(25.0)
    assert "Landing detected\t" in s.texts(got) and "Disarmed by landing\t" in s.texts(got)
    hb = s.heartbeat()
    # After the disarm the nav state is the user's last choice (OFFBOARD), not armable without setpoints.
    assert (hb.custom_mode, hb.base_mode, hb.system_status) == (OFFBOARD, 17, M.MAV_STATE_UNINIT)


def test_takeoff_altitude_is_amsl_and_nan_means_mis_takeoff_alt():
    s = Px4Sim()
    s.airborne()
    assert s.vehicle.telemetry().rel_alt_m == pytest.approx(5.0, abs=0.3)
    assert of_type(s.got, "HEARTBEAT")[-1].custom_mode == LOITER
    modes = [hb.custom_mode for hb in of_type(s.got, "HEARTBEAT")]
    assert TAKEOFF in modes
    t = Px4Sim(MIS_TAKEOFF_ALT=3.0)
    t.ready()
    t.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    r = t.command(M.MAV_CMD_NAV_TAKEOFF)
    assert t.results(r, M.MAV_CMD_NAV_TAKEOFF) == [M.MAV_RESULT_ACCEPTED]
    assert "Using default takeoff altitude: 3.0 m\t" in t.texts(r)
    t.run(12.0)
    assert t.vehicle.telemetry().rel_alt_m == pytest.approx(3.0, abs=0.3)


def test_land_is_always_allowed_and_disarm_follows_com_disarm_land():
    s = Px4Sim()
    s.airborne()
    r = s.command(M.MAV_CMD_NAV_LAND)
    assert s.results(r, M.MAV_CMD_NAV_LAND) == [M.MAV_RESULT_ACCEPTED]
    assert s.texts(r) == ["Landing at current position\t"]
    got = s.run(20.0)
    texts = s.texts(got)
    assert texts.index("Landing detected\t") < texts.index("Disarmed by landing\t")
    assert not s.vehicle.armed and s.heartbeat().custom_mode == LOITER
    r = s.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)   # already disarmed
    assert s.results(r, 400) == [M.MAV_RESULT_ACCEPTED]


def test_disarm_in_the_air_is_refused_unless_forced():
    s = Px4Sim()
    s.airborne()
    r = s.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert s.results(r, 400) == [M.MAV_RESULT_TEMPORARILY_REJECTED]
    assert s.texts(r) == ["Disarming denied: not landed\t"]


def test_setpoints_in_frames_px4_does_not_take_are_dropped_with_its_text():
    s = Px4Sim()
    s.run(2.0)
    s.hello()
    r = s.send(s.mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_OFFSET_NED, 1479,
                                                           0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0))
    assert s.texts(r) == ["SET_POSITION_TARGET_LOCAL_NED coordinate frame 7 unsupported\t"]
    assert not s.vehicle.offboard_signal()


def test_parameters_are_px4s_with_int32_bytewise():
    s = Px4Sim()
    s.run(2.0)
    store = s.vehicle.params
    for name in ("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "NAV_DLL_ACT", "MIS_TAKEOFF_ALT", "COM_DISARM_LAND",
                 "MPC_XY_VEL_MAX", "MPC_ACC_HOR", "MAV_SYS_ID"):
        assert name in store
    for name in ("FS_GCS_ENABLE", "GUID_TIMEOUT", "WPNAV_ACCEL", "SR0_POSITION", "DISARM_DELAY", "SYSID_THISMAV"):
        assert name not in store
    r = s.send(s.mav.param_request_read_encode(1, 1, b"NAV_DLL_ACT", -1))
    (pv,) = of_type(r, "PARAM_VALUE")
    assert pv.param_type == M.MAV_PARAM_TYPE_INT32 and pv.param_value == 0.0
    assert pv.param_index == store.index_of("NAV_DLL_ACT")
    s.send(s.mav.param_set_encode(1, 1, b"NAV_DLL_ACT", bytewise(3), M.MAV_PARAM_TYPE_INT32))
    assert store["NAV_DLL_ACT"] == 3
    s.send(s.mav.param_set_encode(1, 1, b"MPC_ACC_HOR", 3.5, M.MAV_PARAM_TYPE_REAL32))
    s.run(0.1)
    assert s.vehicle.inner.params["WPNAV_ACCEL"] == pytest.approx(350.0)   # linked onto the cascade


@pytest.mark.e2e
def test_cli_refuses_ardupilot_names_for_a_px4(tmp_path):
    r = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", "--autopilot", "px4", "--param", "FS_GCS_ENABLE=5"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert "FS_GCS_ENABLE" in r.stderr and "px4" in r.stderr
    assert "Traceback" not in r.stderr


def test_losing_the_ground_station_holds_then_lands_with_nav_dll_act():
    s = Px4Sim(NAV_DLL_ACT=3)
    s.airborne()
    s.gcs_alive = False
    s.run(10.5)                                   # COM_DL_LOSS_T 10 s
    assert s.vehicle.nav is Nav.AUTO_LOITER and s.vehicle.failsafe is not None
    s.run(3.0)
    assert s.vehicle.nav is Nav.AUTO_LOITER       # Hold for COM_FAIL_ACT_T (5 s) first, as measured
    s.run(3.0)
    assert s.vehicle.nav is Nav.AUTO_LAND
    assert s.vehicle.telemetry().system_status == M.MAV_STATE_CRITICAL


def test_with_nav_dll_act_arming_needs_a_ground_station_heard():
    s = Px4Sim(NAV_DLL_ACT=3)
    s.gcs_alive = False
    s.run(5.5)
    assert s.heartbeat().system_status == M.MAV_STATE_UNINIT   # not ready without a GCS
    r = s.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert s.results(r, 400) == [M.MAV_RESULT_TEMPORARILY_REJECTED]
    s.hello()
    assert s.results(s.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), 400) == [M.MAV_RESULT_ACCEPTED]


def _offboard(s: Px4Sim) -> None:
    s.airborne()
    s.streaming = True
    s.run(1.0)
    s.command(M.MAV_CMD_DO_SET_MODE, 1, Main.OFFBOARD, 0)
    s.run(1.0)
    assert s.heartbeat().custom_mode == OFFBOARD


def _global_setpoint(s: Px4Sim, north_m: float, east_m: float, vel_ned: tuple[float, float, float],
                     frame: int = M.MAV_FRAME_GLOBAL_INT, mask: int = M.POSITION_TARGET_TYPEMASK_YAW_IGNORE):
    """SET_POSITION_TARGET_GLOBAL_INT at (north, east) m from home, 5 m up (alt AMSL), with a velocity."""
    lat, lon, alt = s.vehicle.inner.geodetic(north_m, east_m, -5.0)
    return s.mav.set_position_target_global_int_encode(0, 1, 1, frame, mask, round(lat * 1e7), round(lon * 1e7),
                                                       alt, *vel_ned, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_a_global_position_with_a_velocity_is_flown_as_px4s_p_loop_around_the_velocity():
    """PX4 PositionControl: velocity setpoint = feed-forward + MPC_XY_P × position error. A position
    alone is reached; the same position with a steady velocity feed-forward is held where the two
    balance, v / MPC_XY_P beyond it (ArduCopter's rule, fly to the position, would sit on it)."""
    s = Px4Sim()
    _offboard(s)
    s.setpoint = _global_setpoint(s, 3.0, 0.0, (0.0, 0.0, 0.0))
    s.run(10.0)
    est = s.vehicle.estimate
    assert (est.n_m, est.e_m, est.d_m) == pytest.approx((3.0, 0.0, -5.0), abs=0.05)
    s.setpoint = _global_setpoint(s, 3.0, 0.0, (0.0, 0.4, 0.0))
    s.run(12.0)
    est = s.vehicle.estimate
    beyond = 0.4 / s.vehicle.params["MPC_XY_P"]
    assert (est.n_m, est.e_m) == pytest.approx((3.0, beyond), abs=0.05)
    assert math.hypot(est.vn_m_s, est.ve_m_s) < 0.05   # at rest there
    s.vehicle.params.set("MPC_XY_P", 0.5)
    s.run(12.0)
    assert s.vehicle.estimate.e_m == pytest.approx(0.4 / 0.5, abs=0.05)


def test_global_setpoints_in_frames_px4_does_not_take_are_dropped():
    s = Px4Sim()
    s.run(2.0)
    s.hello()
    r = s.send(_global_setpoint(s, 0.0, 0.0, (0.0, 0.0, 0.0), frame=M.MAV_FRAME_LOCAL_NED))
    assert s.texts(r) == ["SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame 1\t"]
    r = s.send(_global_setpoint(s, 0.0, 0.0, (0.0, 0.0, 0.0), frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT))
    assert s.texts(r) == []                      # no terrain estimate: dropped without a word
    assert not s.vehicle.offboard_signal()
    s.send(_global_setpoint(s, 0.0, 0.0, (0.0, 0.0, 0.0), frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
    assert s.vehicle.offboard_signal()           # a valid one is proof of life
