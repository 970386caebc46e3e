"""StationBridge over a real Fleet + Mission fed by kinematic scripted copters (fake clock)."""

from __future__ import annotations

import asyncio
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import Phase
from formation.shapes import Offset, ShapeConfig
from gcs.bus.bridge import BridgeError, StationBridge, shape_offsets, slot_ne
from gcs.bus.schema import Autopilot, CommandRequest, Event, FormationStatus, LandedState, VehicleState
from gcs.mavlink.actions import UnknownModeError, mode_spec
from gcs.mavlink.adapters import ArduPilotAdapter, CopterMode, PX4Adapter
from tests.support.mission_peer import NoTakeoffCopter


def bridge_for(w, **kw) -> StationBridge:
    return StationBridge(w.core, lambda: w.net.now_s, request=w.ask, shape=ShapeConfig(kind="v", spacing_m=4.0), **kw)


def test_state_and_formation_status_in_flight_are_valid_payloads(make_world):
    w = make_world(duration_s=30.0)
    b = bridge_for(w)
    w.run(60.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 5.0)
    states = {s.sysid: s for s in b.vehicle_states()}
    assert set(states) == {1, 2, 3}
    lead = states[1]
    assert lead.autopilot is Autopilot.ARDUPILOT and lead.armed and lead.mode == "GUIDED" and lead.alt_m > 4.0
    assert all(v.airborne and v.landed_state is LandedState.IN_AIR and v.auto_disarm_in_s is None
               for v in states.values())
    assert lead.link.rate_hz > 0 and lead.link.last_heard_s is not None and lead.link.last_heard_s < 1.0
    assert VehicleState.from_json(lead.to_json()) == lead
    status = b.formation_status()
    assert FormationStatus.from_json(status.to_json()) == status
    assert status.phase == "fly" and status.leader == 1 and status.shape == "v" and status.elapsed_s > 4.0
    for f in status.followers:
        assert math.hypot(f.ex_m, f.ey_m) < 0.2 and f.converged and f.rms_m > 0.0
        v = states[f.sysid]
        assert math.hypot(v.n_m - f.slot_n_m, v.e_m - f.slot_e_m) < 0.3  # the slot is where it flies
    assert status.converged and status.rms_m > 0.0


def test_events_carry_mission_log_and_statustext_once(make_world):
    w = make_world()
    b = bridge_for(w)
    w.run(3.0)
    w.fleet[2].update(mavlink2.MAVLink_statustext_message(mavlink2.MAV_SEVERITY_WARNING, b"PreArm: test"), 3.0)
    events = b.drain_events()
    assert any(e.kind == "info" and e.text == "phase connect" for e in events)
    st = [e for e in events if e.kind == "statustext"]
    assert [(e.sysid, e.text, e.severity) for e in st] == [(2, "PreArm: test", 4)]
    assert all(Event.from_json(e.to_json()) == e for e in events)
    assert not [e for e in b.drain_events() if e.kind == "statustext"]


@pytest.mark.asyncio
async def test_commands_give_clear_errors(make_world):
    w = make_world(peer_cls={3: NoTakeoffCopter})
    b = bridge_for(w)
    w.run(5.0)
    pump = asyncio.ensure_future(w.pump())
    try:
        r = await b(CommandRequest("takeoff", sysid=3, alt_m=5.0))
        assert not r.ok and r.error == "vehicle 3: MAV_CMD_NAV_TAKEOFF failed: MAV_RESULT_FAILED"
        r = await b(CommandRequest("land", sysid=7))
        assert not r.ok and r.error == "vehicle 7 is not in this fleet (vehicles 1, 2, 3)"
        r = await b(CommandRequest("start_formation"))  # the automatic mission
        assert not r.ok and "automatically" in r.error
        r = await b(CommandRequest("set_mode", sysid=2, mode="loiter"))
        assert r.ok and r.message == "mode LOITER" and w.peers[2].mode_changes[-1] == mavlink2.COPTER_MODE_LOITER
        r = await b(CommandRequest("set_mode", sysid=2, mode="WARP"))
        assert not r.ok and "unknown ArduCopter mode 'WARP'" in r.error
    finally:
        pump.cancel()


@pytest.mark.asyncio
async def test_fleet_commands_wait_for_every_vehicle_then_reply(make_world):
    w = make_world(operator=True)
    b = bridge_for(w)
    w.run(20.0, stop_at=Phase.READY)
    pump = asyncio.ensure_future(w.pump())
    try:
        r = await b(CommandRequest("arm"))
        assert r.ok and r.message == "arming 3 vehicles: all vehicles armed", r
        assert all(p.armed for p in w.peers.values()) and w.mission.phase is Phase.ARMED
        r = await b(CommandRequest("takeoff", alt_m=3.0))
        assert r.ok and r.message.endswith("NAV_TAKEOFF accepted by every vehicle"), r
        r = await b(CommandRequest("disarm", sysid=2))  # in flight: the vehicle refuses or obeys, the reply says
        assert r.error or r.message == "disarmed"
    finally:
        pump.cancel()


@pytest.mark.asyncio
async def test_operator_start_formation_and_set_shape_through_the_sink(make_world):
    w = make_world(operator=True)
    b = bridge_for(w)
    w.run(20.0, stop_at=Phase.READY)
    r = await b(CommandRequest("start_formation"))
    assert not r.ok and "take off first" in r.error
    r = await b(CommandRequest("set_shape", shape="line"))
    assert r.ok and r.message.startswith("shape line_abreast")
    assert w.mission.roster.offsets[2] == Offset(0.0, 4.0) and b.formation_status().shape == "line_abreast"
    r = await b(CommandRequest("set_shape", offsets=[(1.0, 2.0)]))
    assert not r.ok and "1 offsets for 2 followers" in r.error


def test_pure_helpers():
    assert mode_spec(ArduPilotAdapter(), "brake").params[1] == CopterMode.BRAKE
    px4 = mode_spec(PX4Adapter(), "hold")
    assert px4.params[1:3] == (4.0, 3.0)  # AUTO.LOITER
    with pytest.raises(UnknownModeError):
        mode_spec(PX4Adapter(), "nope")
    label, offs = shape_offsets(CommandRequest("set_shape", offsets=[(-3, 3), (-3, -3)]), ShapeConfig(), 2,
                                [Offset(-4, 4, 1.0), Offset(-4, -4, 1.0)])
    assert label == "explicit" and offs == [Offset(-3, 3, 1.0), Offset(-3, -3, 1.0)]
    with pytest.raises(BridgeError, match="unknown shape"):
        shape_offsets(CommandRequest("set_shape", shape="blob"), ShapeConfig(), 2, [])
    n, e = slot_ne((10.0, 0.0), math.pi / 2, Offset(-4.0, 4.0))  # leader faces east: behind is west, right is south
    assert n == pytest.approx(6.0) and e == pytest.approx(-4.0)
