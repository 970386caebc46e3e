import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.adapters import (
    VELOCITY_YAW_RATE_TYPE_MASK,
    ArduPilotAdapter,
    CopterMode,
    MavFrame,
    PX4Adapter,
    Px4MainMode,
    Px4Mode,
    UnsupportedAutopilotError,
    adapter_for,
)
from gcs.mavlink.commands import CommandError
from gcs.mavlink.link import LinkConfig, LinkManager
from tests.gcs.px4_peer import MAIN_AUTO, MAIN_OFFBOARD, SUB_LAND, SUB_LOITER, SUB_RTL, SUB_TAKEOFF, PX4Peer
from tests.support.scripted_peer import ArduPilotPeer
from tests.support.wire import fake_vehicle, heartbeat


def _run_command(net, sysid, spec, *, until_extra_s=2.0):
    txn = net.link.submit_command(sysid, spec, net.now_s)
    net.deliver(net.link.data_to_send())
    net.run(net.now_s + until_extra_s)
    assert txn.done
    return txn


@pytest.fixture
def quiet_net(net):
    net.link = LinkManager(LinkConfig(streams=()))
    return net


def test_adapter_for_heartbeat_autopilot():
    assert isinstance(adapter_for(mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA), ArduPilotAdapter)
    assert isinstance(adapter_for(mavlink2.MAV_AUTOPILOT_PX4, MavFrame.BODY_NED), PX4Adapter)
    with pytest.raises(UnsupportedAutopilotError, match="MAV_AUTOPILOT_GENERIC"):
        adapter_for(mavlink2.MAV_AUTOPILOT_GENERIC)


# -- ArduPilot -------------------------------------------------------------------------------------
def test_ardupilot_command_encoding():
    ap = ArduPilotAdapter()
    guided = ap.velocity_control_mode()
    assert guided.command == mavlink2.MAV_CMD_DO_SET_MODE
    assert guided.params[:2] == (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
    assert ap.arm().command == 400 and ap.arm().params[0] == 1
    assert ap.takeoff(12.5).params == (0, 0, 0, 0, 0, 0, 12.5)
    assert [s.params[1] for s in (ap.land(), ap.return_to_launch(), ap.brake(), ap.hold())] == [9, 6, 17, 5]
    assert all(not math.isnan(p) for p in ap.arm().params)


def test_ardupilot_mode_decoding():
    ap = ArduPilotAdapter()
    mav = fake_vehicle(1)
    guided = mav.heartbeat_encode(2, 3, 217, CopterMode.GUIDED, 4)
    loiter = mav.heartbeat_encode(2, 3, 217, CopterMode.LOITER, 4)
    assert ap.heartbeat_mode_name(guided) == "GUIDED" and ap.mode_name(17) == "BRAKE"
    assert ap.mode_name(99) == "MODE_99" and ap.decode_mode(99) is None
    assert ap.is_guided(guided) and not ap.is_guided(loiter)
    assert ap.in_velocity_control(guided)


def test_ardupilot_guided_arm_takeoff_sequence(quiet_net):
    net = quiet_net
    peer = net.attach("A", ArduPilotPeer(1))
    net.run(0.1)
    ap = adapter_for(net.link.vehicle(1).autopilot)
    with pytest.raises(CommandError, match="MAV_CMD_NAV_TAKEOFF failed: MAV_RESULT_FAILED"):
        _run_command(net, 1, ap.takeoff(10.0)).result_or_raise()  # not GUIDED, not armed
    for spec in (ap.takeoff_mode(), ap.arm(), ap.takeoff(10.0)):
        _run_command(net, 1, spec).result_or_raise()
    assert peer.custom_mode == CopterMode.GUIDED and peer.armed and peer.takeoff_alt_m == 10.0
    net.run(net.now_s + 1.0)
    assert ap.is_guided(net.link.vehicle(1).heartbeat)


def test_ardupilot_prearm_failure_is_reported(quiet_net):
    net = quiet_net
    net.attach("A", ArduPilotPeer(1, prearm_ok=False))
    net.run(0.1)
    txn = _run_command(net, 1, ArduPilotAdapter().arm())
    assert txn.error is not None and txn.error.result == mavlink2.MAV_RESULT_FAILED
    assert "COMPONENT_ARM_DISARM" in str(txn.error)


def test_lost_ack_is_retried_with_confirmation(quiet_net):
    net = quiet_net
    peer = net.attach("A", ArduPilotPeer(1))
    net.run(0.1)
    peer.drop_acks = 2
    txn = _run_command(net, 1, ArduPilotAdapter().arm())
    assert txn.accepted and txn.attempts == 3
    assert [c.confirmation for c in peer.received_of("COMMAND_LONG")] == [0, 1, 2]


# -- PX4 ---------------------------------------------------------------------------------------------
def test_px4_custom_mode_encoding():
    assert Px4Mode(Px4MainMode.OFFBOARD).custom_mode == 393216
    assert Px4Mode(Px4MainMode.POSCTL).custom_mode == 196608
    assert Px4Mode(Px4MainMode.AUTO, 2).custom_mode == 33816576
    assert Px4Mode(Px4MainMode.AUTO, 6).custom_mode == 100925440
    for custom_mode, name in [(393216, "OFFBOARD"), (33816576, "AUTO.TAKEOFF"), (50593792, "AUTO.LOITER"),
                              (84148224, "AUTO.RTL"), (100925440, "AUTO.LAND"), (196608, "POSCTL")]:  # fmt: skip
        assert PX4Adapter().mode_name(custom_mode) == name
        assert Px4Mode.from_custom_mode(custom_mode).custom_mode == custom_mode


def test_px4_commands_use_nan_for_unused_params():
    px4 = PX4Adapter()
    arm = px4.arm()
    assert arm.params[0] == 1 and all(math.isnan(p) for p in arm.params[1:])
    assert all(math.isnan(p) for p in px4.takeoff(5.0).params)
    assert px4.takeoff(5.0, amsl_alt_m=493.0).params[6] == 493.0
    offboard = px4.velocity_control_mode()
    assert offboard.params[:3] == (1, MAIN_OFFBOARD, 0) and math.isnan(offboard.params[3])
    modes = [(s.params[1], s.params[2]) for s in (px4.land(), px4.return_to_launch(), px4.hold())]
    assert modes == [(MAIN_AUTO, SUB_LAND), (MAIN_AUTO, SUB_RTL), (MAIN_AUTO, SUB_LOITER)]


def _stream_setpoints(net, px4, duration_s, rate_hz):
    t_end = net.now_s + duration_s
    while net.now_s < t_end - 1e-9:
        sp = px4.velocity_setpoint(1, int(net.now_s * 1000), 0.0, 0.0, 0.0, 0.0, 0.0)
        net.deliver([net.link.send_to(1, sp)])
        net.run(net.now_s + 1.0 / rate_hz)


def test_px4_offboard_refused_without_prestream(quiet_net):
    net = quiet_net
    net.attach("A", PX4Peer(1))
    net.run(0.1)
    px4 = adapter_for(net.link.vehicle(1).autopilot)
    txn = _run_command(net, 1, px4.velocity_control_mode(), until_extra_s=0.2)
    with pytest.raises(CommandError, match="vehicle 1: MAV_CMD_DO_SET_MODE failed: MAV_RESULT_FAILED"):
        txn.result_or_raise()
    _stream_setpoints(net, px4, duration_s=0.3, rate_hz=20.0)  # too short a proof of life
    assert not _run_command(net, 1, px4.velocity_control_mode(), until_extra_s=0.1).accepted


def test_px4_offboard_after_adapter_prestream(quiet_net):
    net = quiet_net
    peer = net.attach("A", PX4Peer(1))
    net.run(0.1)
    px4 = adapter_for(net.link.vehicle(1).autopilot)
    pre = px4.setpoint_prestream
    assert pre.rate_hz >= 2.0 and pre.duration_s >= 0.5 and pre.count >= pre.duration_s * 2.0
    _stream_setpoints(net, px4, pre.duration_s, pre.rate_hz)
    txn = net.link.submit_command(1, px4.velocity_control_mode(), net.now_s)
    net.deliver(net.link.data_to_send())
    assert txn.accepted
    assert peer.main_mode == MAIN_OFFBOARD and peer.rejected_frames == []
    net.run(net.now_s + 1.0)
    assert px4.in_velocity_control(net.link.vehicle(1).heartbeat)


def test_px4_arm_and_takeoff_goes_to_auto_takeoff(quiet_net):
    net = quiet_net
    peer = net.attach("A", PX4Peer(1))
    net.run(0.1)
    px4 = PX4Adapter()
    assert _run_command(net, 1, px4.takeoff(5.0)).error.result == mavlink2.MAV_RESULT_DENIED
    _run_command(net, 1, px4.arm()).result_or_raise()
    _run_command(net, 1, px4.takeoff(5.0)).result_or_raise()
    assert (peer.main_mode, peer.sub_mode) == (MAIN_AUTO, SUB_TAKEOFF)
    net.run(net.now_s + 1.0)
    assert px4.heartbeat_mode_name(net.link.vehicle(1).heartbeat) == "AUTO.TAKEOFF"


# -- setpoints ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("adapter_cls", [ArduPilotAdapter, PX4Adapter])
def test_local_ned_setpoint_rotates_body_velocity_by_measured_yaw(adapter_cls):
    sp = adapter_cls(MavFrame.LOCAL_NED).velocity_setpoint(3, 1234, 2.0, 1.0, -0.5, 0.1, math.pi / 2)
    assert sp.type_mask == VELOCITY_YAW_RATE_TYPE_MASK == 1479
    assert sp.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED
    assert (sp.vx, sp.vy, sp.vz) == pytest.approx((-1.0, 2.0, -0.5))  # facing east: forward → east
    assert (sp.target_system, sp.target_component, sp.time_boot_ms, sp.yaw_rate) == (3, 1, 1234, 0.1)


def test_body_ned_setpoint_is_sent_unrotated():
    sp = ArduPilotAdapter(MavFrame.BODY_NED).velocity_setpoint(3, 0, 2.0, 1.0, 0.0, -0.2, math.pi / 2)
    assert sp.coordinate_frame == mavlink2.MAV_FRAME_BODY_NED
    assert (sp.vx, sp.vy, sp.yaw_rate) == pytest.approx((2.0, 1.0, -0.2))


def test_ned_setpoint():
    sp = PX4Adapter(MavFrame.BODY_NED).velocity_setpoint_ned(2, 0, 1.0, -1.0, 0.2, 0.0)
    assert sp.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED and (sp.vx, sp.vy, sp.vz) == pytest.approx((1, -1, 0.2))


def test_px4_heartbeat_vehicle_discovered_with_px4_autopilot():
    link = LinkManager(LinkConfig(streams=()))
    link.receive("A", heartbeat(fake_vehicle(4), autopilot=mavlink2.MAV_AUTOPILOT_PX4, custom_mode=393216), 0.0)
    assert adapter_for(link.vehicle(4).autopilot).heartbeat_mode_name(link.vehicle(4).heartbeat) == "OFFBOARD"
