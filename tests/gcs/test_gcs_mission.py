"""The mission, driven over MAVLink, against kinematic scripted ArduCopters on a fake clock."""

from __future__ import annotations

import re

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import FailureKind, Interrupt, NoticeKind, NotReady, Phase, formed_up, is_up
from formation.mission.effects import InterruptCause, ReplyKind
from formation.mission.failures import Interrupted
from formation.mission.text import altitudes_text, describe, status_line
from gcs.mavlink.observe import observe
from tests.support.mission_peer import KinematicCopter, NoTakeoffCopter


def test_mission_flies_every_phase_in_order_and_lands(make_world):
    w = make_world()
    w.run(120.0)
    r = w.mission.result
    assert r is not None and r.ok, w.log()
    assert w.entered() == [Phase.CONNECT, Phase.PREFLIGHT, Phase.ARM, Phase.TAKEOFF, Phase.FORM_UP, Phase.FLY,
                           Phase.LAND, Phase.DONE]
    assert all(p.setpoints_during_takeoff == 0 for p in w.peers.values())  # waited for IN_AIR
    assert all(not p.armed and p.d >= 0.0 for p in w.peers.values())
    metrics = w.mission.metrics()
    assert set(metrics) == {2, 3}
    for m in metrics.values():
        assert m.convergence_s is not None and m.convergence_s < 6.0
        assert m.rms_m is not None and m.rms_m < 0.05
    # The followers hold their slots behind the leader, which flew north.
    leader = w.peers[1]
    assert leader.n > 3.0
    assert w.peers[2].n == pytest.approx(leader.n - 4.0, abs=0.1)
    assert w.peers[2].e == pytest.approx(leader.e + 4.0, abs=0.1)


def test_setpoints_use_type_mask_1479_in_local_ned(make_world):
    w = make_world()
    w.run(60.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 1.0)
    sp = w.peers[2].setpoints[-1]
    assert sp.type_mask == 1479 and sp.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED
    assert sp.target_system == 2


def test_refused_takeoff_is_retried_then_fails_the_mission_and_every_vehicle_brakes(make_world):
    w = make_world(peer_cls={3: NoTakeoffCopter}, takeoff_timeout_s=10.0)
    w.run(60.0)
    r = w.mission.result
    assert r is not None and not r.ok
    f = r.failure
    assert f.kind is FailureKind.TAKEOFF_TIMEOUT and f.data.down == (3,)
    (refusal,) = f.data.refusals
    assert refusal.data.command == "MAV_CMD_NAV_TAKEOFF" and refusal.data.result == mavlink2.MAV_RESULT_FAILED
    assert refusal.sysid == 3 and f.data.timeout_s == 10.0
    # Retried with backoff (1, 2, 4, 4 s) while the phase lasted, each refusal reported.
    refused = [n for n in w.notices if n.kind is NoticeKind.REFUSED]
    assert [n.data["retry_in_s"] for n in refused][:4] == [1.0, 2.0, 4.0, 4.0]
    assert w.mission.phase is Phase.FAILED
    for p in w.peers.values():
        assert p.mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE  # everyone armed holds


def test_link_loss_in_flight_holds_the_others(make_world):
    w = make_world(duration_s=60.0)
    w.run(60.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 2.0)
    del w.net.peers[("veh", 2)]  # vehicle 2 goes silent
    w.run(w.net.now_s + 10.0)
    r = w.mission.result
    # Silence is noticed by the position check (1 s), before the HEARTBEAT timeout (3.5 s).
    assert r is not None and not r.ok and r.failure.kind is FailureKind.POSITION_STALE and r.failure.sysid == 2
    assert w.peers[1].mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE
    assert w.peers[3].mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE


def test_failing_prearm_stops_in_preflight_naming_the_vehicle(make_world):
    w = make_world(peer_kw={2: {"prearm_ok": False}}, preflight_timeout_s=5.0)
    w.run(20.0)
    r = w.mission.result
    assert r is not None and not r.ok and r.failure.kind is FailureKind.PREFLIGHT_TIMEOUT
    assert r.failure.data.problems == {2: (NotReady.PREARM_FAILING,)}
    assert not any(p.armed for p in w.peers.values())


def test_interrupt_lands_the_fleet(make_world):
    w = make_world(duration_s=60.0)
    w.run(60.0, stop_at=Phase.FLY)
    w.send(Interrupt(InterruptCause.SIGNAL, "SIGINT"))
    w.run(w.net.now_s + 60.0)
    r = w.mission.result
    assert r is not None and not r.ok and r.interrupted and r.failure.kind is FailureKind.INTERRUPTED
    assert r.failure.data == Interrupted(InterruptCause.SIGNAL, "SIGINT")
    assert w.mission.phase is Phase.DONE
    assert all(p.mode_changes[-1] == mavlink2.COPTER_MODE_LAND and not p.armed for p in w.peers.values())


def test_interrupt_before_arming_just_stops(make_world):
    w = make_world()
    w.run(5.0, stop_at=Phase.PREFLIGHT)
    w.send(Interrupt(InterruptCause.SIGNAL, "SIGINT"))
    assert w.mission.finished and w.mission.result.interrupted and w.mission.phase is Phase.DONE


def test_pure_predicates(make_world):
    assert formed_up({2: 0.1, 3: 0.2}, 0.3) and not formed_up({2: 0.1, 3: 0.4}, 0.3) and not formed_up({}, 1.0)
    w = make_world()
    w.mission.obs = observe(w.fleet, 0.0)
    assert w.mission.preflight_problems()[1] == (NotReady.NOT_HEARD, NotReady.NO_FRAME)
    w.run(1.5)
    assert w.mission.preflight_problems() == {}
    leader = observe(w.fleet, w.net.now_s)[1]
    assert not is_up(leader, 5.0)  # on the ground
    w.run(60.0, stop_at=Phase.FORM_UP)
    leader = observe(w.fleet, w.net.now_s)[1]
    assert is_up(leader, 5.0) and not leader.is_down
    w.fleet.leader.landed_state = mavlink2.MAV_LANDED_STATE_TAKEOFF  # still climbing: not up whatever the altitude
    assert not is_up(observe(w.fleet, w.net.now_s)[1], 5.0)


def test_status_line_shows_each_vehicles_altitude_during_takeoff_and_land(make_world):
    w = make_world()
    w.run(60.0, stop_at=Phase.TAKEOFF)
    w.run(w.net.now_s + 2.0)  # climbing (2 m/s; vehicle 1 starts first)
    line = status_line(w.mission, w.net.now_s)
    m = re.search(r"takeoff\s+v1 (\d+\.\d)m v2 (\d+\.\d)m v3 (\d+\.\d)m$", line)
    assert m, line
    alts = [float(a) for a in m.groups()]
    assert all(0.5 < a < 5.0 for a in alts), line  # on the way up
    assert max(abs(a + w.peers[s].d) for a, s in zip(alts, (1, 2, 3), strict=True)) < 0.6  # telemetry lags
    w.run(60.0, stop_at=Phase.LAND)
    w.run(w.net.now_s + 2.0)
    line = status_line(w.mission, w.net.now_s)
    assert re.search(r"land\s+v1 \d+\.\dm v2 \d+\.\dm v3 \d+\.\dm$", line), line
    w.run(w.net.now_s + 60.0)
    assert w.mission.phase is Phase.DONE


def test_altitudes_text_unknown_and_no_negative_zero(make_world):
    w = make_world()
    w.mission.obs = observe(w.fleet, 0.0)
    assert altitudes_text(w.mission) == "v1 - v2 - v3 -"  # nothing heard yet
    w.net.run(1.5)  # telemetry only, no mission: on the ground
    w.peers[2].d = 0.03  # a little below home (baro noise): shown as 0.0, not -0.0
    w.net.run(2.5)
    w.mission.obs = observe(w.fleet, w.net.now_s)
    assert altitudes_text(w.mission) == "v1 0.0m v2 0.0m v3 0.0m"


def test_a_command_to_an_unheard_vehicle_comes_back_as_a_typed_failure(make_world):
    from formation.mission import VehicleCommands
    from formation.mission import actions as act

    w = make_world()
    w.run(1.5)
    w.link.forget_vehicle(2, "test")  # the link forgets it: submit_command must fail, not raise
    r = w.request(lambda rid: VehicleCommands((2,), (act.LAND,), take_over=False, request_id=rid))
    assert r is None  # answered on the next tick, as an ACK would be
    w.step()
    r = w.replies[max(w.replies)]
    assert not r.ok and r.kind is ReplyKind.COMMAND_FAILED
    (f,) = r.data["failures"]
    assert f.sysid == 2 and f.data.command == "MAV_CMD_DO_SET_MODE" and f.data.result is None, f
    assert f.data.detail == "no vehicle with sysid 2 has been heard"


class SlowEkfCopter(KinematicCopter):
    """ArduCopter still converging: SYS_STATUS pre-arm healthy and a 3D fix, but ARM refused with
    ``Arm: Need Position Estimate`` (STATUSTEXT, then MAV_RESULT_FAILED) until ``ready_at_s``."""

    ready_at_s = 6.0

    def command(self, msg, now_s):
        if msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM and msg.param1 == 1 and now_s < self.ready_at_s:
            self.say(mavlink2.MAV_SEVERITY_CRITICAL, "Arm: Need Position Estimate")
            return mavlink2.MAV_RESULT_FAILED
        return super().command(msg, now_s)


def test_an_arm_refused_while_the_vehicle_initialises_is_retried_with_its_reason(make_world):
    w = make_world(peer_cls={1: SlowEkfCopter})
    w.run(120.0)
    r = w.mission.result
    assert r is not None and r.ok, w.log()
    refused = [n for n in w.notices if n.kind is NoticeKind.REFUSED]
    assert refused and all(n.sysid == 1 for n in refused)
    line = describe(refused[0])
    assert line.startswith("vehicle 1 refused to arm: Arm: Need Position Estimate"), line
    assert "retrying in 1 s" in line


def test_ardupilot_readiness_waits_for_the_ekf_position_estimate(make_world):
    w = make_world(peer_kw={2: {}}, preflight_timeout_s=3.0)
    w.peers[2].ekf_position_ok = False  # GPS 3D fix and pre-arm healthy, but no position estimate yet
    w.run(20.0)
    r = w.mission.result
    assert r is not None and r.failure.kind is FailureKind.PREFLIGHT_TIMEOUT
    assert r.failure.data.problems == {2: (NotReady.NO_POSITION_ESTIMATE,)}


def test_a_land_whose_acks_are_lost_is_sent_again_and_never_becomes_a_hold(make_world):
    w = make_world(duration_s=5.0)
    w.run(60.0, stop_at=Phase.FLY)
    w.peers[2].drop_acks = 3  # the first LAND and its two resends are lost: no answer at all
    w.run(120.0)
    r = w.mission.result
    assert r is not None and r.ok and w.mission.phase is Phase.DONE, w.log()[-5:]
    assert mavlink2.COPTER_MODE_BRAKE not in w.peers[2].mode_changes
    assert any(n.kind is NoticeKind.REFUSED and n.sysid == 2 for n in w.notices)


def test_a_command_whose_acks_are_all_lost_is_confirmed_by_telemetry(make_world):
    w = make_world(duration_s=5.0)
    w.run(2.0, stop_at=Phase.ARM)
    w.peers[2].lose_acks = 10  # it arms (and switches mode), but no COMMAND_ACK ever comes back
    w.run(120.0)
    r = w.mission.result
    assert r is not None and r.ok, w.log()[-5:]
    assert not any(n.kind is NoticeKind.REFUSED for n in w.notices)
    assert w.peers[2].lose_acks < 10  # the ACKs were really lost


def test_a_take_off_whose_ack_is_lost_and_whose_resend_is_refused_as_already_flying_counts_as_done(make_world):
    # 20 % loss: the take-off ACK is lost; the resend finds the vehicle climbing, and ArduCopter
    # answers FAILED ("can't takeoff again"): the telemetry shows it done, so it is not a refusal.
    w = make_world(duration_s=5.0)
    w.run(4.0, stop_at=Phase.TAKEOFF)
    w.peers[2].lose_acks = 1
    w.run(120.0)
    r = w.mission.result
    assert r is not None and r.ok, w.log()[-5:]
    assert w.peers[2].lose_acks == 0
    assert not any(n.kind is NoticeKind.REFUSED and n.sysid == 2 for n in w.notices), w.log()[-8:]


def test_preflight_says_what_it_waits_for_and_a_failure_on_the_ground_holds_nobody(make_world):
    w = make_world(peer_kw={2: {}}, preflight_timeout_s=3.0)
    w.peers[2].ekf_position_ok = False
    w.run(20.0)
    waiting = [describe(n) for n in w.notices if n.kind is NoticeKind.WAITING]
    assert "waiting: vehicle 2: no EKF position estimate yet" in waiting, waiting
    failed = next(describe(n) for n in w.notices if n.kind is NoticeKind.FAILED)
    assert not failed.endswith("every vehicle holds"), failed  # nothing is flying


def test_a_vehicle_that_auto_disarmed_during_a_long_stagger_is_armed_again_before_its_takeoff(make_world):
    # 100 vehicles at 0.2 s stagger: the last waits 20 s armed on the ground, past DISARM_DELAY.
    w = make_world(takeoff_delay_s={1: 0.0, 2: 0.0, 3: 12.0})
    w.run(4.0, stop_at=Phase.TAKEOFF)
    w.run(w.net.now_s + 2.0)
    w.peers[3].armed = False  # ArduCopter's auto-disarm after 10 s on the ground
    w.run(120.0)
    r = w.mission.result
    assert r is not None and r.ok, w.log()[-5:]
