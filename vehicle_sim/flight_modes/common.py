"""What every flight mode sees at a control step, and the request that holds position."""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

from vehicle_sim.autopilot import AutopilotState, Estimate, Gains, Request

Vec3 = tuple[float, float, float]


class Inputs(NamedTuple):
    """One control step's inputs to a flight mode (NED about home, SI units)."""

    est: Estimate                 # the state estimate the autopilot flies on
    ref: AutopilotState           # the autopilot's reference before this step's update
    p: Mapping[str, float]        # parameter values (canonical names)
    gains: Gains
    now_s: float                  # sim time since boot
    dt_s: float                   # the control period (1 / SCHED_LOOP_RATE)


def hold(yaw_rad: float | None = None, accel_scale: float = 1.0) -> Request:
    """Stop and hold: zero horizontal and vertical velocity (LOITER, BRAKE, fallbacks)."""
    return Request(vel_ne_m_s=(0.0, 0.0), vel_d_m_s=0.0, yaw_rad=yaw_rad, accel_scale=accel_scale)
