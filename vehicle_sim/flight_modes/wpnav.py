"""Flying a straight leg between two waypoints (AC_WPNav, reduced). Pure.

The request along a leg from ``origin`` to ``target`` (NED about home, m): speed along the leg
``speed`` (m/s), slowed with ``accel`` (m/s²) so that it reaches ``end_speed`` at the target;
the cross-track error is flown back to the line by pursuing a point on it LOOKAHEAD_S ahead
(the approach to the line slows as it closes: no overshoot of a corner's new leg); the altitude is interpolated
along the leg; the nose points along the path (WP_YAW_BEHAVIOR 2): the direction of the
autopilot's shaped reference velocity once it is at least YAW_VEL_MIN_M_S, else the leg's bearing.
Real ArduCopter 4.7 SITL through the square's first corner (5 m/s, 2026-12-21): the yaw follows the
course (44.6° while flying 48°), peak 59°/s; a nose turned to the next leg at the handover, as
before, led the course by ~35° at 119°/s, and a formation in the leader's body frame swung with it.
The autopilot's own shaping (jerk- and acceleration-limited reference) turns these requests
into a smooth path.

Corners (a waypoint flown through, ArduPilot's fast waypoints): :func:`corner_speed` is the
speed v = sqrt(1.5 · radius · PROFILE_ACCEL · accel / sin(θ/2)) (at most ``speed``; θ the
corner's angle, ``radius`` WPNAV_RADIUS), and the next leg takes over :func:`handover_m` = 3.5 ·
``radius`` before the corner. This stands in for ArduPilot's S-curve blending; the constants are
fitted to real ArduCopter SITL on the square of 40 m legs at 5 m/s (WPNAV_ACCEL 250, WPNAV_RADIUS
200), measured 2026-12-21: real / vehicle_sim, slowest speed in the corner 2.95 / 3.3 m/s,
closest approach to the corner 1.7 / 2.0 m (inside), overshoot onto the far side of the new leg
0.45 / 0.25 m, a leg 8.5 / 8.9 s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from vehicle_sim.autopilot import Request

HANDOVER_RADII = 3.5     # the next leg takes over this many WPNAV_RADIUS before a corner
CORNER_RADII = 1.5       # the corner speed: turning through the corner within this many radii
LOOKAHEAD_S = 1.0  # the line is pursued toward a point this far ahead (s at speed) ...
LOOKAHEAD_MIN_M = 2.0    # ... or at least this far (m)
PROFILE_ACCEL = 0.5      # the slow-down plans with this fraction of ``accel``: the autopilot's jerk-limited
                         # shaping lags the plan, and a plan at the full limit overshoots
FINAL_APPROACH_M = 1.0   # a stop waypoint closer than this is flown as a position target
YAW_MIN_LEG_M = 2.0      # legs shorter than this keep the heading
YAW_VEL_MIN_M_S = 1.0    # slower than this, the nose points at the waypoint, not along the velocity


class Leg(NamedTuple):
    origin_ne: tuple[float, float]
    origin_d: float
    target_ne: tuple[float, float]
    target_d: float

    def length_m(self) -> float:
        return math.hypot(self.target_ne[0] - self.origin_ne[0], self.target_ne[1] - self.origin_ne[1])

    def bearing_rad(self) -> float:
        return math.atan2(self.target_ne[1] - self.origin_ne[1], self.target_ne[0] - self.origin_ne[0])


def remaining_m(leg: Leg, pos_ne: tuple[float, float]) -> float:
    """Distance left along the leg from ``pos_ne``'s projection onto it (negative: past the end)."""
    length = leg.length_m()
    if length < 1e-6:
        return math.hypot(leg.target_ne[0] - pos_ne[0], leg.target_ne[1] - pos_ne[1])
    un, ue = (leg.target_ne[0] - leg.origin_ne[0]) / length, (leg.target_ne[1] - leg.origin_ne[1]) / length
    along = (pos_ne[0] - leg.origin_ne[0]) * un + (pos_ne[1] - leg.origin_ne[1]) * ue
    return length - along


def corner_speed(leg: Leg, next_leg: Leg | None, speed: float, accel: float, radius: float) -> float:
    """The speed at the end of ``leg``: 0 with no next leg (a stop), else see module docstring."""
    if next_leg is None or next_leg.length_m() < 1e-6 or leg.length_m() < 1e-6:
        return 0.0
    turn = abs(math.remainder(next_leg.bearing_rad() - leg.bearing_rad(), math.tau))
    half = math.sin(turn / 2.0)
    if half < 1e-3:
        return speed
    return min(speed, math.sqrt(CORNER_RADII * radius * PROFILE_ACCEL * accel / half))


def handover_m(radius: float) -> float:
    """How far before a corner the next leg takes over (m)."""
    return HANDOVER_RADII * radius


def request(leg: Leg, pos_ne: tuple[float, float], yaw_rad: float, speed: float, accel: float,
            end_speed: float, ref_vel_ne: tuple[float, float] = (0.0, 0.0)) -> Request:
    """The request that flies ``leg`` from ``pos_ne`` (see module docstring); ``ref_vel_ne``: the
    autopilot's reference velocity (m/s), whose direction the nose follows."""
    length = leg.length_m()
    rem = remaining_m(leg, pos_ne)
    yaw = leg.bearing_rad() if length >= YAW_MIN_LEG_M else yaw_rad
    if math.hypot(*ref_vel_ne) >= YAW_VEL_MIN_M_S:
        yaw = math.atan2(ref_vel_ne[1], ref_vel_ne[0])
    if length < 1e-6 or (end_speed <= 0.0 and rem < FINAL_APPROACH_M):
        return Request(pos_ne_m=leg.target_ne, pos_d_m=leg.target_d, yaw_rad=yaw, speed_xy_m_s=speed)
    un, ue = (leg.target_ne[0] - leg.origin_ne[0]) / length, (leg.target_ne[1] - leg.origin_ne[1]) / length
    rn, re = pos_ne[0] - leg.origin_ne[0], pos_ne[1] - leg.origin_ne[1]
    cross = -rn * ue + re * un          # right of the leg, m
    v = min(speed, math.sqrt(end_speed * end_speed + 2.0 * PROFILE_ACCEL * accel * max(rem, 0.0)))
    ahead = max(LOOKAHEAD_MIN_M, speed * LOOKAHEAD_S)
    scale = v / math.hypot(ahead, cross)
    v_along, v_cross = ahead * scale, -cross * scale
    vn = v_along * un - v_cross * ue
    ve = v_along * ue + v_cross * un
    frac = min(1.0, max(0.0, 1.0 - rem / length))
    d = leg.origin_d + (leg.target_d - leg.origin_d) * frac
    return Request(vel_ne_m_s=(vn, ve), pos_d_m=d, yaw_rad=yaw, speed_xy_m_s=speed)
