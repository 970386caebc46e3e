"""The station core (``gcs.core.station.StationCore``): what one input returns, and in which order."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import Arm, FailureKind, Phase
from gcs.mavlink.commands import CommandError
from tests.gcs.mission_world import CONTROL_DT_S

SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"


def kinds(out) -> list[str]:
    """The message types of a core's output, in its order."""
    parser = mavlink2.MAVLink(None)
    return [m.get_type() for _, data in out for m in parser.parse_buffer(data) or []]


def test_a_failure_stops_the_followers_with_setpoints_before_it_commands_them_to_hold(make_world):
    w = make_world(duration_s=60.0)
    w.run(90.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 2.0)
    assert w.mission.phase is Phase.FLY
    del w.net.peers[("veh", 1)]  # the leader goes silent: the followers are stopped and held
    out = []
    while w.mission.phase is Phase.FLY and w.net.now_s < 100.0:
        w.net.run(w.net.now_s + CONTROL_DT_S, dt_s=CONTROL_DT_S / 2)
        out = w.core.tick(w.net.now_s)
        w.net.deliver(out)
    assert w.mission.result is not None and w.mission.result.failure.kind is FailureKind.POSITION_STALE
    got = kinds(out)
    setpoints = [i for i, k in enumerate(got) if k == SETPOINT]
    commands = [i for i, k in enumerate(got) if k == "COMMAND_LONG"]
    assert len(setpoints) >= 2 and len(commands) == len(setpoints), got  # each stopped, then its hold mode
    assert max(setpoints) < min(commands), got


def test_a_request_returns_what_it_commands_at_once(make_world):
    w = make_world(operator=True, duration_s=8.0)
    w.run(20.0, stop_at=Phase.READY)
    assert w.mission.phase is Phase.READY
    out = w.core.request(lambda rid: Arm(request_id=rid), w.net.now_s)
    assert kinds(out).count("COMMAND_LONG") >= 3, kinds(out)  # one arm (or mode) command per vehicle
    assert w.core.flush() == []  # nothing was kept back


def test_a_command_error_carries_its_parts_and_says_them_once():
    refused = CommandError(5, mavlink2.MAV_CMD_NAV_TAKEOFF, mavlink2.MAV_RESULT_FAILED, 1)
    assert refused.detail == "MAV_RESULT_FAILED" and not refused.timed_out
    unanswered = CommandError(5, mavlink2.MAV_CMD_NAV_TAKEOFF, None, 3)
    assert unanswered.detail == "no COMMAND_ACK after 3 attempt(s)" and unanswered.timed_out
    lost = CommandError(5, mavlink2.MAV_CMD_NAV_TAKEOFF, None, 1, "link lost (no HEARTBEAT)")
    assert lost.reason == "link lost (no HEARTBEAT)" and lost.detail == lost.reason
    assert str(lost) == "vehicle 5: MAV_CMD_NAV_TAKEOFF failed: link lost (no HEARTBEAT)"
