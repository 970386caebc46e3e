"""``formation.mission.text``: the one place that words the mission's typed notices, failures and
replies. Every kind is rendered from typed data here (the other tests assert kinds, not strings)."""

from __future__ import annotations

import pytest

from formation.mission import actions as act
from formation.mission import failures as fd
from formation.mission.context import MissionResult
from formation.mission.effects import (
    Failure,
    FailureKind,
    FellOut,
    HoldCause,
    InterruptCause,
    LandCause,
    Notice,
    NoticeKind,
    PhaseRefusal,
    Reply,
    ReplyKind,
)
from formation.mission.observation import NotReady
from formation.mission.phases import Phase
from formation.mission.text import (
    FAILURE_TEXT,
    NOTICE_TEXT,
    REPLY_TEXT,
    describe,
    failure_text,
    reply_text,
    result_text,
)

REFUSAL = Failure(FailureKind.COMMAND_FAILED, 3, fd.CommandFailed("MAV_CMD_NAV_TAKEOFF", "MAV_RESULT_FAILED",
                                                                   "takeoff", 4, None))
SAID = Failure(FailureKind.COMMAND_FAILED, 1, fd.CommandFailed("MAV_CMD_COMPONENT_ARM_DISARM",
                                                               "MAV_RESULT_TEMPORARILY_REJECTED", "arm", 1,
                                                               "Arm auth: No response"))


def fell(what: FellOut, *, in_takeoff: bool = False, said: str | None = None) -> fd.FellOutOf:
    return fd.FellOutOf("follower", what, 4.25, in_takeoff, said, leader=False)


FAILURES = [
    (Failure(FailureKind.NOT_HEARD, None, fd.NotHeard((2, 3), 30.0)), "vehicles [2, 3] not heard within 30 s"),
    (Failure(FailureKind.UNSUPPORTED_AUTOPILOT, 2, fd.UnsupportedAutopilot("unknown autopilot 8")),
     "vehicle 2: unknown autopilot 8"),
    (Failure(FailureKind.PREFLIGHT_TIMEOUT, None, fd.PreflightTimeout({2: (NotReady.PREARM_FAILING,)}, 5.0)),
     "preflight not passed within 5 s: vehicle 2: pre-arm checks failing"),
    (Failure(FailureKind.ARM_TIMEOUT, None, fd.ArmTimeout(60.0, (SAID,))),
     "arming did not complete within 60 s; vehicle 1 refused to arm: Arm auth: No response "
     "(MAV_CMD_COMPONENT_ARM_DISARM: MAV_RESULT_TEMPORARILY_REJECTED)"),
    (Failure(FailureKind.TAKEOFF_TIMEOUT, None, fd.TakeoffTimeout((3,), (REFUSAL,), 10.0)),
     "takeoff not complete within 10 s: vehicles [3]; vehicle 3: MAV_CMD_NAV_TAKEOFF failed: MAV_RESULT_FAILED"),
    (Failure(FailureKind.FORM_UP_TIMEOUT, 2, fd.FormUpTimeout(0.5, 30.0)),
     "form-up not reached within 30 s (vehicle 2 |e|=0.50 m)"),
    (Failure(FailureKind.LAND_TIMEOUT, None, fd.LandTimeout((1,), None)), "landing not complete: vehicles [1]"),
    (REFUSAL, "vehicle 3: MAV_CMD_NAV_TAKEOFF failed: MAV_RESULT_FAILED"),
    (Failure(FailureKind.LINK_LOST, 1, fd.LinkLost(True, 3.5, False)),
     "leader 1 lost (nothing heard for 3.5 s); every follower holds"),
    (Failure(FailureKind.LINK_LOST, 3, fd.LinkLost(False, 2.2, True)),
     "vehicle 3: link lost (no HEARTBEAT or position for 2.2 s); follower 3 cannot be commanded, "
     "the whole fleet holds"),
    (Failure(FailureKind.POSITION_STALE, 2, fd.PositionStale("follower", 1.05, 0.4, False)),
     "follower 2 position telemetry stale (no GLOBAL_POSITION_INT for 1.1 s, last HEARTBEAT 0.4 s ago); "
     "the fleet holds"),
    (Failure(FailureKind.LEFT_MODE, 3, fd.LeftMode("follower", "OFFBOARD", "AUTO.RTL", "Failsafe activated", False)),
     'follower 3 left OFFBOARD (now AUTO.RTL); the fleet holds; vehicle 3 said "Failsafe activated"'),
    (Failure(FailureKind.TOO_CLOSE, 1, fd.TooClose(3, 1.0, 0.9, 1.5)),
     "vehicles 1 and 3 1.00 m apart (0.90 m in 0.5 s; min_separation_m 1.5): the fleet holds"),
    (Failure(FailureKind.FELL_OUT, 3, fell(FellOut.DISARMED)), "follower 3 disarmed in the formation; the fleet holds"),
    (Failure(FailureKind.FELL_OUT, 2, fell(FellOut.FALLING)),
     "follower 2 falling (4.2 m/s down) in the formation; the fleet holds"),
    (Failure(FailureKind.FELL_OUT, 2, fell(FellOut.LANDING, in_takeoff=True, said="GCS Failsafe")),
     'follower 2 landing in the take-off; the fleet holds; vehicle 2 said "GCS Failsafe"'),
    (Failure(FailureKind.VEHICLE_EXITED, 2, fd.VehicleExited(-9)), "vehicle_sim 2 exited with status -9"),
    (Failure(FailureKind.OPERATOR_LAND, None, fd.OperatorLand(True, LandCause.OPERATOR)),
     "RTL requested by the operator before the formation flight ended"),
    (Failure(FailureKind.INTERRUPTED, None, fd.Interrupted(InterruptCause.SIGNAL, "SIGTERM")), "interrupted (SIGTERM)"),
    (Failure(FailureKind.HOLD_TIMEOUT, None, fd.HoldTimeout(5.0)), "held 5 s with no command: landed"),
    (Failure(FailureKind.QUIT, None, fd.Quit(InterruptCause.QUIT, None, Phase.FLY, leave=True, airborne=(1, 2))),
     "operator quit in phase fly (2 vehicles left in the air)"),
    (Failure(FailureKind.QUIT, None, fd.Quit(InterruptCause.SIGNAL, "SIGINT", Phase.READY, landed_first=True)),
     "interrupted (SIGINT) in phase ready: the fleet landed first"),
    (Failure(FailureKind.FRAME_DISAGREES, 3, fd.FrameDisagrees(True, -6.0, 3.0)),
     "vehicle 3 not taken off: on the ground its altitude reads 6.00 m below the leader's (limit 3 m, [fleet] "
     "max_altitude_disagreement_m): it would fly that much off the formation's height; check its GPS/baro, or that "
     "it stands level with the leader"),
    (Failure(FailureKind.FRAME_DISAGREES, 2, fd.FrameDisagrees(False, 4.5, 3.0)),
     "vehicle 2 not taken off: it reads 4.50 m from its configured home relative to the leader (limit 3 m, [fleet] "
     "max_home_disagreement_m): place it at its home_ne_m, or set [fleet] align_frames = false if the homes are not "
     "where the vehicles stand"),
]


def test_a_failure_carries_the_data_of_its_kind():
    with pytest.raises(TypeError):
        Failure(FailureKind.LINK_LOST, 1, fd.HoldTimeout(5.0))


@pytest.mark.parametrize(("failure", "text"), FAILURES, ids=lambda v: getattr(getattr(v, "kind", None), "value", ""))
def test_every_failure_kind_is_worded_from_its_data(failure, text):
    assert failure_text(failure) == text


def test_every_kind_has_its_words():
    assert set(FAILURE_TEXT) == set(FailureKind) and set(NOTICE_TEXT) == set(NoticeKind)
    assert set(REPLY_TEXT) == set(ReplyKind)
    assert {f.kind for f, _ in FAILURES} == set(FailureKind)


NOTICES = [
    (Notice(NoticeKind.HOLD, data={"cause": HoldCause.TAKEN_OVER, "sysids": (2,), "action": act.LAND,
                                   "timeout_s": None}),
     "hold: vehicle 2 taken over by the operator (land)"),
    (Notice(NoticeKind.HOLD, data={"cause": HoldCause.OPERATOR, "timeout_s": 60.0}),
     "hold: requested by the operator; landing in 60 s unless told (start_formation resumes, land lands)"),
    (Notice(NoticeKind.LANDING, data={"rtl": False, "cause": LandCause.HOLD_TIMEOUT, "timeout_s": 60.0}),
     "land after 60 s held with no command"),
    (Notice(NoticeKind.INTERRUPTED, data={"cause": InterruptCause.UI_STOPPED, "signal": None}),
     "the TUI stopped: landing the fleet"),
    (Notice(NoticeKind.REACQUIRED, data={"airborne": [1, 2], "then": Phase.AIRBORNE}),
     "found vehicles 1, 2 already flying: taken over as they are (start formation, hold or land)"),
    (Notice(NoticeKind.FRAMES_ALIGNED, data={"corrections": {2: (1.0, -0.25, -2.0)}, "window_s": 1.0, "samples": 20}),
     "frames aligned to the leader's (20 samples over 1 s on the ground): vehicle 2 read 1.00 m north, 0.25 m west, "
     "2.00 m above where it stands, corrected"),
    (Notice(NoticeKind.FRAMES_ALIGNED, data={"corrections": {}, "window_s": 1.0, "samples": 20}),
     "frames aligned to the leader's (20 samples over 1 s on the ground): every vehicle agrees with its home within "
     "0.1 m, nothing corrected"),
    (Notice(NoticeKind.FRAMES_NOT_ALIGNED, data={"why": "off", "measured": {2: (0.0, 0.0, 2.0), 3: (0.0, 0.0, 0.0)}}),
     "frames not aligned ([fleet] align_frames = false): each vehicle flies on its own GPS datum; measured on the "
     "ground: vehicle 2 reads 0.00 m north, 0.00 m east, 2.00 m below its home"),
    (Notice(NoticeKind.FRAMES_NOT_ALIGNED, data={"why": "airborne"}),
     "frames not aligned: the fleet was found flying (each vehicle flies on its own GPS datum)"),
    (Notice(NoticeKind.FRAMES_NOT_ALIGNED, data={"why": "leader_airborne"}),
     "frames not aligned: the external leader was already flying (each vehicle flies on its own GPS datum; start "
     "the gcs before the leader takes off to align them)"),
    (Notice(NoticeKind.LANDING, data={"rtl": False, "cause": LandCause.LEADER_LANDED}),
     "the external leader is down: the followers land"),
    (Notice(NoticeKind.STICK, data={"taken": True}), "virtual stick: the leader flown by hand, the trajectory paused"),
    (Notice(NoticeKind.STICK, data={"taken": False}),
     "virtual stick let go: the trajectory resumes from where the leader is"),
    (Notice(NoticeKind.FINISHED, data={"ok": True, "landed": 3}), "OK: formation flown, 3 vehicles landed"),
    (Notice(NoticeKind.FINISHED, data={"ok": False, "landed": 0},
            failure=Failure(FailureKind.HOLD_TIMEOUT, None, fd.HoldTimeout(5.0))),
     "stopped: held 5 s with no command: landed"),
]


@pytest.mark.parametrize(("notice", "text"), NOTICES, ids=lambda v: getattr(getattr(v, "kind", None), "value", ""))
def test_notices_whose_data_is_typed_are_worded(notice, text):
    assert describe(notice) == text


REPLIES = [
    (ReplyKind.DONE, {"request": "takeoff", "n": 3, "alt_m": [4.0, 5.0]},
     "taking off 3 vehicles to 4/5 m: NAV_TAKEOFF accepted by every vehicle"),
    (ReplyKind.DONE, {"request": "vehicle_commands", "sysids": (2,), "action": act.ARM}, "arm accepted by vehicle 2"),
    (ReplyKind.STARTED, {"request": "land"}, "land (in progress)"),
    (ReplyKind.ALREADY, {"request": "rtl", "phase": Phase.LAND}, "returning already"),
    (ReplyKind.FORMATION_STARTED, {"resumed": True, "followers": 2, "leader": 1},
     "formation resumed: 2 followers forming up on leader 1"),
    (ReplyKind.OFFSETS_SET, {}, "offsets set"),
    (ReplyKind.READMITTED, {"sysid": 3, "slot": (-4.0, -4.0)}, "vehicle 3 re-admitted: flying to its slot (-4, -4) m"),
    (ReplyKind.NUDGED, {"sysid": 1}, "leader 1 flown by the virtual stick"),
    (ReplyKind.LEADER_EXTERNAL, {"request": "nudge", "sysid": 1},
     'nudge: leader 1 flies itself (kind "external"): its own pilot or mission flies it'),
    (ReplyKind.AUTOMATIC, {"request": "arm"}, "arm: the mission runs automatically (headless); start gcs with the "
                                              "TUI for an operator-driven mission"),
    (ReplyKind.NOT_READY, {"request": "takeoff", "missing": [], "problems": {2: (NotReady.NO_GPS_FIX,)}},
     "takeoff: not ready (vehicle 2: no GPS 3D fix)"),
    (ReplyKind.FAILED_AIRBORNE, {"request": "arm"}, "arm: the mission failed with vehicles in the air; land or RTL "
                                                    "first"),
    (ReplyKind.WRONG_PHASE, {"request": "rtl", "phase": Phase.READY, "why": PhaseRefusal.NOTHING_TO_LAND},
     "RTL: nothing to land (phase ready)"),
    (ReplyKind.VEHICLES_DOWN, {"request": "start_formation", "sysids": [3]},
     "start_formation: vehicles [3] are not flying"),
    (ReplyKind.NO_OFFSETS, {"missing": [3]}, "set_shape: no offset for followers [3]"),
    (ReplyKind.BAD_SLOTS, {"request": "readmit", "sysid": 3, "problem": "slots 1 and 2 are 0.50 m apart"},
     "readmit: vehicle 3: slots 1 and 2 are 0.50 m apart"),
    (ReplyKind.IN_FORMATION, {"sysid": 2}, "readmit: vehicle 2 is in the formation"),
    (ReplyKind.NEVER_FLEW, {"sysid": 9}, "readmit: vehicle 9 never flew in this formation"),
    (ReplyKind.NOT_IN_FLEET, {"sysid": 9, "fleet": (1, 2, 3)}, "vehicle 9 is not in this fleet (vehicles 1, 2, 3)"),
    (ReplyKind.NOT_HEARD, {"sysid": 2}, "vehicle 2: not heard yet (no HEARTBEAT)"),
    (ReplyKind.NO_AUTOPILOT, {"sysid": 2, "error": "unknown autopilot 8"}, "vehicle 2: unknown autopilot 8"),
    (ReplyKind.LINK_LOST, {"sysid": 2}, "vehicle 2: link lost (no HEARTBEAT)"),
    (ReplyKind.NOT_FLYING, {"sysid": 3}, "readmit: vehicle 3 is not flying (take it off first: takeoff for vehicle 3)"),
    (ReplyKind.COMMAND_FAILED, {"failures": [REFUSAL]}, "vehicle 3: MAV_CMD_NAV_TAKEOFF failed: MAV_RESULT_FAILED"),
    (ReplyKind.MISSION_FAILED, {"failure": None}, "the mission failed"),
]


@pytest.mark.parametrize(("kind", "data", "text"), REPLIES, ids=lambda v: getattr(v, "value", ""))
def test_every_reply_kind_is_worded_from_its_data(kind, data, text):
    assert reply_text(Reply(1, True, kind, data)) == text


def test_every_reply_kind_is_covered_here():
    assert {k for k, _, _ in REPLIES} == set(ReplyKind)


def test_a_result_is_its_failure_or_how_many_landed():
    assert result_text(MissionResult(True, landed=5)) == "formation flown, 5 vehicles landed"
    assert result_text(MissionResult(False, REFUSAL)) == failure_text(REFUSAL)
