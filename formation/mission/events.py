"""What happens to the mission: typed events in. ``Mission.handle(event, now_s)`` takes these.

- ``Tick``: the control clock ticked; here is what the fleet looks like now;
- ``CommandResult``: a command the mission asked for (``effects.Command``) was answered;
- operator requests (``Arm``, ``Takeoff``, ``StartFormation``, ``Hold``, ``Land``,
  ``SetOffsets``, ``VehicleCommands``, ``Readmit``, ``Nudge``) and ``Interrupt`` (Ctrl-C / SIGTERM / quit);
- ``VehicleExited``: a vehicle process the shell started is gone.

A request with a non-zero ``request_id`` is answered by exactly one ``effects.Reply`` with that
id: at once when it is refused or done, or later when what it started has completed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from formation.mission.actions import Action
from formation.mission.effects import InterruptCause
from formation.mission.observation import FleetObs
from formation.shapes import Offset

RETRYABLE_RESULTS = frozenset({1, 4})
"""MAV_RESULT codes (TEMPORARILY_REJECTED, FAILED) of a refusal that may pass later, an autopilot
still starting up: ``CommandResult.retryable``, as both shells set it."""


@dataclass(frozen=True)
class Tick:
    obs: FleetObs


@dataclass(frozen=True)
class CommandResult:
    """The answer to ``effects.Command`` ``cmd_id``: accepted, or why not.

    ``command`` names what went on the wire (``MAV_CMD_NAV_TAKEOFF``); ``detail`` says how it
    failed (``MAV_RESULT_FAILED``, ``no COMMAND_ACK after 3 attempt(s)``, the vehicle's reason).
    """

    cmd_id: int
    sysid: int
    action: Action
    accepted: bool
    command: str = ""
    detail: str = ""
    result: int | None = None  # MAV_RESULT, None when never acknowledged
    said: str | None = None  # the vehicle's own reason (its STATUSTEXT with the refusal)
    retryable: bool = False  # a refusal that may pass later (result in RETRYABLE_RESULTS)


@dataclass(frozen=True)
class Arm:
    request_id: int = 0


@dataclass(frozen=True)
class Takeoff:
    alt_m: float | None = None  # None: each vehicle's configured altitude
    request_id: int = 0


@dataclass(frozen=True)
class StartFormation:
    request_id: int = 0


@dataclass(frozen=True)
class Hold:
    """The operator's hold: every flying vehicle stops (BRAKE / AUTO.LOITER)."""

    request_id: int = 0


@dataclass(frozen=True)
class Land:
    rtl: bool = False
    request_id: int = 0


@dataclass(frozen=True)
class SetOffsets:
    offsets: Mapping[int, Offset]
    request_id: int = 0


@dataclass(frozen=True)
class VehicleCommands:
    """The operator commands vehicles directly (``arm vehicle 2``): each of ``sysids`` gets
    ``actions`` one after another (``takeoff_alt_m`` instead: ``actions.takeoff_steps``, arming
    only a vehicle that is not armed yet). ``take_over``: the formation holds first (without them).
    Any configured vehicle may be commanded, in the formation or not (a replaced leader, say)."""

    sysids: tuple[int, ...]
    actions: tuple[Action, ...]
    take_over: bool = True
    request_id: int = 0
    takeoff_alt_m: float | None = None


@dataclass(frozen=True)
class Readmit:
    """The operator takes a vehicle the formation went on without (a dropped follower, a replaced
    leader) back in as a follower: it must be heard and flying; it gets its slot back (or the
    shape's slots are recomputed for the larger set) and flies there."""

    sysid: int
    request_id: int = 0


@dataclass(frozen=True)
class Nudge:
    """The virtual stick (``formation.mission.stick``): the leader at this velocity in its body frame
    (forward, right, up; m/s) and yaw rate (rad/s, clockwise +) for ``stick.NUDGE_HOLD_S``."""

    forward_m_s: float = 0.0
    right_m_s: float = 0.0
    up_m_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    request_id: int = 0


@dataclass(frozen=True)
class Interrupt:
    """Ctrl-C / SIGTERM (``signal``: its name) or the operator quit: land the fleet."""

    cause: InterruptCause = InterruptCause.QUIT
    signal: str | None = None


@dataclass(frozen=True)
class VehicleExited:
    sysid: int
    returncode: int


Request = Arm | Takeoff | StartFormation | Hold | Land | SetOffsets | VehicleCommands | Readmit | Nudge
Event = Tick | CommandResult | Request | Interrupt | VehicleExited
