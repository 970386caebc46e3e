"""WGS-84 geodesy, written once for the ground side (the gcs and the offline simulator):
geodetic (lat/lon degrees, height metres) ↔ ECEF ↔ NED metres about one reference point, through
an exact local tangent plane. No flat-earth or spherical approximation, so the error is float
rounding only (sub-millimetre at kilometres; tests/gcs/test_gcs_frames.py). Pure.

Heights: the callers pass MSL heights as ellipsoidal ones; over a formation's extent the geoid
separation is constant to millimetres, so that shifts the whole frame vertically and does not
distort it. (vehicle_sim keeps its own model of what an autopilot's estimator reports: it is
the drone, and imports nothing of the ground side.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

WGS84_A_M = 6_378_137.0
WGS84_F = 1.0 / 298.257223563
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)


def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    s, c = math.sin(lat), math.cos(lat)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)
    return ((n + alt_m) * c * math.cos(lon), (n + alt_m) * c * math.sin(lon), (n * (1.0 - WGS84_E2) + alt_m) * s)


def ecef_to_geodetic(x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
    """Bowring's method with two Newton refinements (sub-micrometre near the surface)."""
    lon = math.atan2(y_m, x_m)
    p = math.hypot(x_m, y_m)
    lat = math.atan2(z_m, p * (1.0 - WGS84_E2))
    for _ in range(5):
        s = math.sin(lat)
        n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)
        lat = math.atan2(z_m + WGS84_E2 * n * s, p)
    s, c = math.sin(lat), math.cos(lat)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)
    alt_m = p / c - n if abs(c) > 1e-12 else abs(z_m) - WGS84_B_M
    return math.degrees(lat), math.degrees(lon), alt_m


@dataclass(frozen=True)
class LocalTangentPlane:
    """NED about (ref_lat_deg, ref_lon_deg, ref_alt_m)."""

    ref_lat_deg: float
    ref_lon_deg: float
    ref_alt_m: float
    # Derived once in __post_init__; not part of the value (repr, ==, hash).
    _ref_ecef: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _trig: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_ref_ecef", geodetic_to_ecef(self.ref_lat_deg, self.ref_lon_deg, self.ref_alt_m))
        lat, lon = math.radians(self.ref_lat_deg), math.radians(self.ref_lon_deg)
        object.__setattr__(self, "_trig", (math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)))

    def ecef_delta_to_ned(self, dx: float, dy: float, dz: float) -> tuple[float, float, float]:
        sl, cl, so, co = self._trig
        north = -sl * co * dx - sl * so * dy + cl * dz
        east = -so * dx + co * dy
        down = -cl * co * dx - cl * so * dy - sl * dz
        return north, east, down

    def ned_to_ecef_delta(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        sl, cl, so, co = self._trig
        dx = -sl * co * north - so * east - cl * co * down
        dy = -sl * so * north + co * east - cl * so * down
        dz = cl * north - sl * down
        return dx, dy, dz

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        x, y, z = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
        rx, ry, rz = self._ref_ecef
        return self.ecef_delta_to_ned(x - rx, y - ry, z - rz)

    def to_geodetic(self, north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
        dx, dy, dz = self.ned_to_ecef_delta(north_m, east_m, down_m)
        rx, ry, rz = self._ref_ecef
        return ecef_to_geodetic(rx + dx, ry + dy, rz + dz)


__all__ = ["WGS84_A_M", "WGS84_B_M", "WGS84_E2", "WGS84_EP2", "WGS84_F", "LocalTangentPlane", "ecef_to_geodetic",
           "geodetic_to_ecef"]
