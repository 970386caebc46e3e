"""Autopilot-neutral commands the mission asks a vehicle to carry out.

A shell translates each into what its vehicles understand: the ground station into
ArduPilot/PX4 COMMAND_LONGs (``gcs.mavlink.actions``), the offline simulator into calls on
in-process vehicles. An action a vehicle does not need (PX4 has no separate take-off mode)
translates into nothing and is accepted at once.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class ActionKind(enum.Enum):
    TAKEOFF_MODE = "takeoff_mode"  # the mode to arm and take off in (ArduPilot: GUIDED; PX4: none)
    ARM = "arm"
    DISARM = "disarm"
    TAKEOFF = "takeoff"  # to ``alt_m`` above home
    VELOCITY_MODE = "velocity_mode"  # the mode that obeys velocity setpoints (GUIDED / OFFBOARD)
    HOLD = "hold"  # stop where you are (ArduPilot BRAKE, PX4 AUTO.LOITER)
    LAND = "land"
    RTL = "rtl"
    SET_MODE = "set_mode"  # a named flight mode (the operator's)


@dataclass(frozen=True)
class Action:
    kind: ActionKind
    alt_m: float | None = None  # TAKEOFF
    mode: str | None = None  # SET_MODE: the autopilot's mode name (GUIDED, AUTO.LOITER, ...)

    def __str__(self) -> str:
        if self.kind is ActionKind.TAKEOFF:
            return f"takeoff to {self.alt_m:g} m"
        if self.kind is ActionKind.SET_MODE:
            return f"mode {self.mode}"
        return str(self.kind.value)


TAKEOFF_MODE = Action(ActionKind.TAKEOFF_MODE)
ARM = Action(ActionKind.ARM)
DISARM = Action(ActionKind.DISARM)
VELOCITY_MODE = Action(ActionKind.VELOCITY_MODE)
HOLD = Action(ActionKind.HOLD)
LAND = Action(ActionKind.LAND)
RTL = Action(ActionKind.RTL)


def takeoff(alt_m: float) -> Action:
    return Action(ActionKind.TAKEOFF, alt_m=alt_m)


ARM_STEPS = (TAKEOFF_MODE, ARM)
"""How a vehicle is armed for flight: its take-off mode first (ArduPilot arms in GUIDED)."""


def takeoff_steps(alt_m: float, *, armed: bool) -> tuple[Action, ...]:
    """Take off to ``alt_m`` from the ground: take-off mode, arm (unless ``armed``), NAV_TAKEOFF.
    The mission arms in its own phase first; the operator's per-vehicle takeoff does it all."""
    return (TAKEOFF_MODE, *(() if armed else (ARM,)), takeoff(alt_m))


def set_mode(name: str) -> Action:
    return Action(ActionKind.SET_MODE, mode=name)
