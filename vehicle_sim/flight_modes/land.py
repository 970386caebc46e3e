"""LAND: hold horizontal position and descend (ModeLand). No state: the stage follows from height.

Above LAND_ALT_LOW the descent runs at WPNAV_SPEED_DN (:attr:`LandStage.DESCENT`), below it at
LAND_SPEED (:attr:`LandStage.FINAL`). Touchdown and the disarm are the land detector's, in the
vehicle's supervision.
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import Enum

from vehicle_sim.autopilot import Request
from vehicle_sim.flight_modes.common import Inputs


class LandStage(Enum):
    DESCENT = "descent"   # above LAND_ALT_LOW: WPNAV_SPEED_DN
    FINAL = "final"       # at or below LAND_ALT_LOW: LAND_SPEED


def stage(alt_m: float, p: Mapping[str, float]) -> LandStage:
    """The stage at ``alt_m`` above home."""
    return LandStage.DESCENT if alt_m > p["LAND_ALT_LOW"] / 100.0 else LandStage.FINAL


def descent_rate_m_s(st: LandStage, p: Mapping[str, float]) -> float:
    return p["WPNAV_SPEED_DN"] / 100.0 if st is LandStage.DESCENT else p["LAND_SPEED"] / 100.0


def request(inp: Inputs, pos_ne_m: tuple[float, float] | None = None) -> Request:
    """Descend at the stage's rate; ``pos_ne_m`` holds a horizontal target (RTL's final land)."""
    rate = descent_rate_m_s(stage(-inp.est.d_m, inp.p), inp.p)
    return Request(pos_ne_m=pos_ne_m, vel_ne_m_s=(0.0, 0.0), vel_d_m_s=rate)
