"""The mission's neutral actions as ArduPilot / PX4 commands, and the driver's one command path."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.geodesy import LocalTangentPlane
from formation.mission import actions as act
from formation.mission.effects import Setpoint, SetpointFrame
from gcs.mavlink.actions import UnknownModeError, command_spec, hold_spec, mode_spec, setpoint_message, takeoff_spec
from gcs.mavlink.adapters import ArduPilotAdapter, CopterMode, PX4Adapter
from gcs.mavlink.fleet import Geodetic, VehicleProxy

AP, PX4 = ArduPilotAdapter(), PX4Adapter()
HOME = Geodetic(0.0, 0.0, 100.0)


def test_each_action_becomes_what_the_autopilot_wants():
    guided = command_spec(AP, act.TAKEOFF_MODE, HOME)
    assert guided is not None and guided.command == mavlink2.MAV_CMD_DO_SET_MODE and guided.params[1] == 4
    assert command_spec(PX4, act.TAKEOFF_MODE, HOME) is None  # PX4 takes off from any mode: nothing to send
    assert command_spec(AP, act.ARM, HOME).params[0] == 1 and command_spec(AP, act.DISARM, HOME).params[0] == 0
    assert command_spec(AP, act.takeoff(5.0), HOME).params[6] == 5.0  # relative to home
    assert command_spec(PX4, act.takeoff(5.0), HOME).params[6] == 105.0  # AMSL
    assert command_spec(AP, act.HOLD, HOME).params[1] == CopterMode.BRAKE
    assert command_spec(PX4, act.HOLD, HOME).params[1:3] == (4, 3)  # AUTO.LOITER
    assert command_spec(AP, act.LAND, HOME).params[1] == CopterMode.LAND
    assert command_spec(PX4, act.RTL, HOME).params[1:3] == (4, 5)
    assert command_spec(PX4, act.VELOCITY_MODE, HOME).params[1] == 6  # OFFBOARD
    assert command_spec(AP, act.set_mode("loiter"), HOME).params[1] == CopterMode.LOITER
    assert hold_spec(PX4) == command_spec(PX4, act.HOLD, HOME)
    assert takeoff_spec(PX4, 5.0, None).params[6] != takeoff_spec(PX4, 5.0, None).params[6]  # NaN: MIS_TAKEOFF_ALT
    with pytest.raises(UnknownModeError, match="unknown ArduCopter mode 'WARP'"):
        command_spec(AP, act.set_mode("WARP"), HOME)
    assert mode_spec(PX4, "hold").params[1:3] == (4.0, 3.0)


def test_setpoints_are_1479_in_the_configured_frame():
    p = VehicleProxy(2)
    assert setpoint_message(p, Setpoint(2, SetpointFrame.NED, 1, 0, 0, 0)) is None  # no autopilot known yet
    p.adapter = ArduPilotAdapter()
    body = setpoint_message(p, Setpoint(2, SetpointFrame.BODY, 1.0, 0.0, 0.0, 0.1, yaw_rad=math.pi / 2))
    assert body.type_mask == 1479 and body.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED
    assert body.vx == pytest.approx(0.0, abs=1e-9) and body.vy == pytest.approx(1.0) and body.yaw_rate == 0.1


def test_px4_gets_the_reference_point_velocity_and_acceleration_in_global_int_ardupilot_the_velocity():
    plane = LocalTangentPlane(-35.363262, 149.165237, 584.0)
    sp = Setpoint(2, SetpointFrame.BODY, 1.0, 0.0, -0.2, 0.1, math.pi / 2, (0.3, -0.4, 0.1), (12.0, -3.0, -20.0))
    px4 = VehicleProxy(2)
    px4.adapter = PX4Adapter()
    m = setpoint_message(px4, sp, plane)
    assert m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    assert (m.coordinate_frame, m.type_mask) == (mavlink2.MAV_FRAME_GLOBAL_INT, 1024)   # yaw ignored only
    assert plane.to_ned(m.lat_int / 1e7, m.lon_int / 1e7, m.alt) == pytest.approx((12.0, -3.0, -20.0), abs=0.01)
    assert (m.vx, m.vy, m.vz) == pytest.approx((0.0, 1.0, -0.2), abs=1e-6)   # body → NED by the yaw
    assert (m.afx, m.afy, m.afz, m.yaw_rate) == pytest.approx((0.3, -0.4, 0.1, 0.1))
    # Without a formation frame yet: velocity + acceleration in LOCAL_NED.
    m = setpoint_message(px4, sp, None)
    assert (m.get_type(), m.type_mask, m.afx) == ("SET_POSITION_TARGET_LOCAL_NED", 1031, pytest.approx(0.3))
    ap = VehicleProxy(2)
    ap.adapter = ArduPilotAdapter()
    plain = Setpoint(2, SetpointFrame.BODY, 1.0, 0.0, -0.2, 0.1, math.pi / 2)
    assert setpoint_message(ap, sp, plane).to_dict() == setpoint_message(ap, plain, plane).to_dict()   # 1479, as before
