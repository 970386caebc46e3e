"""The formation mission, pure: one state machine that the ground station and the offline
simulator both drive.

- ``phases``: the phases and THE transition table; ``policy``: automatic vs operator-driven;
- ``machine``: ``Mission.handle(event, now_s) -> [Effect]``: takes the table's transitions and runs
  the tick; ``context``: what the parts share (the narrow ``Ctx``, a transition's ``Entry``, the
  formation ``Flight``); the phases' units: ``ground`` (connect, preflight, arm, take-off, the
  operator's waits), ``flying`` (form-up, fly, the control step: THE place between the law and
  the setpoints; failover), ``ending`` (hold, land, failed, done); ``requests``: the operator's
  requests and their typed replies; ``commands``: command chains and retries; ``roster``: who
  flies which slot now (apart from the configured ``plan``);
- ``events`` in, ``effects`` out; ``actions``: autopilot-neutral commands;
- ``observation``: what the mission sees of each vehicle per tick;
- ``supervision``: link, position and mode checks as pure functions returning typed failures;
- ``control``: the control tick (leader tracking + the followers' sliding-mode law);
- ``record``: the recorded flight; ``text``: English for the edges.
"""

from formation.mission.effects import (
    Command,
    Failure,
    FailureKind,
    LockFrame,
    Notice,
    NoticeKind,
    Reply,
    ReplyKind,
    Setpoint,
)
from formation.mission.events import (
    Arm,
    CommandResult,
    Hold,
    Interrupt,
    Land,
    Nudge,
    Readmit,
    SetOffsets,
    StartFormation,
    Takeoff,
    Tick,
    VehicleCommands,
    VehicleExited,
)
from formation.mission.machine import Mission, MissionResult, formed_up, is_up
from formation.mission.observation import FleetObs, LandedState, NotReady, Pose, VehicleObs
from formation.mission.phases import ACTIVE_CONTROL, TRANSITIONS, Phase
from formation.mission.plan import POSITION_STALE_S, MissionPlan
from formation.mission.policy import AUTOMATIC, OPERATOR, Policy
from formation.mission.roster import Roster

__all__ = [
    "ACTIVE_CONTROL",
    "AUTOMATIC",
    "OPERATOR",
    "POSITION_STALE_S",
    "TRANSITIONS",
    "Arm",
    "Command",
    "CommandResult",
    "Failure",
    "FailureKind",
    "FleetObs",
    "Hold",
    "Interrupt",
    "Land",
    "LandedState",
    "LockFrame",
    "Mission",
    "MissionPlan",
    "MissionResult",
    "NotReady",
    "Notice",
    "NoticeKind",
    "Nudge",
    "Phase",
    "Policy",
    "Pose",
    "Readmit",
    "Reply",
    "ReplyKind",
    "Roster",
    "SetOffsets",
    "Setpoint",
    "StartFormation",
    "Takeoff",
    "Tick",
    "VehicleCommands",
    "VehicleExited",
    "VehicleObs",
    "formed_up",
    "is_up",
]
