"""What a route is made of before it is placed: the waypoints of ``[trajectory]`` or of a
planner's mission file, in the frame they were given in, with per-leg speeds and holds.

Mission items, as a route flies them (decided here, documented in the README):

- honoured: NAV_TAKEOFF (the route's start: over its position, or the leader's home if it has
  none, at its altitude; only as the first item that moves; without one the route starts over
  the leader's home at the first waypoint's altitude), NAV_WAYPOINT (param1 > 0: stop and
  hold that long), NAV_SPLINE_WAYPOINT (a waypoint: every corner is smooth here), NAV_LOITER_TIME
  (stop and hold param1 s at the point; the loiter radius is not flown), DO_CHANGE_SPEED (param2
  m/s from the next leg on; −2 back to `speed_m_s`; −1/0 unchanged; a climb or descent speed,
  param1 2/3, is ignored with a warning), NAV_LAND and NAV_RETURN_TO_LAUNCH (the end: to the landing
  point, or back over the leader's home, at the altitude flown; the fleet then lands as
  ``[gcs] end_action`` says); items after the end are ignored with a warning;
- refused, naming the item: every other NAV_ command (loiters without end, turns, altitude waits,
  VTOL, payload, delays: they move the vehicle in ways a route does not fly), CONDITION_ items,
  CONDITION_YAW, DO_JUMP (loops), DO_SET_HOME (it moves the frame);
- ignored with a warning: the other DO_ and camera/gimbal items (ROI, servo, relay, camera
  triggers: nothing here moves or yaws for them; the formation's yaw is ``[trajectory] yaw``).

Frames: MAV_FRAME_GLOBAL (0) / GLOBAL_INT (5) altitude AMSL; GLOBAL_RELATIVE_ALT (3) /
GLOBAL_RELATIVE_ALT_INT (6) altitude above home; LOCAL_NED (1) x north, y east, z down (m) about
the leader's home. Any other frame (terrain-relative, body, ENU) is refused. A global position of
lat = lon = 0 means "where the vehicle is" (ArduPilot): the previous point's. Global coordinates
are placed about the leader's home (`place`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from formation.geodesy import LocalTangentPlane
from formation.kinematics import Vec3
from formation.route.files import MissionFile, MissionItem
from formation.route.route import RoutePoint

__all__ = ["CMD_NAMES", "RouteSpec", "SpecPoint", "spec_from_file", "spec_from_points"]

CMD_NAMES = {
    16: "NAV_WAYPOINT", 17: "NAV_LOITER_UNLIM", 18: "NAV_LOITER_TURNS", 19: "NAV_LOITER_TIME",
    20: "NAV_RETURN_TO_LAUNCH", 21: "NAV_LAND", 22: "NAV_TAKEOFF", 30: "NAV_CONTINUE_AND_CHANGE_ALT",
    31: "NAV_LOITER_TO_ALT", 82: "NAV_SPLINE_WAYPOINT", 84: "NAV_VTOL_TAKEOFF", 85: "NAV_VTOL_LAND",
    92: "NAV_GUIDED_ENABLE", 93: "NAV_DELAY", 94: "NAV_PAYLOAD_PLACE", 112: "CONDITION_DELAY",
    113: "CONDITION_CHANGE_ALT", 114: "CONDITION_DISTANCE", 115: "CONDITION_YAW", 177: "DO_JUMP",
    178: "DO_CHANGE_SPEED", 179: "DO_SET_HOME", 181: "DO_SET_RELAY", 183: "DO_SET_SERVO", 189: "DO_LAND_START",
    195: "DO_SET_ROI_LOCATION", 196: "DO_SET_ROI_WPNEXT_OFFSET", 197: "DO_SET_ROI_NONE", 201: "DO_SET_ROI",
    203: "DO_DIGICAM_CONTROL", 205: "DO_MOUNT_CONTROL", 206: "DO_SET_CAM_TRIGG_DIST",
    1000: "DO_GIMBAL_MANAGER_PITCHYAW",
    2000: "IMAGE_START_CAPTURE", 2001: "IMAGE_STOP_CAPTURE", 2500: "VIDEO_START_CAPTURE", 2501: "VIDEO_STOP_CAPTURE",
}
_WAYPOINT, _LOITER_TIME, _RTL, _LAND, _TAKEOFF, _SPLINE, _SPEED = 16, 19, 20, 21, 22, 82, 178
_REFUSED_DO = {177: "it loops the mission", 179: "it moves the home the route is flown about"}
_GLOBAL_AMSL, _GLOBAL_REL, _LOCAL_NED = frozenset({0, 5}), frozenset({3, 6}), frozenset({1})


def _name(cmd: int) -> str:
    return CMD_NAMES.get(cmd, f"command {cmd}")


@dataclass(frozen=True)
class SpecPoint:
    """A waypoint as given: `frame` "ned" (NED m about the leader's home), "relative" (lat deg,
    lon deg, m above home) or "amsl" (lat, lon, m AMSL). `at` "given": where `values` say;
    "previous": over the previous point (the first: the leader's home); "home": over the leader's
    home. `same_alt`: at the previous point's altitude (`values`' altitude unused)."""

    frame: str
    values: Vec3
    speed_m_s: float
    hold_s: float
    label: str
    at: str = "given"
    same_alt: bool = False


@dataclass(frozen=True)
class RouteSpec:
    """The route's points as given, where they came from (the file, or None), the planner's home
    and what was ignored (warnings, one line each)."""

    points: tuple[SpecPoint, ...]
    source: str | None = None
    planned_home: tuple[float, float, float] | None = None
    warnings: tuple[str, ...] = ()

    @property
    def needs_home(self) -> bool:
        return any(p.frame != "ned" for p in self.points)

    def place(self, plane: LocalTangentPlane | None) -> list[RoutePoint]:
        """The points in NED metres about the leader's home (`plane`, its tangent plane; None is
        fine for a route all in NED)."""
        out: list[RoutePoint] = []
        for p in self.points:
            if p.frame == "ned":
                ned = p.values
            elif plane is None:
                raise ValueError(f"{p.label}: global coordinates need the leader's home")
            else:
                lat, lon, alt = p.values
                height = plane.ref_alt_m + alt if p.frame == "relative" else alt
                ned = plane.to_ned(lat, lon, height) if p.at == "given" else (0.0, 0.0, plane.ref_alt_m - height)
            if p.at == "previous" and out:
                ned = (out[-1].ned_m[0], out[-1].ned_m[1], ned[2])
            elif p.at != "given":
                ned = (0.0, 0.0, ned[2])
            if p.same_alt and out:
                ned = (ned[0], ned[1], out[-1].ned_m[2])
            out.append(RoutePoint(ned, p.speed_m_s, p.hold_s, p.label))
        return out


def spec_from_points(points: Sequence[Vec3], frame: str, speed_m_s: float, key: str) -> RouteSpec:
    """``[trajectory] waypoints`` (NED m, or lat/lon/alt above home with frame "relative")."""
    return RouteSpec(tuple(SpecPoint(frame, tuple(p), speed_m_s, 0.0, f"{key}[{i}]")  # type: ignore[arg-type]
                           for i, p in enumerate(points)))


def _position(it: MissionItem, label: str, speed: float, hold: float) -> SpecPoint:
    x, y, z = it.params[4:7]
    if not math.isfinite(z):
        raise ValueError(f"{label}: no altitude (param7 is {z})")
    if it.frame in _LOCAL_NED:
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"{label}: no position (x, y: {x}, {y})")
        return SpecPoint("ned", (x, y, z), speed, hold, label)
    if it.frame in _GLOBAL_AMSL or it.frame in _GLOBAL_REL:
        frame = "relative" if it.frame in _GLOBAL_REL else "amsl"
        here = not (math.isfinite(x) and math.isfinite(y)) or (x == 0.0 and y == 0.0)
        if not here and not (-90.0 <= x <= 90.0 and -180.0 <= y <= 180.0):
            raise ValueError(f"{label}: latitude/longitude {x}, {y} out of range")
        return SpecPoint(frame, (x, y, z), speed, hold, label, at="previous" if here else "given")
    raise ValueError(f"{label}: frame {it.frame} is not supported (global AMSL 0/5, global relative-altitude "
                     f"3/6, or local NED 1)")


def _hold(it: MissionItem) -> float:
    h = it.params[0]
    return h if math.isfinite(h) and h > 0.0 else 0.0


def spec_from_file(f: MissionFile, speed_m_s: float) -> RouteSpec:
    """The route a planner's mission describes (see the module docstring for what each item does)."""
    points: list[SpecPoint] = []
    warnings: list[str] = []
    speed, ended = speed_m_s, ""
    for it in f.items:
        cmd, label = it.command, f"{it.where} ({_name(it.command)})"
        if ended:
            warnings.append(f"{label}: after the route's end ({ended}): ignored")
            continue
        if cmd == _TAKEOFF:
            if points:
                raise ValueError(f"{label}: a take-off after the route has started")
            points.append(_position(it, label, speed, 0.0))
        elif cmd in (_WAYPOINT, _SPLINE, _LOITER_TIME):
            points.append(_position(it, label, speed, _hold(it)))
        elif cmd == _SPEED:
            kind, v = it.params[0], it.params[1]
            if kind in (2.0, 3.0):
                warnings.append(f"{label}: a climb/descent speed is not used (the route climbs at climb_m_s): ignored")
            elif v == -2.0:
                speed = speed_m_s
            elif math.isfinite(v) and v > 0.0:
                speed = v
        elif cmd in (_LAND, _RTL):
            if not points:
                raise ValueError(f"{label}: the route ends before it has started")
            if cmd == _RTL:  # back over the leader's home at the altitude flown
                points.append(SpecPoint("ned", (0.0, 0.0, 0.0), speed, 0.0, label, at="home", same_alt=True))
            elif math.isfinite(it.params[4]) and math.isfinite(it.params[5]) and math.isfinite(it.params[6]):
                p = _position(it, label, speed, 0.0)  # to over the landing point, at the altitude flown
                points.append(SpecPoint(p.frame, p.values, speed, 0.0, label, at=p.at, same_alt=True))
            ended = _name(cmd)
        elif 16 <= cmd < 100 or 112 <= cmd < 160 or cmd in _REFUSED_DO:
            why = _REFUSED_DO.get(cmd, "a route flies waypoints, holds, speed changes, a take-off and a landing or RTL")
            raise ValueError(f"{label}: not flown as part of a route ({why}); remove it from the mission")
        else:
            warnings.append(f"{label}: does not move the vehicle: ignored")
    if points and not any(i.command == _TAKEOFF for i in f.items) and points[0].at == "given":
        # No take-off item: the route starts over the leader's home (where the fleet took off) at
        # the first waypoint's altitude, as an autopilot's AUTO flies from where it is to item 1.
        first = points[0]
        points.insert(0, SpecPoint(first.frame, first.values, first.speed_m_s, 0.0,
                                   f"the start over the leader's home (before {first.label})", at="home"))
    return RouteSpec(tuple(points), f.path, f.home, tuple(warnings))
