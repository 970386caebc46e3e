"""LOITER and BRAKE: stop and hold position (ModeLoiter, ModeBrake). No state."""

from __future__ import annotations

from vehicle_sim.autopilot import Request
from vehicle_sim.flight_modes.common import Inputs, hold

BRAKE_ACCEL_SCALE = 2.5      # BRAKE decelerates harder than LOITER


def loiter(inp: Inputs) -> Request:
    return hold()


def brake(inp: Inputs) -> Request:
    return hold(accel_scale=BRAKE_ACCEL_SCALE)
