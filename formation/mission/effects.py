"""What the mission asks for: typed effects out of ``Mission.handle``.

- ``Setpoint``: a velocity + yaw-rate setpoint for one vehicle, to send now;
- ``Command``: an autopilot-neutral command (``actions.Action``) for one vehicle; its answer
  comes back as ``events.CommandResult`` with the same ``cmd_id``;
- ``Notice``: a typed mission event (kind, severity, vehicle, data) for logs, the bus and the
  TUI; ``text.describe`` renders it;
- ``Reply``: the answer to an operator request;
- ``LockFrame``: freeze the formation frame (the leader's home) before anything flies in it.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from formation.mission.actions import Action


class SetpointFrame(enum.Enum):
    NED = "ned"  # (north, east, down) m/s
    BODY = "body"  # (forward, right, down) m/s: the follower law's frame; ``yaw_rad`` rotates it


class Setpoint(NamedTuple):
    """One velocity setpoint (a named tuple: one per vehicle per tick on the control path)."""

    sysid: int
    frame: SetpointFrame
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    yaw_rate_rad_s: float
    yaw_rad: float = 0.0  # the vehicle's measured yaw (BODY → NED rotation)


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
    HOLD = "hold"  # why
    LANDING = "landing"  # what ("land"/"RTL"), reason
    INTERRUPTED = "interrupted"  # reason
    OFFSETS = "offsets"  # offsets: {sysid: (dx, dy)}
    REACQUIRED = "reacquired"  # airborne: vehicles found already flying (taken over, nothing commanded yet)
    LEADER_CHANGED = "leader_changed"  # old, new, failure, followers: a failover
    FOLLOWER_DROPPED = "follower_dropped"  # sysid, failure, followers: its slot is left empty
    FOLLOWER_READMITTED = "follower_readmitted"  # sysid, slot (dx, dy), followers: back in, flying to its slot
    WAITING = "waiting"  # problems: {sysid: (NotReady, ...)}: what preflight still waits for
    REFUSED = "refused"  # sysid, refusal (a COMMAND_FAILED failure), retry_in_s: a start-up refusal, retried
    FAILED = "failed"  # failure
    FINISHED = "finished"  # ok, reason


class FailureKind(enum.Enum):
    NOT_HEARD = "not_heard"  # missing, timeout_s
    UNSUPPORTED_AUTOPILOT = "unsupported_autopilot"  # sysid, error
    PREFLIGHT_TIMEOUT = "preflight_timeout"  # problems {sysid: (NotReady, ...)}, timeout_s
    ARM_TIMEOUT = "arm_timeout"
    TAKEOFF_TIMEOUT = "takeoff_timeout"  # down, timeout_s
    FORM_UP_TIMEOUT = "form_up_timeout"  # worst sysid, error_m, timeout_s
    LAND_TIMEOUT = "land_timeout"  # airborne, timeout_s
    COMMAND_FAILED = "command_failed"  # sysid, command, detail
    LINK_LOST = "link_lost"  # sysid, leader, why
    POSITION_STALE = "position_stale"  # sysid, role, age_s, heartbeat_age_s
    LEFT_MODE = "left_mode"  # sysid, role, wanted, mode, said
    TOO_CLOSE = "too_close"  # sysid, other, distance_m, soon_m, limit_m: the separation guard
    FELL_OUT = "fell_out"  # sysid, role, what (disarmed / landing / on the ground / falling), said
    VEHICLE_EXITED = "vehicle_exited"  # sysid, returncode
    OPERATOR_HOLD = "operator_hold"  # reason
    OPERATOR_LAND = "operator_land"  # what, reason (the automatic mission landed early)
    INTERRUPTED = "interrupted"  # reason
    HOLD_TIMEOUT = "hold_timeout"  # timeout_s: held that long with no word (the automatic run lands)


@dataclass(frozen=True)
class Failure:
    """Why the mission stopped (or is about to): typed, rendered by ``text.failure_text``."""

    kind: FailureKind
    sysid: int | None = None
    data: Mapping[str, Any] = field(default_factory=dict)
    uncommanded: tuple[int, ...] = ()  # vehicles the hold must not command (lost, or not ours to fight)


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


@dataclass(frozen=True)
class Reply:
    request_id: int
    ok: bool
    text: str


@dataclass(frozen=True)
class LockFrame:
    pass


Effect = Setpoint | Command | Notice | Reply | LockFrame
