"""Local NED about a home ↔ WGS-84 latitude, longitude and altitude. Pure.

The local tangent plane at home, with the ellipsoid's radii of curvature there (meridian
``rm``, prime vertical ``rn``) raised by home's altitude: what a vehicle reports in
GLOBAL_POSITION_INT from its local estimate (a few mm off the exact transformation over a
formation's few hundred metres). Angles in degrees, distances and altitudes (MSL) in metres.
"""

from __future__ import annotations

import math

from vehicle_sim.telemetry import Home

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


def _radii(lat0: float) -> tuple[float, float]:
    """(meridian, prime vertical) radius of curvature at latitude ``lat0`` (rad)."""
    s2 = math.sin(lat0) ** 2
    rn = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s2)
    rm = rn * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2)
    return rm, rn


def geodetic(home: Home, n_m: float, e_m: float, d_m: float) -> tuple[float, float, float]:
    """Local NED about ``home`` → (lat deg, lon deg, alt m MSL)."""
    lat0 = math.radians(home.lat_deg)
    rm, rn = _radii(lat0)
    lat = home.lat_deg + math.degrees(n_m / (rm + home.alt_msl_m))
    lon = home.lon_deg + math.degrees(e_m / ((rn + home.alt_msl_m) * math.cos(lat0)))
    return lat, lon, home.alt_msl_m - d_m


def local_ned(home: Home, lat_deg: float, lon_deg: float, alt_msl_m: float) -> tuple[float, float, float]:
    """The inverse of :func:`geodetic`: (lat deg, lon deg, alt m MSL) → local NED about ``home``."""
    lat0 = math.radians(home.lat_deg)
    rm, rn = _radii(lat0)
    n = math.radians(lat_deg - home.lat_deg) * (rm + home.alt_msl_m)
    e = math.radians(lon_deg - home.lon_deg) * ((rn + home.alt_msl_m) * math.cos(lat0))
    return n, e, home.alt_msl_m - alt_msl_m
