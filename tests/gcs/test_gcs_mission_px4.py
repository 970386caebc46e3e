"""The automatic mission flying PX4-like vehicles (all PX4, and mixed with ArduPilot) on a fake clock."""

from __future__ import annotations

import itertools

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import FailureKind, Phase
from tests.gcs.px4_peer import (
    MAIN_AUTO,
    MAIN_OFFBOARD,
    SUB_LAND,
    SUB_LOITER,
    SUB_RTL,
    SUB_TAKEOFF,
    KinematicPX4,
    px4_custom_mode,
)
from tests.support.mission_peer import KinematicCopter

OFFBOARD = px4_custom_mode(MAIN_OFFBOARD)


def refusals(f):
    """The command refusals a failure carries: itself (a failed command) or those a timeout still retried."""
    return [f] if f.kind is FailureKind.COMMAND_FAILED else list(getattr(f.data, "refusals", ()))
LOITER = px4_custom_mode(MAIN_AUTO, SUB_LOITER)
TAKEOFF = px4_custom_mode(MAIN_AUTO, SUB_TAKEOFF)
LAND = px4_custom_mode(MAIN_AUTO, SUB_LAND)
ALL_PX4 = {1: KinematicPX4, 2: KinematicPX4, 3: KinematicPX4}
MIXED = {1: KinematicPX4, 2: KinematicCopter, 3: KinematicPX4}  # a PX4 leader, one ArduPilot follower


def phases_of(w) -> list[Phase]:
    return w.entered()


def assert_prestreamed_then_offboard(peer: KinematicPX4) -> None:
    """Exactly one OFFBOARD request, accepted, after ≥ 0.5 s of ≥ 2 Hz setpoints."""
    assert len(peer.offboard_requests) == 1, peer.offboard_requests
    at_s, result, count = peer.offboard_requests[0]
    assert result == mavlink2.MAV_RESULT_ACCEPTED
    before = [t for t in peer.setpoint_times_s[:count] if t <= at_s]
    assert before and at_s - before[0] >= 0.5
    gaps = [b - a for a, b in itertools.pairwise(before)]
    assert max(gaps) <= 0.5  # ≥ 2 Hz all along


@pytest.mark.parametrize("peer_cls", [ALL_PX4, MIXED], ids=["all_px4", "mixed"])
def test_mission_flies_px4_vehicles_takeoff_offboard_formation_land(make_world, peer_cls):
    w = make_world(duration_s=20.0, peer_cls=peer_cls)  # PX4 adds ~2 s: the pre-stream, then OFFBOARD
    w.run(150.0)
    r = w.mission.result
    assert r is not None and r.ok, w.log()
    assert phases_of(w) == [Phase.CONNECT, Phase.PREFLIGHT, Phase.ARM, Phase.TAKEOFF, Phase.FORM_UP, Phase.FLY,
                            Phase.LAND, Phase.DONE]
    for s, peer in w.peers.items():
        assert w.fleet[s].adapter is not None
        assert w.fleet[s].adapter.name == ("PX4" if isinstance(peer, KinematicPX4) else "ArduPilot")
        assert peer.landed  # on the ground (ON_GROUND is down; PX4 disarms a moment later)
        if isinstance(peer, KinematicPX4):
            # AUTO.TAKEOFF (to 5 m: param7 is home AMSL + 5), AUTO.LOITER at the top, OFFBOARD, AUTO.LAND.
            assert peer.mode_changes == [TAKEOFF, LOITER, OFFBOARD, LAND], [hex(m) for m in peer.mode_changes]
            assert peer.takeoff_alt_m == pytest.approx(5.0)
            assert_prestreamed_then_offboard(peer)
            assert peer.rejected_frames == []
        else:
            assert peer.setpoints_during_takeoff == 0
    metrics = w.mission.metrics()
    assert set(metrics) == {2, 3}
    for m in metrics.values():
        assert m.convergence_s is not None and m.convergence_s < 8.0
        assert m.rms_m is not None and m.rms_m < 0.05
    leader = w.peers[1]
    assert leader.n > 3.0  # the PX4 leader flew the trajectory in OFFBOARD
    assert w.peers[3].n == pytest.approx(leader.n - 4.0, abs=0.15)
    assert w.peers[3].e == pytest.approx(leader.e - 4.0, abs=0.15)


def test_no_setpoint_reaches_px4_before_everyone_is_up(make_world):
    w = make_world(peer_cls=ALL_PX4)
    w.run(60.0, stop_at=Phase.FORM_UP)
    assert all(p.setpoint_times_s == [] for p in w.peers.values())  # none during AUTO.TAKEOFF
    assert all(p.custom_mode == LOITER for p in w.peers.values())


def test_px4_refusing_offboard_is_not_taken_for_its_first_ack(make_world):
    # Vehicle 2 never gets a setpoint (a link that drops them): PX4 ACCEPTs DO_SET_MODE at once (its
    # MAVLink receiver), then the commander says TEMPORARILY_REJECTED with its text. The gcs must not
    # take the first ACK for the answer: the refusal, in the vehicle's words, ends the mission.
    w = make_world(duration_s=10.0, peer_cls=ALL_PX4)
    w.peers[2].deaf_to_setpoints = True
    w.run(150.0)
    r = w.mission.result
    assert r is not None and not r.ok, w.log()
    (refusal,) = refusals(r.failure)
    assert refusal.sysid == 2 and refusal.data.said == "Switching to Offboard is currently not available", refusal
    assert refusal.data.result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED, refusal
    results = [res for _t, res, _n in w.peers[2].offboard_requests]
    assert results and set(results) == {mavlink2.MAV_RESULT_TEMPORARILY_REJECTED}, results
    assert w.peers[2].custom_mode != px4_custom_mode(MAIN_OFFBOARD)


def test_px4_follower_falling_out_of_offboard_holds_the_fleet_and_says_why(make_world):
    w = make_world(duration_s=60.0, peer_cls=MIXED)
    w.run(90.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 2.0)
    follower = w.peers[3]
    follower.deaf_to_setpoints = True  # its setpoints are lost: COM_OF_LOSS_T → AUTO.LOITER
    w.run(w.net.now_s + 10.0)
    assert follower.left_offboard_at_s is not None
    r = w.mission.result
    assert r is not None and not r.ok
    f = r.failure
    assert f.kind is FailureKind.LEFT_MODE and f.sysid == 3
    assert (f.data.wanted, f.data.mode) == ("OFFBOARD", "AUTO.RTL")
    assert "Failsafe activated" in f.data.said  # the vehicle's own STATUSTEXT, quoted in the reason
    assert w.mission.phase is Phase.FAILED
    # The others hold: the PX4 leader in AUTO.LOITER, the ArduPilot follower in BRAKE; both got
    # a zero-velocity setpoint first.
    assert w.peers[1].custom_mode == LOITER
    assert w.peers[2].mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE
    for s in (1, 2):
        last = w.peers[s].setpoints[-1]
        assert (last.vx, last.vy, last.vz, last.yaw_rate) == (0.0, 0.0, 0.0, 0.0)
    # The follower that fell out is not commanded: its own failsafe decides (only OFFBOARD was asked):
    # PX4 without RC returns (NAV_RCL_ACT) and lands.
    set_modes = [c for c in follower.commands_seen if c.command == mavlink2.MAV_CMD_DO_SET_MODE]
    assert [int(c.param2) for c in set_modes] == [MAIN_OFFBOARD]
    assert follower.custom_mode == px4_custom_mode(MAIN_AUTO, SUB_RTL)


def test_a_px4_that_answers_arm_late_is_heard_and_quoted(make_world):
    # PX4 with arm authorization and no authorizer answers each ARM ~2 s later, after the gcs's own
    # retries (3 × 0.5 s) gave up: that late TEMPORARILY_REJECTED is the answer, and its reason is quoted
    # (against PX4 SITL the gcs used to say "no COMMAND_ACK after 3 attempt(s)").
    w = make_world(peer_cls=ALL_PX4, takeoff_timeout_s=15.0)
    for p in w.peers.values():
        p.arm_auth_timeout_s = 1.0
    w.run(60.0)
    r = w.mission.result
    assert r is not None and not r.ok, w.log()
    arm = [f for f in refusals(r.failure) if f.sysid == 1]
    assert arm and arm[0].data.action == "arm" and arm[0].data.said.startswith("Arm auth: No response"), arm
    assert arm[0].data.result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED, arm  # answered late, not "no ACK"
    assert not any(p.armed for p in w.peers.values())
