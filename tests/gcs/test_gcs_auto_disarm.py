"""The auto-disarm and "airborne", decided by the station and published typed: the pure
``AutoDisarmWatch`` and the bridge over a World of scripted copters (fake clock)."""

from __future__ import annotations

from formation.mission import Phase
from formation.mission.events import Arm
from formation.shapes import ShapeConfig
from gcs.bus.bridge import StationBridge
from gcs.bus.schema import EventKind, LandedState, VehicleState
from gcs.mavlink.disarm import AutoDisarmWatch


def test_the_watch_counts_down_armed_on_the_ground_and_tells_an_auto_disarm_from_an_operators():
    w = AutoDisarmWatch()
    assert w.update(1, 0.0, armed=True, on_ground=True, delay_s=10.0).remaining_s == 10.0
    assert w.update(2, 0.0, armed=True, on_ground=True, delay_s=10.0).remaining_s == 10.0
    assert w.update(1, 4.0, armed=True, on_ground=True, delay_s=10.0).remaining_s == 6.0
    took_off = w.update(2, 5.0, armed=True, on_ground=False, delay_s=10.0)  # no countdown, never an auto-disarm
    assert took_off.remaining_s is None and not took_off.auto_disarmed
    assert not w.update(2, 30.0, armed=False, on_ground=True, delay_s=10.0).auto_disarmed  # landed, disarmed later
    assert w.update(1, 10.2, armed=False, on_ground=True, delay_s=10.0).auto_disarmed  # at the delay: by itself
    assert not w.update(1, 11.0, armed=False, on_ground=True, delay_s=10.0).auto_disarmed  # said once
    w.update(3, 20.0, armed=True, on_ground=True, delay_s=10.0)
    assert not w.update(3, 22.0, armed=False, on_ground=True, delay_s=10.0).auto_disarmed  # the operator's, at 2 s
    unknown = w.update(4, 0.0, armed=True, on_ground=True, delay_s=None)  # no adapter: no delay known
    assert unknown.remaining_s is None


def _states(b: StationBridge) -> dict[int, VehicleState]:
    return {s.sysid: s for s in b.vehicle_states()}


def test_the_bridge_publishes_airborne_the_countdown_and_an_auto_disarm_event(make_world):
    w = make_world(operator=True)
    b = StationBridge(w.core, lambda: w.net.now_s, request=w.ask, shape=ShapeConfig(kind="v", spacing_m=4.0))
    w.run(20.0, stop_at=Phase.READY)
    states = _states(b)
    assert all(v.landed_state is LandedState.ON_GROUND and not v.airborne for v in states.values())
    assert all(v.auto_disarm_in_s is None and v.auto_disarm_delay_s == 10.0 for v in states.values())
    w.request(Arm)
    w.run(w.net.now_s + 10.0, stop_at=Phase.ARMED)
    assert w.mission.phase is Phase.ARMED
    armed_at = w.net.now_s
    first = _states(b)
    assert all(v.armed and not v.airborne and v.auto_disarm_in_s == 10.0 for v in first.values())
    w.run(armed_at + 4.0)
    assert all(abs(v.auto_disarm_in_s - 6.0) < 0.1 for v in _states(b).values())
    b.drain_events()
    w.run(armed_at + 9.5)
    w.peers[2].armed = False  # the copter disarms itself (ArduCopter's DISARM_DELAY)
    w.run(armed_at + 11.0)
    states = _states(b)
    assert not states[2].armed and states[2].auto_disarm_in_s is None
    events = [e for e in b.drain_events() if e.kind is EventKind.AUTO_DISARM]
    assert [e.sysid for e in events] == [2]
    assert not [e for e in b.drain_events() if e.kind is EventKind.AUTO_DISARM]  # once
