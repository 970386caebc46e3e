"""``[trajectory] kind = "waypoints"`` read into a route: the keys checked, the file read, the
points placed about the leader's home. `cfg` is a formation.trajectory.TrajectoryConfig (not
imported: that module builds routes through this one)."""

from __future__ import annotations

import math
from typing import Any

from formation.geodesy import LocalTangentPlane
from formation.route.files import read_mission_file
from formation.route.route import Route, RouteError, RouteParams, build_route
from formation.route.spec import RouteSpec, spec_from_file, spec_from_points

__all__ = ["build_from_spec", "route_spec", "yaw_rad_of"]


def yaw_rad_of(yaw: Any) -> float | None:
    """`yaw` = "path" (None: along the path) or degrees from north (→ rad)."""
    if yaw == "path":
        return None
    if isinstance(yaw, bool) or not isinstance(yaw, int | float) or not math.isfinite(yaw):
        raise ValueError(f"yaw must be \"path\" or a heading in degrees, got {yaw!r}")
    return math.radians(float(yaw))


def route_spec(cfg: Any) -> RouteSpec:
    """The route's points as `cfg` gives them (its own keys checked; the file read and its items
    mapped, formation.route.spec)."""
    yaw_rad_of(cfg.yaw)
    for name in ("speed_m_s", "corner_radius_m", "accel_m_s2", "climb_m_s"):
        if not getattr(cfg, name) > 0.0:
            raise ValueError(f"{name} must be > 0, got {getattr(cfg, name)}")
    if (cfg.file is None) == (not cfg.waypoints):
        raise ValueError("kind \"waypoints\" needs either waypoints = [[n, e, d], ...] or file = \"...\" (not both)"
                         if cfg.file is None else "waypoints and file are both set: give one")
    if cfg.file is not None:
        if cfg.frame != "local_ned":
            raise ValueError("frame is for the waypoints key; a file's items carry their own frames")
        spec = spec_from_file(read_mission_file(cfg.file), cfg.speed_m_s)
        if not spec.points:
            raise ValueError(f"file {cfg.file}: the mission has no waypoints")
        return spec
    frame = "ned" if cfg.frame == "local_ned" else "relative"
    return spec_from_points(cfg.waypoints, frame, cfg.speed_m_s, "trajectory.waypoints")


def build_from_spec(cfg: Any, plane: LocalTangentPlane | None) -> Route:
    """The route of `cfg` placed about the leader's home (`plane`; None for a route all in NED)."""
    params = RouteParams(cfg.corner_radius_m, cfg.accel_m_s2, cfg.climb_m_s, yaw_rad_of(cfg.yaw), cfg.t0_s)
    try:
        return build_route(cfg.spec.place(plane), params)
    except RouteError as exc:
        raise ValueError(str(exc)) from None
