"""Why the mission stopped, or a vehicle left the formation: ``Failure``, one kind each with its
own typed data (``DATA_OF``), and the causes the operator's and the shells' stops carry. Rendered
only by ``text.failure_text``; decided on only by kind and data."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TypeVar

from formation.mission.observation import NotReady
from formation.mission.phases import Phase


class FailureKind(enum.Enum):
    NOT_HEARD = "not_heard"
    UNSUPPORTED_AUTOPILOT = "unsupported_autopilot"
    PREFLIGHT_TIMEOUT = "preflight_timeout"
    ARM_TIMEOUT = "arm_timeout"
    TAKEOFF_TIMEOUT = "takeoff_timeout"
    FORM_UP_TIMEOUT = "form_up_timeout"
    LAND_TIMEOUT = "land_timeout"
    COMMAND_FAILED = "command_failed"
    LINK_LOST = "link_lost"
    POSITION_STALE = "position_stale"
    LEFT_MODE = "left_mode"
    TOO_CLOSE = "too_close"  # the separation guard
    FELL_OUT = "fell_out"
    VEHICLE_EXITED = "vehicle_exited"
    OPERATOR_LAND = "operator_land"  # the automatic mission landed early
    INTERRUPTED = "interrupted"
    HOLD_TIMEOUT = "hold_timeout"  # held that long with no word (the automatic run lands)
    QUIT = "quit"  # the ground station stopped on request (its shell's)
    FRAME_DISAGREES = "frame_disagrees"  # a vehicle's position on the ground disagrees with its home (datum)


class FellOut(enum.Enum):
    """How a vehicle stopped flying (``FellOutOf.what``)."""

    DISARMED = "disarmed"
    ON_GROUND = "on_ground"
    LANDING = "landing"
    FALLING = "falling"  # descending faster than supervision.FALLING_M_S


class LandCause(enum.Enum):
    """Why the fleet lands early (``NoticeKind.LANDING``, ``OperatorLand``)."""

    OPERATOR = "operator"  # a land / RTL request
    REACQUIRED = "reacquired"  # the plan lands a fleet found flying
    HOLD_TIMEOUT = "hold_timeout"  # held ``timeout_s`` with no command (the automatic mission)
    LEADER_LANDED = "leader_landed"  # an external leader landed or disarmed (plan.leader_landed "land")


class InterruptCause(enum.Enum):
    SIGNAL = "signal"  # SIGINT / SIGTERM (with the signal's name)
    QUIT = "quit"  # the operator quit the ground station
    UI_STOPPED = "ui_stopped"  # the TUI stopped (its window closed) under a running station


# -- each kind's data -----------------------------------------------------------------------------
@dataclass(frozen=True)
class NotHeard:
    missing: tuple[int, ...]
    timeout_s: float


@dataclass(frozen=True)
class UnsupportedAutopilot:
    error: str


@dataclass(frozen=True)
class PreflightTimeout:
    problems: Mapping[int, tuple[NotReady, ...]]
    timeout_s: float


@dataclass(frozen=True)
class ArmTimeout:
    timeout_s: float
    refusals: tuple[Failure, ...]  # the COMMAND_FAILED refusals still being retried


@dataclass(frozen=True)
class TakeoffTimeout:
    down: tuple[int, ...]
    refusals: tuple[Failure, ...]
    timeout_s: float


@dataclass(frozen=True)
class FormUpTimeout:
    error_m: float  # the worst follower's (the failure's sysid)
    timeout_s: float


@dataclass(frozen=True)
class LandTimeout:
    airborne: tuple[int, ...]
    timeout_s: float | None  # None: not worded (the automatic mission's end)


@dataclass(frozen=True)
class CommandFailed:
    command: str  # what went on the wire (MAV_CMD_NAV_TAKEOFF)
    detail: str  # how it failed (MAV_RESULT_FAILED, no COMMAND_ACK after 3 attempt(s))
    action: str  # actions.ActionKind value
    result: int | None  # MAV_RESULT; None: never acknowledged
    said: str | None  # the vehicle's own reason


@dataclass(frozen=True)
class LinkLost:
    leader: bool
    silent_s: float  # nothing heard for that long
    position_too: bool  # no position either (found by the position check, before the HEARTBEAT timeout)


@dataclass(frozen=True)
class PositionStale:
    role: str  # "leader" / "follower"
    age_s: float
    heartbeat_age_s: float
    leader: bool


@dataclass(frozen=True)
class LeftMode:
    role: str
    wanted: str  # the velocity mode's name (GUIDED / OFFBOARD)
    mode: str  # the mode it is in now
    said: str | None
    leader: bool


@dataclass(frozen=True)
class TooClose:
    other: int
    distance_m: float
    soon_m: float  # ahead by supervision.SEPARATION_LOOKAHEAD_S
    limit_m: float


@dataclass(frozen=True)
class FellOutOf:
    role: str
    what: FellOut
    down_m_s: float | None
    in_takeoff: bool  # during the take-off, not the formation
    said: str | None
    leader: bool


@dataclass(frozen=True)
class VehicleExited:
    returncode: int


@dataclass(frozen=True)
class OperatorLand:
    rtl: bool
    cause: LandCause


@dataclass(frozen=True)
class Interrupted:
    cause: InterruptCause
    signal: str | None = None


@dataclass(frozen=True)
class HoldTimeout:
    timeout_s: float


@dataclass(frozen=True)
class Quit:
    """How a requested stop ended the run (``gcs.shell.quitting``)."""

    cause: InterruptCause
    signal: str | None
    phase: Phase
    leave: bool = False  # exit at once, nothing commanded
    by_signal: bool = False  # a second signal
    airborne: tuple[int, ...] = ()
    landed_first: bool = False
    waited_s: float | None = None  # still airborne after this long of landing


@dataclass(frozen=True)
class FrameDisagrees:
    """Measured on the ground against the leader (``datum``): how far off, on which axis, the limit."""

    vertical: bool  # the altitude (else the horizontal distance from the configured home)
    metres: float  # signed up (vertical), or the distance
    limit_m: float


FailureData = (NotHeard | UnsupportedAutopilot | PreflightTimeout | ArmTimeout | TakeoffTimeout | FormUpTimeout
               | LandTimeout | CommandFailed | LinkLost | PositionStale | LeftMode | TooClose | FellOutOf
               | VehicleExited | OperatorLand | Interrupted | HoldTimeout | Quit | FrameDisagrees)

DATA_OF: dict[FailureKind, type] = {
    FailureKind.NOT_HEARD: NotHeard, FailureKind.UNSUPPORTED_AUTOPILOT: UnsupportedAutopilot,
    FailureKind.PREFLIGHT_TIMEOUT: PreflightTimeout, FailureKind.ARM_TIMEOUT: ArmTimeout,
    FailureKind.TAKEOFF_TIMEOUT: TakeoffTimeout, FailureKind.FORM_UP_TIMEOUT: FormUpTimeout,
    FailureKind.LAND_TIMEOUT: LandTimeout, FailureKind.COMMAND_FAILED: CommandFailed,
    FailureKind.LINK_LOST: LinkLost, FailureKind.POSITION_STALE: PositionStale, FailureKind.LEFT_MODE: LeftMode,
    FailureKind.TOO_CLOSE: TooClose, FailureKind.FELL_OUT: FellOutOf, FailureKind.VEHICLE_EXITED: VehicleExited,
    FailureKind.OPERATOR_LAND: OperatorLand, FailureKind.INTERRUPTED: Interrupted,
    FailureKind.HOLD_TIMEOUT: HoldTimeout, FailureKind.QUIT: Quit,
    FailureKind.FRAME_DISAGREES: FrameDisagrees,
}
"""Each kind's data type."""


@dataclass(frozen=True)
class Failure:
    """Why the mission stopped (or is about to): its kind, the vehicle, the kind's typed data."""

    kind: FailureKind
    sysid: int | None
    data: FailureData
    uncommanded: tuple[int, ...] = ()  # vehicles the hold must not command (lost, or not ours to fight)

    def __post_init__(self) -> None:
        if not isinstance(self.data, DATA_OF[self.kind]):
            raise TypeError(f"{self.kind} carries {DATA_OF[self.kind].__name__}, not {type(self.data).__name__}")


T = TypeVar("T")


def data_as(f: Failure, cls: type[T]) -> T:
    """``f.data`` as the type its kind carries."""
    d = f.data
    assert isinstance(d, cls), (f.kind, type(d))
    return d
