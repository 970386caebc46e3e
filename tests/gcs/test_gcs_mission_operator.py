"""The operator-driven mission (the TUI's): phases advance only on operator requests."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from test_gcs_mission import World

from gcs.mission import Mission, MissionRequestError, Phase


def operator_world(**kw) -> World:
    w = World(**kw)
    m = w.mission
    w.mission = Mission(m.plan, w.fleet, m.submit, operator=True)
    return w


def wait_phase(w: World, phase: Phase, within_s: float = 60.0) -> None:
    w.run(w.net.now_s + within_s, stop_at=phase)
    assert w.mission.phase is phase, (w.mission.phase, w.mission.events[-5:])


def test_operator_mission_waits_then_arms_takes_off_flies_holds_lands_and_is_ready_again():
    w = operator_world(duration_s=8.0)
    wait_phase(w, Phase.READY, 20.0)
    w.run(w.net.now_s + 5.0)  # nothing happens by itself
    assert w.mission.phase is Phase.READY and not any(p.armed for p in w.peers.values())
    assert w.mission.operator_arm(w.net.now_s) == "arming 3 vehicles"
    wait_phase(w, Phase.ARMED, 10.0)
    assert all(p.armed for p in w.peers.values())
    w.mission.operator_takeoff(w.net.now_s, alt_m=4.0)
    wait_phase(w, Phase.AIRBORNE, 30.0)
    w.run(w.net.now_s + 3.0)
    assert w.mission.phase is Phase.AIRBORNE  # hovers until told
    assert all(p.setpoints_during_takeoff == 0 for p in w.peers.values())
    assert all(-p.d == pytest.approx(4.0, abs=0.3) for p in w.peers.values())
    w.mission.operator_start_formation(w.net.now_s)
    wait_phase(w, Phase.FLY, 30.0)
    wait_phase(w, Phase.HOLD, 15.0)  # the flight time is over: the formation holds, no landing
    w.run(w.net.now_s + 1.0)
    assert w.peers[1].mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE
    assert set(w.mission.metrics()) == {2, 3}
    w.mission.operator_land(w.net.now_s)
    wait_phase(w, Phase.LAND, 1.0)
    wait_phase(w, Phase.READY, 60.0)
    assert not any(p.armed for p in w.peers.values())
    assert not w.mission.finished and w.mission.result is None


def test_operator_takeoff_from_ready_arms_first_and_rtl_and_hold_work():
    w = operator_world()
    wait_phase(w, Phase.READY, 20.0)
    w.mission.operator_takeoff(w.net.now_s)
    wait_phase(w, Phase.AIRBORNE, 40.0)
    w.mission.operator_hold(w.net.now_s)
    assert w.mission.phase is Phase.HOLD
    w.run(w.net.now_s + 2.0)
    assert all(p.mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE for p in w.peers.values())
    w.mission.operator_land(w.net.now_s, rtl=True)
    w.run(w.net.now_s + 2.0)
    assert all(p.mode_changes[-1] == mavlink2.COPTER_MODE_RTL for p in w.peers.values())


def test_operator_requests_out_of_order_are_refused_with_reasons():
    w = operator_world()
    with pytest.raises(MissionRequestError, match="not ready"):
        w.mission.operator_arm(0.0)
    wait_phase(w, Phase.READY, 20.0)
    with pytest.raises(MissionRequestError, match="take off first"):
        w.mission.operator_start_formation(w.net.now_s)
    with pytest.raises(MissionRequestError, match="nothing to land"):
        w.mission.operator_land(w.net.now_s)
    with pytest.raises(MissionRequestError, match="nothing is flying"):
        w.mission.operator_hold(w.net.now_s)


def test_automatic_mission_refuses_operator_phase_requests_but_lands_early():
    w = World(duration_s=60.0)
    w.run(60.0, stop_at=Phase.FLY)
    with pytest.raises(MissionRequestError, match="automatically"):
        w.mission.operator_takeoff(w.net.now_s)
    w.mission.operator_land(w.net.now_s)
    w.run(w.net.now_s + 60.0)
    r = w.mission.result
    assert w.mission.phase is Phase.DONE and r is not None and not r.ok and "land requested" in r.reason
