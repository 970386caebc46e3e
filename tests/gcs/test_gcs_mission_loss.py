"""Losing the leader (link or mode) or a follower during the formation: who holds, and the reason."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import FailureKind, NoticeKind, Phase, StartFormation, Takeoff
from formation.mission import events as ev
from formation.mission.effects import FellOut, ReplyKind
from tests.gcs.px4_peer import MAIN_AUTO, SUB_LOITER, KinematicPX4, px4_custom_mode
from tests.support.mission_peer import KinematicCopter
from tests.support.wait import wait_phase

PX4_LOITER = px4_custom_mode(MAIN_AUTO, SUB_LOITER)
ARDUPILOT = {1: KinematicCopter, 2: KinematicCopter, 3: KinematicCopter}
ALL_PX4 = {1: KinematicPX4, 2: KinematicPX4, 3: KinematicPX4}


def flying(make_world, peer_cls):
    w = make_world(duration_s=60.0, peer_cls=peer_cls)
    w.run(90.0, stop_at=Phase.FLY)
    assert w.mission.phase is Phase.FLY, w.log()
    w.run(w.net.now_s + 2.0)
    return w


def holding(peer: KinematicCopter) -> bool:
    if isinstance(peer, KinematicPX4):
        return peer.custom_mode == PX4_LOITER
    return peer.mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE


def stopped_first(peer: KinematicCopter) -> bool:
    last = peer.setpoints[-1]  # the last setpoint obeyed: zero velocity and yaw rate
    return (last.vx, last.vy, last.vz, last.yaw_rate) == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("peer_cls", [ARDUPILOT, ALL_PX4], ids=["ardupilot", "px4"])
def test_leader_link_lost_every_follower_holds(make_world, peer_cls):
    w = flying(make_world, peer_cls)
    lost_at = w.net.now_s
    del w.net.peers[("veh", 1)]  # the leader goes silent (no HEARTBEAT, no telemetry)
    w.run(w.net.now_s + 10.0)
    r = w.mission.result
    assert r is not None and not r.ok and w.mission.phase is Phase.FAILED
    # In the formation, silence trips the position-staleness check, long before the 3.5 s
    # HEARTBEAT timeout: the followers must not chase a leader nobody hears.
    assert r.failure.kind is FailureKind.POSITION_STALE and r.failure.sysid == 1
    assert r.failure.uncommanded == () and 1.0 <= r.failure.data.age_s <= 1.2
    assert r.failure.data.leader and r.failure.data.heartbeat_age_s < 3.5  # heard lately: stale, not lost
    failed_at = w.failed_at()
    assert 1.0 <= failed_at - lost_at <= 1.0 + 0.2
    for s in (2, 3):
        assert holding(w.peers[s]) and stopped_first(w.peers[s]), s
        assert w.peers[s].armed  # holding in the air, not landing


@pytest.mark.parametrize("peer_cls", [ARDUPILOT, ALL_PX4], ids=["ardupilot", "px4"])
def test_leader_leaving_its_mode_holds_the_followers_and_not_the_leader(make_world, peer_cls):
    w = flying(make_world, peer_cls)
    leader = w.peers[1]
    px4 = isinstance(leader, KinematicPX4)
    leader.custom_mode = PX4_LOITER if px4 else mavlink2.COPTER_MODE_LOITER  # e.g. the pilot took over
    commands_before = len(leader.received_of("COMMAND_LONG"))
    w.run(w.net.now_s + 5.0)
    r = w.mission.result
    assert r is not None and not r.ok
    assert r.failure.kind is FailureKind.LEFT_MODE and r.failure.uncommanded == (1,) and r.failure.data.leader
    wanted, now = ("OFFBOARD", "AUTO.LOITER") if px4 else ("GUIDED", "LOITER")
    assert (r.failure.data.wanted, r.failure.data.mode) == (wanted, now)
    for s in (2, 3):
        assert holding(w.peers[s]) and stopped_first(w.peers[s]), s
    # The leader is left to whoever changed its mode: no command, no more setpoints.
    assert len(leader.received_of("COMMAND_LONG")) == commands_before
    assert leader.custom_mode == (PX4_LOITER if px4 else mavlink2.COPTER_MODE_LOITER)


def test_follower_link_lost_holds_the_whole_fleet(make_world):
    w = flying(make_world, ARDUPILOT)
    del w.net.peers[("veh", 3)]
    w.run(w.net.now_s + 10.0)
    r = w.mission.result
    assert r is not None and not r.ok
    f = r.failure
    assert f.kind is FailureKind.POSITION_STALE and f.sysid == 3 and f.data.role == "follower"
    assert not f.data.leader and 1.0 <= f.data.age_s <= 1.2
    for s in (1, 2):
        assert holding(w.peers[s]) and stopped_first(w.peers[s]), s


def test_operator_mission_holds_on_leader_loss_too(make_world):
    w = make_world(duration_s=60.0, operator=True)
    wait_phase(w, Phase.READY, 20.0)
    w.request(Takeoff)
    wait_phase(w, Phase.AIRBORNE, 40.0)
    assert w.request(StartFormation).ok
    wait_phase(w, Phase.FLY, 30.0)
    del w.net.peers[("veh", 1)]
    wait_phase(w, Phase.FAILED, 10.0)
    r = w.mission.result
    assert r is not None and r.failure.kind is FailureKind.POSITION_STALE and r.failure.sysid == 1
    w.run(w.net.now_s + 1.0)
    assert holding(w.peers[2]) and holding(w.peers[3])


def test_leader_position_stream_stopping_holds_the_followers(make_world):
    # HEARTBEATs go on, GLOBAL_POSITION_INT stops (and re-requests do not bring it back).
    w = flying(make_world, ARDUPILOT)
    stopped_at = w.net.now_s
    w.peers[1].silenced.add(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    w.run(w.net.now_s + 5.0)
    r = w.mission.result
    assert r is not None and not r.ok
    f = r.failure
    assert f.kind is FailureKind.POSITION_STALE and f.sysid == 1 and f.data.leader
    assert f.data.heartbeat_age_s <= 1.5  # its HEARTBEATs still come
    failed_at = w.failed_at()
    assert 1.0 <= failed_at - stopped_at <= 1.0 + 0.2
    for s in (2, 3):
        assert holding(w.peers[s]) and stopped_first(w.peers[s]), s


def test_a_short_position_gap_is_ridden_out(make_world):
    w = flying(make_world, ARDUPILOT)
    w.peers[2].silenced.add(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    w.run(w.net.now_s + 0.5)
    w.peers[2].silenced.discard(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    w.run(w.net.now_s + 3.0)
    assert w.mission.phase is Phase.FLY and w.mission.result is None


def test_heartbeat_timeout_outside_the_formation(make_world):
    # Hovering before the formation (operator mode): the HEARTBEAT timeout is what trips.
    w = make_world(duration_s=60.0, operator=True)
    wait_phase(w, Phase.READY, 20.0)
    w.request(Takeoff)
    wait_phase(w, Phase.AIRBORNE, 40.0)
    lost_at = w.net.now_s
    del w.net.peers[("veh", 1)]
    wait_phase(w, Phase.FAILED, 10.0)
    f = w.mission.result.failure
    assert f.kind is FailureKind.LINK_LOST and f.sysid == 1 and f.data.leader and f.uncommanded == (1,)
    assert f.data.silent_s == 3.5 and not f.data.position_too  # the HEARTBEAT timeout
    failed_at = w.failed_at()
    assert 3.5 - 1.0 <= failed_at - lost_at <= 3.5 + 0.1  # the timeout after the last (1 Hz) HEARTBEAT


def test_silent_vehicle_reported_lost_when_the_stale_limit_is_longer_than_two_heartbeats(make_world):
    # At --speedup the runner scales position_stale_s (here 2.2 s, still inside the 3.5 s
    # HEARTBEAT timeout): by then two 1 Hz HEARTBEATs are missing too, so the vehicle is lost.
    w = make_world(duration_s=60.0, peer_cls=ARDUPILOT, position_stale_s=2.2)
    w.run(90.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 2.0)
    lost_at = w.net.now_s
    del w.net.peers[("veh", 1)]
    w.run(w.net.now_s + 6.0)
    r = w.mission.result
    f = r.failure if r is not None else None
    assert f is not None and f.kind is FailureKind.LINK_LOST and f.sysid == 1 and f.data.leader
    assert f.data.position_too and 2.2 <= f.data.silent_s <= 2.4
    failed_at = w.failed_at()
    assert 2.2 <= failed_at - lost_at <= 2.2 + 0.2
    for s in (2, 3):
        assert holding(w.peers[s]) and stopped_first(w.peers[s]), s


def test_a_follower_force_disarmed_in_the_formation_holds_the_fleet_at_once(make_world):
    # The attack: a forged force-disarm; ArduCopter stays in GUIDED, so the mode says nothing.
    w = flying(make_world, ARDUPILOT)
    victim = w.peers[3]
    victim.armed = False  # motors off at altitude (it keeps its mode)
    disarmed_at = w.net.now_s
    w.run(w.net.now_s + 3.0)
    r = w.mission.result
    assert r is not None and not r.ok and r.failure.kind is FailureKind.FELL_OUT and r.failure.sysid == 3
    assert r.failure.data.what is FellOut.DISARMED and not r.failure.data.in_takeoff
    assert r.failure.data.role == "follower" and r.failure.uncommanded == (3,)
    assert w.failed_at() - disarmed_at <= 1.2  # the next HEARTBEAT (1 Hz) shows it
    for s in (1, 2):
        assert holding(w.peers[s]) and stopped_first(w.peers[s]), s


def test_with_successors_a_lost_leader_is_replaced_and_the_formation_reforms_around_the_next(make_world):
    w = make_world(duration_s=60.0, peer_cls=ARDUPILOT, successors=(2, 3))
    w.run(90.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 3.0)
    lost_at = w.net.now_s
    del w.net.peers[("veh", 1)]  # the leader goes silent (killed)
    w.run(w.net.now_s + 12.0)
    assert w.mission.result is None and w.mission.phase is Phase.FLY, w.log()[-6:]
    changed = next(n for n in w.notices if n.kind is NoticeKind.LEADER_CHANGED)
    assert (changed.data["old"], changed.data["new"], changed.data["followers"]) == (1, 2, [3])
    assert w.mission.roster.leader == 2 and w.mission.roster.followers == (3,)
    changed_at = next(e.t_s for e in w.core.events if e.notice is changed)
    assert changed_at - lost_at <= 1.2  # noticed by the position check
    # Within 10 s of the loss follower 3 sits in its new slot behind vehicle 2.
    err = w.mission.record.latest_error_m((3,))[3]
    assert err < 0.5, err
    w.run(w.net.now_s + 120.0)
    r = w.mission.result
    assert r is not None and r.ok and w.mission.phase is Phase.DONE  # flown to the end, landed (but 1)
    assert w.peers[2].landed and w.peers[3].landed


def test_a_lost_follower_can_leave_its_slot_empty(make_world):
    w = make_world(duration_s=30.0, peer_cls=ARDUPILOT, drop_lost_followers=True)
    w.run(90.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 3.0)
    del w.net.peers[("veh", 3)]
    w.run(w.net.now_s + 5.0)
    assert w.mission.phase is Phase.FLY and w.mission.roster.followers == (2,)
    dropped = next(n for n in w.notices if n.kind is NoticeKind.FOLLOWER_DROPPED)
    assert dropped.sysid == 3 and dropped.data["followers"] == [2]
    assert w.mission.roster.offsets[2] == w.cfg.offsets[2]  # the others keep their slots


def test_a_returned_follower_is_readmitted_on_operator_command_and_flies_to_its_slot(make_world):
    w = make_world(duration_s=60.0, peer_cls=ARDUPILOT, drop_lost_followers=True)
    w.run(90.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 3.0)
    gone = w.net.peers.pop(("veh", 3))  # silent: dropped, its slot left empty
    w.run(w.net.now_s + 5.0)
    assert w.mission.roster.followers == (2,)
    refused = w.request(lambda rid: ev.Readmit(3, request_id=rid))
    assert refused is not None and not refused.ok and refused.kind is ReplyKind.LINK_LOST, refused
    in_it = w.request(lambda rid: ev.Readmit(2, request_id=rid))
    assert in_it is not None and not in_it.ok and in_it.kind is ReplyKind.IN_FORMATION, in_it
    w.net.peers[("veh", 3)] = gone  # it comes back (link restored)
    w.run(w.net.now_s + 3.0)
    assert w.mission.roster.followers == (2,)  # never re-admitted by itself
    reply = w.request(lambda rid: ev.Readmit(3, request_id=rid))
    assert reply is not None and reply.ok and reply.kind is ReplyKind.READMITTED and reply.data["sysid"] == 3
    assert w.mission.roster.followers == (2, 3) and w.mission.roster.offsets[3] == w.cfg.offsets[3]
    assert any(n.kind is NoticeKind.FOLLOWER_READMITTED and n.sysid == 3 for n in w.notices)
    w.run(w.net.now_s + 15.0)
    assert w.mission.result is None and w.mission.phase is Phase.FLY, w.log()[-5:]
    assert w.mission.record.latest_error_m((3,))[3] < 0.3
    w.run(w.net.now_s + 120.0)
    r = w.mission.result
    assert r is not None and r.ok and w.mission.phase is Phase.DONE, w.log()[-5:]
    assert all(w.peers[s].landed for s in (1, 2, 3))


def test_a_vehicle_that_lands_during_the_take_off_fails_it_at_once_with_what_it_said(make_world):
    # 20 % loss on a loaded machine: a vehicle's GCS failsafe (FS_GCS_ENABLE=5) lands it while it
    # climbs. The take-off must not wait 60 s for it: the reason now, with its STATUSTEXT.
    w = make_world(duration_s=10.0, peer_cls=ARDUPILOT)
    w.run(30.0, stop_at=Phase.TAKEOFF)
    peer = w.peers[2]
    w.run(w.net.now_s + 1.5)  # it is climbing
    assert not peer.landed
    peer.custom_mode = mavlink2.COPTER_MODE_LAND  # its failsafe: LAND, right where it is
    peer.taking_off = False
    peer.announcements.append((mavlink2.MAV_SEVERITY_CRITICAL, "GCS Failsafe"))
    t = w.net.now_s
    w.run(t + 5.0)
    r = w.mission.result
    assert r is not None and not r.ok and r.failure.kind is FailureKind.FELL_OUT, w.log()[-4:]
    f = r.failure
    assert f.sysid == 2 and f.data.what is FellOut.LANDING and f.data.in_takeoff, f
    assert f.data.said == "GCS Failsafe"  # what the vehicle said, quoted in the reason
    assert w.failed_at() - t < 2.0
