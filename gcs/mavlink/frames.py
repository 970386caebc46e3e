"""The common formation frame: GLOBAL_POSITION_INT ↔ NED metres about one reference point.

Each vehicle's LOCAL_POSITION_NED is relative to its own home, so the formation frame is
built from GLOBAL_POSITION_INT (lat/lon degE7, alt mm, vx/vy/vz cm/s) through the exact WGS-84
local tangent plane of :mod:`formation.geodesy` (geodetic → ECEF → NED at the reference).

GLOBAL_POSITION_INT.alt is above mean sea level, not the ellipsoid; over a formation's
extent the geoid separation is constant to millimetres, so using MSL height as ellipsoidal
height shifts the whole frame vertically and does not distort it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from formation.geodesy import LocalTangentPlane

DEG_E7 = 1e7
MM_PER_M = 1000.0
CM_PER_M = 100.0
CDEG_PER_DEG = 100.0
HEADING_UNKNOWN_CDEG = 65535  # UINT16_MAX


@dataclass(frozen=True)
class FormationState:
    """One vehicle in the common frame (from GLOBAL_POSITION_INT)."""

    time_boot_ms: int
    north_m: float
    east_m: float
    down_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    heading_rad: float | None


def heading_cdeg_to_rad(hdg_cdeg: int) -> float | None:
    """GLOBAL_POSITION_INT.hdg (centidegrees, 0..35999, UINT16_MAX unknown) → rad in [0, 2π)."""
    if hdg_cdeg == HEADING_UNKNOWN_CDEG:
        return None
    return math.radians((hdg_cdeg / CDEG_PER_DEG) % 360.0)


def lat_lon_alt_from_global_position_int(msg: Any) -> tuple[float, float, float]:
    return (msg.lat / DEG_E7, msg.lon / DEG_E7, msg.alt / MM_PER_M)


def plane_from_global_position_int(msg: Any) -> LocalTangentPlane:
    return LocalTangentPlane(*lat_lon_alt_from_global_position_int(msg))


def formation_state(msg: Any, plane: LocalTangentPlane) -> FormationState:
    """GLOBAL_POSITION_INT (or anything with its fields) → NED state about ``plane``'s origin.

    The velocity is already NED at the vehicle; across a formation (< a few km) the
    rotation between its tangent plane and the reference's is below 1e-3 rad.
    """
    north, east, down = plane.to_ned(*lat_lon_alt_from_global_position_int(msg))
    m = msg
    return FormationState(
        time_boot_ms=m.time_boot_ms,
        north_m=north,
        east_m=east,
        down_m=down,
        vn_m_s=m.vx / CM_PER_M,
        ve_m_s=m.vy / CM_PER_M,
        vd_m_s=m.vz / CM_PER_M,
        heading_rad=heading_cdeg_to_rad(m.hdg),
    )
