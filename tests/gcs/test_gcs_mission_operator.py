"""The operator-driven mission (the TUI's): phases advance only on operator requests."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import Arm, FailureKind, Hold, Land, NoticeKind, Phase, StartFormation, Takeoff
from formation.mission.effects import LandCause, PhaseRefusal, ReplyKind
from formation.mission.failures import OperatorLand
from formation.mission.text import describe
from tests.support.wait import wait_phase


def test_operator_mission_waits_then_arms_takes_off_flies_holds_lands_and_is_ready_again(make_world):
    w = make_world(operator=True, duration_s=8.0)
    wait_phase(w, Phase.READY, 20.0)
    w.run(w.net.now_s + 5.0)  # nothing happens by itself
    assert w.mission.phase is Phase.READY and not any(p.armed for p in w.peers.values())
    assert w.request(Arm) is None  # answered once every vehicle is armed
    rid = w.last_request_id
    wait_phase(w, Phase.ARMED, 10.0)
    r = w.replies[rid]
    assert r.ok and r.kind is ReplyKind.DONE and r.data == {"request": "arm", "n": 3}
    assert all(p.armed for p in w.peers.values())
    w.request(lambda rid: Takeoff(4.0, request_id=rid))
    wait_phase(w, Phase.AIRBORNE, 30.0)
    w.run(w.net.now_s + 3.0)
    assert w.mission.phase is Phase.AIRBORNE  # hovers until told
    assert all(p.setpoints_during_takeoff == 0 for p in w.peers.values())
    assert all(-p.d == pytest.approx(4.0, abs=0.3) for p in w.peers.values())
    assert w.request(StartFormation).ok
    wait_phase(w, Phase.FLY, 30.0)
    wait_phase(w, Phase.HOLD, 15.0)  # the flight time is over: the formation holds, no landing
    w.run(w.net.now_s + 1.0)
    assert w.peers[1].mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE
    assert set(w.mission.metrics()) == {2, 3}
    w.request(Land)
    assert w.mission.phase is Phase.LAND
    wait_phase(w, Phase.READY, 60.0)
    assert not any(p.armed for p in w.peers.values())
    assert not w.mission.finished and w.mission.result is None


def test_operator_takeoff_from_ready_arms_first_and_rtl_and_hold_work(make_world):
    w = make_world(operator=True)
    wait_phase(w, Phase.READY, 20.0)
    w.request(Takeoff)
    wait_phase(w, Phase.AIRBORNE, 40.0)
    w.request(Hold)
    assert w.mission.phase is Phase.HOLD
    w.run(w.net.now_s + 2.0)
    assert all(p.mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE for p in w.peers.values())
    w.request(lambda rid: Land(rtl=True, request_id=rid))
    w.run(w.net.now_s + 2.0)
    assert all(p.mode_changes[-1] == mavlink2.COPTER_MODE_RTL for p in w.peers.values())


def test_operator_requests_out_of_order_are_refused_with_reasons(make_world):
    w = make_world(operator=True)
    w.run(0.1)
    r = w.request(Arm)
    assert r is not None and not r.ok and r.kind is ReplyKind.NOT_READY
    wait_phase(w, Phase.READY, 20.0)
    for event, why in ((StartFormation, PhaseRefusal.NOT_AIRBORNE), (Land, PhaseRefusal.NOTHING_TO_LAND),
                       (Hold, PhaseRefusal.NOTHING_FLYING)):
        r = w.request(event)
        assert r is not None and not r.ok and r.kind is ReplyKind.WRONG_PHASE and r.data["why"] is why, (event, r)
    assert w.mission.phase is Phase.READY


def test_automatic_mission_refuses_operator_phase_requests_but_lands_early(make_world):
    w = make_world(duration_s=60.0)
    w.run(60.0, stop_at=Phase.FLY)
    r = w.request(Takeoff)
    assert r is not None and not r.ok and r.kind is ReplyKind.AUTOMATIC
    w.request(Land)
    w.run(w.net.now_s + 60.0)
    r = w.mission.result
    assert w.mission.phase is Phase.DONE and r is not None and not r.ok and r.failure.kind is FailureKind.OPERATOR_LAND
    assert r.failure.data == OperatorLand(rtl=False, cause=LandCause.OPERATOR)


def test_every_transition_is_in_the_table_and_each_policy_decides_every_decision():
    from formation.mission.phases import TRANSITIONS, Decision
    from formation.mission.policy import AUTOMATIC, OPERATOR

    for policy in (AUTOMATIC, OPERATOR):
        assert set(policy.decisions) == set(Decision)
    reachable = {t for t in TRANSITIONS.values() if isinstance(t, Phase)}
    reachable |= {p for policy in (AUTOMATIC, OPERATOR) for p in policy.decisions.values() if isinstance(p, Phase)}
    assert reachable | {Phase.CONNECT} == set(Phase)  # every phase is entered from the table


def test_a_hold_pauses_the_automatic_mission_and_start_formation_resumes_where_it_was(make_world):
    w = make_world(duration_s=20.0)
    w.run(60.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 4.0)
    north_at_hold = w.peers[1].n
    r = w.request(Hold)
    assert w.mission.phase is Phase.HOLD and w.mission.result is None  # a pause, not a failure
    w.run(w.net.now_s + 5.0)
    assert all(p.mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE for p in w.peers.values())
    assert w.mission.phase is Phase.HOLD and not w.mission.finished
    r = w.request(StartFormation)
    assert r.ok and r.kind is ReplyKind.FORMATION_STARTED and r.data["resumed"], r
    w.run(w.net.now_s + 60.0)
    r = w.mission.result
    assert r is not None and r.ok and w.mission.phase is Phase.DONE, w.log()[-6:]
    # It flew on from where it was: the leader never went back south toward the start.
    assert w.peers[1].n > north_at_hold
    entered = w.entered()
    assert entered[entered.index(Phase.HOLD):] == [Phase.HOLD, Phase.FORM_UP, Phase.FLY, Phase.LAND, Phase.DONE]
    # The flight time excludes the hold: 20 s flown in all, then the landing.
    assert any(n.kind is NoticeKind.FLIGHT_COMPLETE for n in w.notices)


def test_an_automatic_mission_held_with_no_command_lands_after_the_hold_timeout(make_world):
    w = make_world(duration_s=60.0, hold_timeout_s=5.0)
    w.run(60.0, stop_at=Phase.FLY)
    held_at = w.net.now_s
    w.request(Hold)
    hold = next(n for n in w.notices if n.kind is NoticeKind.HOLD)
    assert hold.data["timeout_s"] == 5.0 and "landing in 5 s unless told" in describe(hold)
    w.run(w.net.now_s + 60.0)
    r = w.mission.result
    assert w.mission.phase is Phase.DONE and r is not None and not r.ok
    assert r.failure.kind is FailureKind.HOLD_TIMEOUT and r.failure.data.timeout_s == 5.0
    land_at = next(e.t_s for e in w.core.events if e.notice.kind is NoticeKind.PHASE
                   and e.notice.data["phase"] == "land")
    assert 5.0 <= land_at - held_at <= 5.2
    assert all(not p.armed for p in w.peers.values())


def test_the_operator_mission_hovers_past_the_hold_timeout(make_world):
    w = make_world(operator=True, hold_timeout_s=2.0)
    wait_phase(w, Phase.READY, 20.0)
    w.request(Takeoff)
    wait_phase(w, Phase.AIRBORNE, 40.0)
    w.request(Hold)
    w.run(w.net.now_s + 10.0)
    assert w.mission.phase is Phase.HOLD  # somebody is in charge: no landing by itself


def _airborne(w) -> None:
    """The fleet is already flying when this ground station starts (the previous one died)."""
    for p in w.peers.values():
        p.armed, p.d, p.custom_mode = True, -5.0, mavlink2.COPTER_MODE_GUIDED


def test_a_restarted_operator_station_takes_a_flying_fleet_over_without_commanding_it(make_world):
    w = make_world(operator=True)
    _airborne(w)
    wait_phase(w, Phase.AIRBORNE, 20.0)
    assert any(n.kind is NoticeKind.REACQUIRED for n in w.notices)
    w.run(w.net.now_s + 3.0)
    for p in w.peers.values():  # nothing armed, taken off or moved: no command went out at all
        assert p.received_of("COMMAND_LONG") == [] or all(
            c.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL for c in p.received_of("COMMAND_LONG"))
        assert p.armed and p.d == -5.0
    w.request(Land)  # and the operator can land it (or start the formation)
    wait_phase(w, Phase.READY, 60.0)
    assert all(p.landed for p in w.peers.values())


@pytest.mark.parametrize("then", ["land", "formation"])
def test_a_restarted_headless_station_lands_or_flies_the_fleet_it_found(make_world, then):
    w = make_world(duration_s=10.0, reacquire=then)
    _airborne(w)
    w.run(120.0)
    entered = w.entered()
    assert Phase.ARM not in entered and Phase.TAKEOFF not in entered, entered
    r = w.mission.result
    if then == "land":
        assert entered[-2:] == [Phase.LAND, Phase.DONE] and Phase.FLY not in entered
    else:
        assert Phase.FLY in entered and r is not None and r.ok, w.log()[-5:]
    assert all(p.landed for p in w.peers.values())
