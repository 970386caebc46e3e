"""What the mission asks for: typed effects out of ``Mission.handle``.

- ``Setpoint``: a velocity + yaw-rate setpoint for one vehicle, to send now;
- ``Command``: an autopilot-neutral command (``actions.Action``) for one vehicle; its answer
  comes back as ``events.CommandResult`` with the same ``cmd_id``;
- ``Notice``: a typed mission event (kind, severity, vehicle, data) for logs, the bus and the
  TUI; ``text.describe`` renders it;
- ``Reply``: the answer to an operator request: a ``ReplyKind`` with its data (``text.reply_text``
  renders it);
- ``LockFrame``: freeze the formation frame (the leader's home) before anything flies in it.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from formation.mission.actions import Action
from formation.mission.failures import Failure, FailureKind, FellOut, InterruptCause, LandCause


class SetpointFrame(enum.Enum):
    NED = "ned"  # (north, east, down) m/s
    BODY = "body"  # (forward, right, down) m/s: the follower law's frame; ``yaw_rad`` rotates it


class Setpoint(NamedTuple):
    """One velocity setpoint (a named tuple: one per vehicle per tick on the control path).

    ``acc_ned_m_s2``: the law's acceleration feed-forward, NED m/s² (the time derivative of the
    velocity command, ``formation.feedforward``); ``pos_ned_m``: the reference point, formation-frame
    NED m (where the vehicle should be: the leader's trajectory point, a follower's slot). None: none
    (a stop; ``reference_setpoints`` off). An autopilot adapter sends them where the autopilot's own
    position loop takes them (PX4) and leaves them out where it does not (ArduPilot). Whatever changes
    a setpoint's velocity between the law and the wire (a safety filter) must drop both
    (``_replace(acc_ned_m_s2=None, pos_ned_m=None)``: velocity only) or move them with it: PX4 flies
    toward the reference point.
    """

    sysid: int
    frame: SetpointFrame
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    yaw_rate_rad_s: float
    yaw_rad: float = 0.0  # the vehicle's measured yaw (BODY → NED rotation)
    acc_ned_m_s2: tuple[float, float, float] | None = None
    pos_ned_m: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Command:
    cmd_id: int
    sysid: int
    action: Action


class Severity(enum.IntEnum):
    """MAV_SEVERITY numbers."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class NoticeKind(enum.Enum):
    PHASE = "phase"  # data: phase
    ALL_HEARD = "all_heard"  # n
    PREFLIGHT_PASSED = "preflight_passed"
    ALL_ARMED = "all_armed"  # n
    VEHICLE_UP = "vehicle_up"  # sysid, alt_m
    ALL_UP = "all_up"
    FLIGHT_COMPLETE = "flight_complete"  # duration_s
    ALL_DOWN = "all_down"  # n
    DISARMED_ON_GROUND = "disarmed_on_ground"  # sysids
    LINK_LOST_WAITING = "link_lost_waiting"  # sysid
    HOLD = "hold"  # cause (HoldCause), sysids, action (TAKEN_OVER), timeout_s (None: holds until told)
    LANDING = "landing"  # rtl, cause (LandCause), timeout_s (HOLD_TIMEOUT)
    INTERRUPTED = "interrupted"  # cause (InterruptCause), signal
    OFFSETS = "offsets"  # offsets: {sysid: (dx, dy)}
    # cause (AssignCause), slots {sysid: (dx, dy, dalt)}, moved (sysids not in the slot they were
    # given), cost_m2 / given_cost_m2 (total squared distance to the slots, this / as given): optimal
    SLOTS_ASSIGNED = "slots_assigned"
    SHAPE_CHANGED = "shape_changed"  # index, of, at_s, shape (kind): the plan's scheduled change, due now
    REACQUIRED = "reacquired"  # airborne, then (Phase): vehicles found already flying (taken over as they are)
    LEADER_CHANGED = "leader_changed"  # old, new, failure, followers: a failover
    FOLLOWER_DROPPED = "follower_dropped"  # sysid, failure, followers: its slot is left empty
    STICK = "stick"  # taken (bool): the virtual stick took the leader (the trajectory paused) / let it go
    FOLLOWER_READMITTED = "follower_readmitted"  # sysid, slot (dx, dy), followers: back in, flying to its slot
    WAITING = "waiting"  # problems: {sysid: (NotReady, ...)}: what preflight still waits for
    REFUSED = "refused"  # sysid, refusal (a COMMAND_FAILED failure), retry_in_s: a start-up refusal, retried
    FRAMES_ALIGNED = "frames_aligned"  # corrections {sysid: (n, e, d)}, measured (same), window_s, samples
    FRAMES_NOT_ALIGNED = "frames_not_aligned"  # why ("off", "airborne"), measured {sysid: (n, e, d)} (off)
    STAGED = "staged"  # what ("takeoff", "land", "rtl"), layers {sysid: layer}, layer_m, waiting [sysids]
    FAILED = "failed"  # failure
    FINISHED = "finished"  # ok, reason
    # The station's, not the mission's (gcs.core.realtime): vehicles' clocks run behind the requested
    # speedup. sysids, n (vehicles with an estimate), slowest, fastest_behind (RTF), speedup, spawned, for_s
    BEHIND_REAL_TIME = "behind_real_time"


class HoldCause(enum.Enum):
    """Why the fleet holds (``NoticeKind.HOLD``'s ``cause``)."""

    OPERATOR = "operator"  # a hold request
    TAKEN_OVER = "taken_over"  # the operator commands vehicles directly (data: sysids, action)
    FLIGHT_COMPLETE = "flight_complete"  # the operator's mission after the formation flight
    REACQUIRED = "reacquired"  # vehicles found flying when the ground station started


class AssignCause(enum.Enum):
    """Why the followers were assigned slots (``NoticeKind.SLOTS_ASSIGNED``'s ``cause``)."""

    FORM_UP = "form_up"  # a new formation
    SHAPE_CHANGE = "shape_change"  # the plan's schedule
    OPERATOR = "operator"  # set_shape
    FAILOVER = "failover"  # a new leader, the slots recomputed
    READMIT = "readmit"  # a vehicle back in


@dataclass(frozen=True)
class Notice:
    kind: NoticeKind
    severity: Severity = Severity.INFO
    sysid: int | None = None
    data: Mapping[str, Any] = field(default_factory=dict)
    failure: Failure | None = None


@dataclass(frozen=True)
class TimedNotice:
    """A notice with the mission time it was emitted at (the shells' log of the mission)."""

    t_s: float
    notice: Notice


class ReplyKind(enum.Enum):
    """What an operator request was answered (``Reply.data`` per kind in the comments)."""

    # accepted
    DONE = "done"  # request (the verb), n: what it started has completed (for n vehicles)
    STARTED = "started"  # request: accepted, still going (the bus's answer when the wait runs out)
    ALREADY = "already"  # request, phase: already so (arming, armed, landing, returning)
    FORMATION_STARTED = "formation_started"  # resumed, followers, leader
    OFFSETS_SET = "offsets_set"
    READMITTED = "readmitted"  # sysid, slot (dx, dy)
    NUDGED = "nudged"  # sysid: the virtual stick flies the leader
    # refused
    AUTOMATIC = "automatic"  # request: the automatic mission does not take it
    NOT_READY = "not_ready"  # request, missing (not heard) or problems {sysid: (NotReady, ...)}
    FAILED_AIRBORNE = "failed_airborne"  # request: the mission failed with vehicles in the air
    WRONG_PHASE = "wrong_phase"  # request, phase, why (PhaseRefusal)
    VEHICLES_DOWN = "vehicles_down"  # request, sysids: not flying
    NO_OFFSETS = "no_offsets"  # missing (followers without an offset)
    BAD_SLOTS = "bad_slots"  # request, problem (scenario.slot_problem), sysid (readmit)
    IN_FORMATION = "in_formation"  # sysid
    NEVER_FLEW = "never_flew"  # sysid
    NOT_IN_FLEET = "not_in_fleet"  # sysid, fleet
    NOT_HEARD = "not_heard"  # sysid
    NO_AUTOPILOT = "no_autopilot"  # sysid, error
    LINK_LOST = "link_lost"  # sysid
    NOT_FLYING = "not_flying"  # sysid: take it off first
    COMMAND_FAILED = "command_failed"  # failures (COMMAND_FAILED failures)
    MISSION_FAILED = "mission_failed"  # failure (None: failed)
    LEADER_EXTERNAL = "leader_external"  # request, sysid: the leader flies itself (kind "external")


class PhaseRefusal(enum.Enum):
    """Why a request does not fit the phase (``ReplyKind.WRONG_PHASE``'s ``why``)."""

    NOT_ON_GROUND = "not_on_ground"  # arm / takeoff
    FLYING_FORMATION = "flying_formation"  # start_formation: already flying it
    NOT_AIRBORNE = "not_airborne"  # start_formation: take off first
    OVER = "over"  # hold: the mission is over
    NOTHING_FLYING = "nothing_flying"  # hold
    NOTHING_TO_LAND = "nothing_to_land"  # land / RTL
    NOT_IN_FORMATION = "not_in_formation"  # readmit: the formation is not flying


@dataclass(frozen=True)
class Reply:
    """The one answer to a request with a non-zero id: typed; ``text.reply_text`` renders it."""

    request_id: int
    ok: bool
    kind: ReplyKind
    data: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class LockFrame:
    pass


Effect = Setpoint | Command | Notice | Reply | LockFrame

__all__ = ["Command", "Effect", "Failure", "FailureKind", "FellOut", "HoldCause", "InterruptCause", "LandCause",
           "LockFrame", "Notice", "NoticeKind", "PhaseRefusal", "Reply", "ReplyKind", "Setpoint", "SetpointFrame",
           "Severity", "TimedNotice"]
