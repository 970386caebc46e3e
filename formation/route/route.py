"""A route through waypoints as a leader trajectory: pure function of time, exact derivatives.

Frames and units: NED metres about the leader's home, m/s, m/s²; yaw from north, clockwise
positive (rad). `speed_m_s` is the horizontal (ground) speed along the path.

How it is flown:

- The horizontal path is straight legs joined at every waypoint by a clothoid–arc–clothoid corner
  of radius `corner_radius_m` (`formation.route.geometry`): the curvature, hence the acceleration
  and the yaw rate, is continuous.
- The route STOPS (speed 0) at its first and last point, at a waypoint with a hold time, and at
  both ends of a vertical leg (two points one above the other). Between stops it runs at each
  leg's speed; every speed change (from rest, to rest, a leg of another speed) is a cubic
  smoothstep in speed on a straight part of a leg, peak tangential acceleration `accel_m_s2`: the
  velocity and acceleration are continuous. A corner is flown at the lower of its two legs' speeds.
- Altitude along a run is linear between the waypoints and blended by a parabola over each corner
  (over `corner_radius_m` where the legs are collinear), so the vertical velocity is continuous;
  a climbing leg is flown slower if needed so that it climbs at most `climb_m_s`. A vertical leg
  climbs with a quintic smoothstep, at most `climb_m_s` and `accel_m_s2`.
- Yaw is the path's heading (`yaw = None`) or fixed. With the path's heading, the leader turns at
  a stop to the next leg's heading (quintic smoothstep) at the corners' yaw rate
  (speed / corner_radius_m) or slower: a hold lasts at least that turn.

Before `t0_s` the route rests at its start, after its end at its end, with the yaw it has there.
A route that cannot be laid out (a leg too short for its corners or its speed changes, a
reversal) raises RouteError naming the waypoint.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

from formation.kinematics import Vec3
from formation.route.geometry import Corner, Path, Segment, corner, wrap_pi
from formation.trajectory_sample import TrajectorySample

__all__ = ["Kinematics", "Piece", "Route", "RouteError", "RouteParams", "RoutePoint", "build_route"]

_VERTICAL_M = 0.01  # a leg shorter than this horizontally is a vertical leg
_QUINTIC_PEAK = 15.0 / 8.0  # peak slope of the quintic smoothstep
_CUBIC_PEAK = 1.5  # peak slope of the cubic smoothstep
_QUINTIC_ACC_PEAK = 10.0 / math.sqrt(3.0)  # peak |second derivative| of the quintic smoothstep


class RouteError(ValueError):
    """The route cannot be laid out; the message names the waypoint."""


@dataclass(frozen=True)
class RoutePoint:
    """A waypoint: NED m about the leader's home; the speed of the leg that ARRIVES here (m/s);
    the time to hold here (s; > 0 stops the route here); how messages name it."""

    ned_m: Vec3
    speed_m_s: float
    hold_s: float = 0.0
    label: str = "waypoint"


@dataclass(frozen=True)
class RouteParams:
    corner_radius_m: float = 10.0
    accel_m_s2: float = 1.0  # peak tangential acceleration of a speed change
    climb_m_s: float = 1.5  # vertical speed limit
    yaw_rad: float | None = None  # None: along the path
    t0_s: float = 0.0


@dataclass(frozen=True)
class Kinematics:
    """The trajectory at one instant plus the yaw acceleration (rad/s², for the checks)."""

    pos: Vec3
    vel: Vec3
    acc: Vec3
    yaw: float
    yaw_rate: float
    yaw_acc: float


def _cubic(x: float) -> tuple[float, float, float]:
    """∫h, h, h′ of the cubic smoothstep h(x) = 3x² − 2x³."""
    return x**3 - 0.5 * x**4, 3 * x * x - 2 * x**3, 6 * x - 6 * x * x


def _quintic(x: float) -> tuple[float, float, float]:
    return 10 * x**3 - 15 * x**4 + 6 * x**5, 30 * x**2 - 60 * x**3 + 30 * x**4, 60 * x - 180 * x**2 + 120 * x**3


@dataclass(frozen=True)
class _ZPiece:
    s0: float
    z0: float
    g0: float  # dz/ds at s0
    zpp: float  # d²z/ds²


class _Run:
    """A stretch of path flown from rest to rest: geometry and altitude by arc length."""

    def __init__(self, path: Path, zpieces: list[_ZPiece], yaw_rad: float | None) -> None:
        self.path = path
        self.z = zpieces
        self._zs = [p.s0 for p in zpieces]
        self.yaw_rad = yaw_rad

    def kin(self, s: float, sd: float, sdd: float) -> Kinematics:
        pp = self.path.at(s)
        c, sn = math.cos(pp.heading_rad), math.sin(pp.heading_rad)
        zp = self.z[max(0, bisect.bisect_right(self._zs, s) - 1)]
        ds = s - zp.s0
        z, g = zp.z0 + zp.g0 * ds + 0.5 * zp.zpp * ds * ds, zp.g0 + zp.zpp * ds
        k2 = pp.curvature_1_m * sd * sd
        vel = (c * sd, sn * sd, g * sd)
        acc = (c * sdd - sn * k2, sn * sdd + c * k2, zp.zpp * sd * sd + g * sdd)
        if self.yaw_rad is not None:
            return Kinematics((pp.n_m, pp.e_m, z), vel, acc, self.yaw_rad, 0.0, 0.0)
        return Kinematics((pp.n_m, pp.e_m, z), vel, acc, pp.heading_rad, pp.curvature_1_m * sd,
                          pp.dcurvature_1_m2 * sd * sd + pp.curvature_1_m * sdd)


@dataclass(frozen=True)
class Piece:
    """One stretch of the route's time line, `duration_s` long from `t_s` (after t0).

    kind "move": along `run` from arc length s0 at speed v0 changing by dv (cubic smoothstep; dv 0:
    cruise); "dwell": at rest at `at`, the yaw turning from yaw0 by dyaw (quintic smoothstep);
    "climb": at rest horizontally at `at`, the altitude changing by dz (quintic smoothstep).
    `label` names the waypoint the piece belongs to; `corner` is set on a corner's piece."""

    kind: str
    t_s: float
    duration_s: float
    label: str
    run: _Run | None = None
    s0: float = 0.0
    v0: float = 0.0
    dv: float = 0.0
    at: Vec3 = (0.0, 0.0, 0.0)
    yaw0: float = 0.0
    dyaw: float = 0.0
    dz: float = 0.0
    corner: Corner | None = None

    def kin(self, tau: float) -> Kinematics:
        T = self.duration_s
        x = min(max(tau / T, 0.0), 1.0) if T > 0.0 else 1.0
        if self.kind == "move":
            assert self.run is not None
            big_h, h, dh = _cubic(x)
            s = self.s0 + self.v0 * x * T + self.dv * T * big_h
            return self.run.kin(s, self.v0 + self.dv * h, self.dv * dh / T if T > 0.0 else 0.0)
        q, dq, ddq = _quintic(x)
        n, e, d = self.at
        if self.kind == "dwell":
            rate = self.dyaw * dq / T if T > 0.0 else 0.0
            acc = self.dyaw * ddq / (T * T) if T > 0.0 else 0.0
            return Kinematics(self.at, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.yaw0 + self.dyaw * q, rate, acc)
        vz = self.dz * dq / T if T > 0.0 else 0.0
        az = self.dz * ddq / (T * T) if T > 0.0 else 0.0
        return Kinematics((n, e, d + self.dz * q), (0.0, 0.0, vz), (0.0, 0.0, az), self.yaw0, 0.0, 0.0)


class Route:
    """The leader's trajectory along a route (see the module docstring); a `Trajectory`."""

    def __init__(self, pieces: list[Piece], start: Kinematics, end: Kinematics, points: Sequence[RoutePoint],
                 params: RouteParams) -> None:
        self.pieces = tuple(pieces)
        self._starts = [p.t_s for p in pieces]
        self._start, self._end = start, end
        self.points = tuple(points)
        self.params = params
        self.duration_s = pieces[-1].t_s + pieces[-1].duration_s if pieces else 0.0

    @property
    def t0_s(self) -> float:
        return self.params.t0_s

    def kinematics(self, t_s: float) -> Kinematics:
        tau = t_s - self.params.t0_s
        if tau < 0.0 or not self.pieces:
            return self._start
        if tau >= self.duration_s:
            return self._end
        i = max(0, bisect.bisect_right(self._starts, tau) - 1)
        p = self.pieces[i]
        return p.kin(tau - p.t_s)

    def sample(self, t_s: float) -> TrajectorySample:
        k = self.kinematics(t_s)
        return TrajectorySample(k.pos, k.vel, k.acc, k.yaw, k.yaw_rate)

    def lowest_altitude_m(self) -> float:
        """The lowest altitude above home flown (m): a waypoint's (blends stay between their legs)."""
        return min(-p.ned_m[2] for p in self.points)


def _heading(a: Vec3, b: Vec3) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def _hdist(a: Vec3, b: Vec3) -> float:
    return math.hypot(b[0] - a[0], b[1] - a[1])


def _ramp_length(v0: float, v1: float, accel: float) -> float:
    return _CUBIC_PEAK * abs(v1 - v0) / accel * 0.5 * (v0 + v1)


class _Builder:
    def __init__(self, points: Sequence[RoutePoint], params: RouteParams) -> None:
        self.pts = points
        self.p = params
        self.pieces: list[Piece] = []
        self.t = 0.0

    def add(self, piece: Piece) -> None:
        self.pieces.append(piece)
        self.t += piece.duration_s

    def turn_s(self, dyaw: float, speed: float) -> float:
        return _QUINTIC_PEAK * abs(dyaw) * self.p.corner_radius_m / max(speed, 0.1)

    def dwell(self, k: int, yaw0: float, yaw1: float, speed_next: float) -> float:
        """Stop at point k: hold, turning from yaw0 to yaw1 (the shorter way); the yaw after it."""
        dyaw = 0.0 if self.p.yaw_rad is not None else wrap_pi(yaw1 - yaw0)
        T = max(self.pts[k].hold_s, self.turn_s(dyaw, speed_next) if dyaw else 0.0)
        if T > 0.0:
            self.add(Piece("dwell", self.t, T, self.pts[k].label, at=self.pts[k].ned_m, yaw0=yaw0, dyaw=dyaw))
        return yaw0 + dyaw

    def climb(self, k: int, yaw: float) -> None:
        a, b = self.pts[k].ned_m, self.pts[k + 1].ned_m
        dz = b[2] - a[2]
        # At most climb_m_s, and at most accel_m_s2 (the quintic's peak d²/dx² is 10/√3).
        T = max(_QUINTIC_PEAK * abs(dz) / self.p.climb_m_s, math.sqrt(_QUINTIC_ACC_PEAK * abs(dz) / self.p.accel_m_s2))
        if T > 0.0:
            self.add(Piece("climb", self.t, T, self.pts[k + 1].label, at=a, yaw0=yaw, dz=dz))

    def run(self, i: int, j: int, yaw: float) -> float:
        """Points i..j (i < j, all legs horizontal, stops only at i and j) as one run, its headings
        unwrapped from `yaw` (the yaw before it: no 2π jump); returns the heading it ends with."""
        pts, R = self.pts, self.p.corner_radius_m
        ned = [p.ned_m for p in pts[i:j + 1]]
        heads: list[float] = []
        for k in range(len(ned) - 1):
            prev = heads[-1] if heads else yaw
            heads.append(prev + wrap_pi(_heading(ned[k], ned[k + 1]) - prev))
        lens = [_hdist(ned[k], ned[k + 1]) for k in range(len(ned) - 1)]
        corners: list[Corner | None] = [None]
        for k in range(1, len(ned) - 1):
            try:
                corners.append(corner((ned[k][0], ned[k][1]), heads[k - 1], heads[k], R))
            except ValueError as exc:
                raise RouteError(f"{pts[i + k].label}: {exc} (give it a hold time to stop and turn there)") from None
        corners.append(None)
        tangent = [0.0 if c is None else c.tangent_m for c in corners]
        for k in range(len(lens)):
            if tangent[k] + tangent[k + 1] > lens[k] + 1e-9:
                raise RouteError(
                    f"{pts[i + k + 1].label}: the leg to it is {lens[k]:.1f} m, shorter than its corners need "
                    f"({tangent[k] + tangent[k + 1]:.1f} m at corner_radius_m {R:g}): a smaller corner_radius_m, "
                    f"or a hold time at the waypoint to stop there")
        # Collinear interior points blend the altitude over ±half_v (at most R/2, within the straights).
        straight = [lens[k] - tangent[k] - tangent[k + 1] for k in range(len(lens))]
        half_v = [0.0] + [0.0 if corners[k] is not None else min(R / 2.0, 0.45 * straight[k - 1], 0.45 * straight[k])
                          for k in range(1, len(ned) - 1)] + [0.0]
        # Lay out the segments; remember where each waypoint's corner sits along s.
        segs: list[Segment] = []
        s = 0.0
        mid, span = [0.0], [(0.0, 0.0)]
        for k in range(len(lens)):
            th = heads[k]
            n0, e0 = ned[k][0] + tangent[k] * math.cos(th), ned[k][1] + tangent[k] * math.sin(th)
            if straight[k] > 1e-9:
                segs.append(Segment(n0, e0, th, straight[k]))
                s += straight[k]
            c = corners[k + 1]
            if k + 1 < len(lens):
                if c is not None:
                    segs.extend(c.segments)
                    span.append((s, s + c.length_m))
                    mid.append(s + c.length_m / 2.0)
                    s += c.length_m
                else:
                    span.append((s - half_v[k + 1], s + half_v[k + 1]))
                    mid.append(s)
        mid.append(s)
        span.append((s, s))
        path = Path(segs)
        # Altitude: slopes between the waypoints' positions along s, parabolic blends over the spans.
        zs = [p[2] for p in ned]
        slope = [(zs[k + 1] - zs[k]) / (mid[k + 1] - mid[k]) for k in range(len(lens))]
        zp = [_ZPiece(0.0, zs[0], slope[0], 0.0)]
        for k in range(1, len(ned) - 1):
            lo, hi = span[k]
            if hi > lo:
                bend = (slope[k] - slope[k - 1]) / (hi - lo)
                zp.append(_ZPiece(lo, zs[k] + slope[k - 1] * (lo - mid[k]), slope[k - 1], bend))
            zp.append(_ZPiece(hi, zs[k] + slope[k] * (hi - mid[k]), slope[k], 0.0))
        run = _Run(path, zp, self.p.yaw_rad)
        # Speeds: each leg's (climbing no faster than climb_m_s), corners at the lower neighbour's.
        speed = []
        for k in range(len(lens)):
            v = pts[i + k + 1].speed_m_s
            if slope[k] != 0.0:
                v = min(v, self.p.climb_m_s / abs(slope[k]))
            speed.append(v)
        vc = [0.0] + [min(speed[k - 1], speed[k]) for k in range(1, len(ned) - 1)] + [0.0]
        for k in range(len(lens)):
            s_a = span[k][1] if corners[k] is not None else mid[k]
            s_b = span[k + 1][0] if corners[k + 1] is not None else mid[k + 1]
            self._straight(run, s_a, s_b - s_a, vc[k], speed[k], vc[k + 1], pts[i + k + 1].label)
            c = corners[k + 1]
            if c is not None and k + 1 < len(lens):
                self.add(Piece("move", self.t, c.length_m / vc[k + 1], pts[i + k + 1].label, run=run,
                               s0=span[k + 1][0], v0=vc[k + 1], corner=c))
        return heads[-1]

    def _straight(self, run: _Run, s0: float, length: float, v_in: float, v: float, v_out: float, label: str) -> None:
        acc = self.p.accel_m_s2
        if length <= 1e-9:
            return
        lo = max(v_in, v_out)
        if _ramp_length(v_in, v_out, acc) > length + 1e-9:
            raise RouteError(f"{label}: the leg to it is too short to change speed from {v_in:.1f} to {v_out:.1f} m/s "
                             f"at accel_m_s2 {acc:g} ({_ramp_length(v_in, v_out, acc):.1f} m needed, {length:.1f} m "
                             f"straight)")
        if _ramp_length(v_in, v, acc) + _ramp_length(v, v_out, acc) > length:
            hi = v  # the leg is too short to reach its speed: fly it as fast as it allows
            for _ in range(60):
                m = 0.5 * (lo + hi)
                lo, hi = (m, hi) if _ramp_length(v_in, m, acc) + _ramp_length(m, v_out, acc) <= length else (lo, m)
            v = lo
        up, down = _ramp_length(v_in, v, acc), _ramp_length(v, v_out, acc)
        cruise = max(0.0, length - up - down)
        s = s0
        for va, vb, d in ((v_in, v, up), (v, v, cruise), (v, v_out, down)):
            if d <= 1e-9:
                continue
            T = _CUBIC_PEAK * abs(vb - va) / acc if vb != va else d / va
            self.add(Piece("move", self.t, T, label, run=run, s0=s, v0=va, dv=vb - va))
            s += d


def _first_heading(ned: Sequence[Vec3], k: int) -> float | None:
    for a, b in zip(ned[k:], ned[k + 1:], strict=False):
        if _hdist(a, b) >= _VERTICAL_M:
            return _heading(a, b)
    return None


def build_route(points: Sequence[RoutePoint], params: RouteParams) -> Route:
    """The route through `points` (at least two, after dropping repeats) flown as described above."""
    pts: list[RoutePoint] = []
    for p in points:
        if pts and math.dist(p.ned_m, pts[-1].ned_m) < _VERTICAL_M:
            pts[-1] = RoutePoint(pts[-1].ned_m, pts[-1].speed_m_s, pts[-1].hold_s + p.hold_s, pts[-1].label)
        else:
            pts.append(p)
    if len(pts) < 2:
        raise RouteError("the route needs at least two different points")
    for p in pts[1:]:
        if not p.speed_m_s > 0.0:
            raise RouteError(f"{p.label}: speed {p.speed_m_s:g} m/s; it must be > 0")
    ned = [p.ned_m for p in pts]
    b = _Builder(pts, params)
    yaw = params.yaw_rad if params.yaw_rad is not None else (_first_heading(ned, 0) or 0.0)
    start = Kinematics(ned[0], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw, 0.0, 0.0)
    b.dwell(0, yaw, yaw, 1.0)
    k = 0
    while k < len(pts) - 1:
        if _hdist(ned[k], ned[k + 1]) < _VERTICAL_M:
            b.climb(k, yaw)
            k += 1
        else:
            j = k + 1
            while j < len(pts) - 1 and pts[j].hold_s <= 0.0 and _hdist(ned[j], ned[j + 1]) >= _VERTICAL_M:
                j += 1
            end_heading = b.run(k, j, yaw)
            k = j
            if params.yaw_rad is None:
                yaw = end_heading
        nxt = _first_heading(ned, k) if params.yaw_rad is None else None
        if k < len(pts) - 1 or pts[k].hold_s > 0.0:
            yaw = b.dwell(k, yaw, yaw if nxt is None else nxt, pts[min(k + 1, len(pts) - 1)].speed_m_s)
    end = Kinematics(ned[-1], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw, 0.0, 0.0)
    return Route(b.pieces, start, end, pts, params)
