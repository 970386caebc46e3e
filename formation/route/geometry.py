"""A route's horizontal path: straight legs joined by clothoid–arc–clothoid corners. Pure.

Frames and units: horizontal NED metres (north, east); a heading θ is from north, clockwise
positive (rad); the unit tangent is u(θ) = (cos θ, sin θ) and n(θ) = (−sin θ, cos θ) is its right
normal, so a positive curvature κ (1/m) turns right (clockwise seen from above): dθ/ds = κ.

A corner at waypoint V between legs of headings θ1 and θ2 (deflection δ, |δ| < π) is flown as
a clothoid whose curvature grows linearly from 0 to ±1/R, a circular arc of radius R, and the
mirror clothoid back to 0: curvature is continuous along the path, so a vehicle flying it at
constant speed v has a continuous acceleration (|a| ≤ v²/R) and a continuous yaw rate (v·κ).
Each clothoid turns θs = min(|δ|/2, THETA_S_MAX) and is 2·R·θs long; a corner of less than
2·THETA_S_MAX is two clothoids meeting at curvature 1/R. The corner starts and ends on the legs
at the tangent length T from V (both sides the same, by symmetry).

Positions on a clothoid are the Fresnel-type integral of u(θ(σ)); it is evaluated by 16-point
Gauss–Legendre quadrature (θ is a quadratic in σ turning at most THETA_S_MAX: the error is float
rounding). Tangent, curvature and its derivative are exact: nothing is differentiated numerically.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["THETA_S_MAX", "Corner", "Path", "PathPoint", "Segment", "corner", "wrap_pi"]

THETA_S_MAX = 0.5  # rad turned by each clothoid (its length is then at most the corner radius)

_GL_X, _GL_W = (tuple(float(v) for v in a) for a in np.polynomial.legendre.leggauss(16))


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class PathPoint:
    """The path at one arc length: position (n, e) m, heading rad, curvature 1/m, dκ/ds 1/m²."""

    n_m: float
    e_m: float
    heading_rad: float
    curvature_1_m: float
    dcurvature_1_m2: float


@dataclass(frozen=True)
class Segment:
    """A piece of constant dκ/ds: a line (κ0 = c = 0), an arc (c = 0) or a clothoid."""

    n0_m: float
    e0_m: float
    heading0_rad: float
    length_m: float
    k0_1_m: float = 0.0  # curvature at the start
    c_1_m2: float = 0.0  # dκ/ds

    def heading(self, s: float) -> float:
        return self.heading0_rad + self.k0_1_m * s + 0.5 * self.c_1_m2 * s * s

    def at(self, s: float) -> PathPoint:
        """The path `s` metres into this segment (0 ≤ s ≤ length_m)."""
        th0, k0, c = self.heading0_rad, self.k0_1_m, self.c_1_m2
        th = th0 + k0 * s + 0.5 * c * s * s
        if c == 0.0 and k0 == 0.0:
            dn, de = s * math.cos(th0), s * math.sin(th0)
        elif c == 0.0:
            dn, de = (math.sin(th) - math.sin(th0)) / k0, (math.cos(th0) - math.cos(th)) / k0
        else:
            h = 0.5 * s
            dn = de = 0.0
            for x, w in zip(_GL_X, _GL_W, strict=True):
                sig = h * (x + 1.0)
                a = th0 + k0 * sig + 0.5 * c * sig * sig
                dn += w * math.cos(a)
                de += w * math.sin(a)
            dn, de = dn * h, de * h
        return PathPoint(self.n0_m + dn, self.e0_m + de, th, k0 + c * s, c)

    def end(self) -> PathPoint:
        return self.at(self.length_m)


@dataclass(frozen=True)
class Corner:
    """The smooth corner at one waypoint: its segments (in order), its tangent length (m, from
    the waypoint back along the incoming leg and forward along the outgoing one), radius, the
    deflection (rad, + right) and the clothoid length."""

    segments: tuple[Segment, ...]
    tangent_m: float
    radius_m: float
    deflection_rad: float
    clothoid_m: float

    @property
    def length_m(self) -> float:
        return sum(g.length_m for g in self.segments)


def _corner_from(n0: float, e0: float, th1: float, radius_m: float, delta: float) -> tuple[Segment, ...]:
    sgn = 1.0 if delta > 0.0 else -1.0
    big = abs(delta)
    ths = min(big / 2.0, THETA_S_MAX)
    ls = 2.0 * radius_m * ths
    k = sgn / radius_m
    segs = [Segment(n0, e0, th1, ls, 0.0, k / ls)]
    arc = radius_m * (big - 2.0 * ths)
    if arc > 1e-9:
        p = segs[-1].end()
        segs.append(Segment(p.n_m, p.e_m, p.heading_rad, arc, k, 0.0))
    p = segs[-1].end()
    segs.append(Segment(p.n_m, p.e_m, p.heading_rad, ls, k, -k / ls))
    return tuple(segs)


def corner(vertex_ne_m: tuple[float, float], heading_in_rad: float, heading_out_rad: float,
           radius_m: float) -> Corner | None:
    """The corner at `vertex_ne_m` from heading_in to heading_out (None: no turn, |δ| < 1e-9).
    ValueError for a reversal (|δ| ≥ 179°: no corner of that radius turns it)."""
    delta = wrap_pi(heading_out_rad - heading_in_rad)
    if abs(delta) < 1e-9:
        return None
    if abs(delta) >= math.radians(179.0):
        raise ValueError("the route turns back on itself")
    local = _corner_from(0.0, 0.0, heading_in_rad, radius_m, delta)
    end = local[-1].end()
    # By symmetry end = T·u1 + T·u2: T from the component along u1 + u2.
    sn = math.cos(heading_in_rad) + math.cos(heading_out_rad)
    se = math.sin(heading_in_rad) + math.sin(heading_out_rad)
    tangent = (end.n_m * sn + end.e_m * se) / (sn * sn + se * se)
    n0 = vertex_ne_m[0] - tangent * math.cos(heading_in_rad)
    e0 = vertex_ne_m[1] - tangent * math.sin(heading_in_rad)
    segs = _corner_from(n0, e0, heading_in_rad, radius_m, delta)
    return Corner(segs, tangent, radius_m, delta, segs[0].length_m)


class Path:
    """Segments laid end to end, looked up by arc length from the path's start (m)."""

    def __init__(self, segments: list[Segment]) -> None:
        if not segments:
            raise ValueError("a path needs at least one segment")
        self.segments = tuple(segments)
        starts = [0.0]
        for g in segments:
            starts.append(starts[-1] + g.length_m)
        self._starts = starts
        self.length_m = starts[-1]

    def at(self, s: float) -> PathPoint:
        s = min(max(s, 0.0), self.length_m)
        i = min(bisect.bisect_right(self._starts, s) - 1, len(self.segments) - 1)
        return self.segments[i].at(s - self._starts[i])
