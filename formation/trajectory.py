"""Leader reference trajectories as pure functions of time.

Every trajectory is a frozen dataclass with `sample(t_s) -> TrajectorySample` giving the NED
position (m), velocity (m/s), acceleration (m/s²), yaw (rad, from north, clockwise positive)
and yaw rate (rad/s) with exact analytic derivatives. `t0_s` is the time origin: the motion
starts at `t_s = t0_s` (typically when the formation starts); before it the trajectory holds
its initial pose at rest. Moving trajectories point their yaw along the horizontal path
tangent, so yaw = atan2(v_east, v_north) and the yaw rate is the tangent's turn rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from formation.kinematics import Vec3
from formation.trajectory_sample import Trajectory, TrajectorySample

__all__ = [
    "Circle",
    "External",
    "Hover",
    "Line",
    "SCurve",
    "Trajectory",
    "TrajectoryConfig",
    "TrajectorySample",
    "make_trajectory",
    "resolve_route_file",
]


_ZERO: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Hover:
    """Hold a fixed NED position and yaw."""

    pos_ned_m: Vec3 = (0.0, 0.0, -10.0)
    yaw_rad: float = 0.0
    t0_s: float = 0.0

    def sample(self, t_s: float) -> TrajectorySample:
        return TrajectorySample(self.pos_ned_m, _ZERO, _ZERO, self.yaw_rad, 0.0)


@dataclass(frozen=True)
class External(Hover):
    """``kind = "external"``: the leader flies itself (its own AUTO mission, a pilot, another ground
    station) and the followers follow its estimated state, not this. It is what the formation flies
    only if the gcs has to lead with another vehicle (a failover's successor): hold where that one
    is (the failover re-anchors the trajectory on it, ``flying.Shifted``)."""


@dataclass(frozen=True)
class Line:
    """Constant horizontal velocity `speed_m_s` along `heading_rad` from `start_ned_m`.

    The speed steps from 0 at `t0_s` (no smooth start: use `SCurve` for that).
    """

    start_ned_m: Vec3 = (0.0, 0.0, -10.0)
    heading_rad: float = 0.0
    speed_m_s: float = 1.0
    t0_s: float = 0.0

    def __post_init__(self) -> None:
        if self.speed_m_s < 0.0:
            raise ValueError("speed_m_s must be >= 0 (reverse the heading instead)")

    def sample(self, t_s: float) -> TrajectorySample:
        tau = max(0.0, t_s - self.t0_s)
        moving = t_s >= self.t0_s
        vn = self.speed_m_s * math.cos(self.heading_rad) if moving else 0.0
        ve = self.speed_m_s * math.sin(self.heading_rad) if moving else 0.0
        x0, y0, z0 = self.start_ned_m
        return TrajectorySample((x0 + vn * tau, y0 + ve * tau, z0), (vn, ve, 0.0), _ZERO, self.heading_rad, 0.0)


@dataclass(frozen=True)
class Circle:
    """Constant-speed circle of `radius_m` about `centre_ned_m` (its z is the altitude, NED).

    `phase_rad` is the bearing of the start point seen from the centre; positive `speed_m_s`
    flies clockwise seen from above (bearing increasing), negative counter-clockwise.
    """

    centre_ned_m: Vec3 = (0.0, 0.0, -10.0)
    radius_m: float = 10.0
    speed_m_s: float = 1.0
    phase_rad: float = 0.0
    t0_s: float = 0.0

    def __post_init__(self) -> None:
        if self.radius_m <= 0.0:
            raise ValueError("radius_m must be > 0")

    def sample(self, t_s: float) -> TrajectorySample:
        moving = t_s >= self.t0_s
        tau = max(0.0, t_s - self.t0_s)
        w = self.speed_m_s / self.radius_m  # bearing rate, rad/s
        th = self.phase_rad + w * tau
        c, s = math.cos(th), math.sin(th)
        r = self.radius_m
        cx, cy, cz = self.centre_ned_m
        # Tangent direction is bearing ± 90°, depending on the sense of travel.
        yaw = th + (math.pi / 2 if self.speed_m_s >= 0.0 else -math.pi / 2)
        if not moving:
            return TrajectorySample((cx + r * c, cy + r * s, cz), _ZERO, _ZERO, yaw, 0.0)
        return TrajectorySample(
            (cx + r * c, cy + r * s, cz),
            (-r * w * s, r * w * c, 0.0),
            (-r * w * w * c, -r * w * w * s, 0.0),
            yaw,
            w,
        )


@dataclass(frozen=True)
class SCurve:
    """The paper's S-shaped leader path (Figs 5–6): climb, then one S in the horizontal plane.

    Phase 1 (`climb_s`): vertical climb from `start_ned_m` by `altitude_m` with a quintic
    smoothstep (velocity and acceleration zero at both ends). Phase 2 (until `duration_s`):
    path p(u) = start + length_m·u·h + amplitude_m·sin(2πu)·r for u ∈ [0, 1], with h the unit
    vector along `heading_rad` and r the unit vector to its right. The progression u(τ) has a
    speed profile that ramps up and down over `ramp_s` with a cubic smoothstep, so velocity
    and acceleration are continuous everywhere (C2 path), starting and ending at rest. Yaw
    follows the path tangent and is held at the tangent's end values while climbing/after.

    The defaults reproduce the figures' extent: x ∈ ≈[−3, 22] m, y ∈ ≈[−48, 0] m, 20 m up,
    250 s in total, peak speed ≈ 0.6 m/s.
    """

    start_ned_m: Vec3 = (0.0, 0.0, 0.0)
    altitude_m: float = 20.0
    heading_rad: float = math.radians(-67.5)
    length_m: float = 52.0
    amplitude_m: float = 18.0
    climb_s: float = 20.0
    ramp_s: float = 20.0
    duration_s: float = 250.0
    t0_s: float = 0.0

    def __post_init__(self) -> None:
        if self.climb_s <= 0.0 or self.ramp_s <= 0.0:
            raise ValueError("climb_s and ramp_s must be > 0")
        if self.duration_s - self.climb_s < 2.0 * self.ramp_s:
            raise ValueError("duration_s must leave at least 2·ramp_s after the climb")
        if self.length_m <= 0.0:
            raise ValueError("length_m must be > 0")

    # -- progression u(τ) along the path -------------------------------------------------

    def _progress(self, tau_h: float) -> tuple[float, float, float]:
        """(u, u̇, ü) for τh seconds after the climb; u̇ ∝ ramp-up · cruise · ramp-down."""
        T = self.duration_s - self.climb_s
        a = self.ramp_s
        c = 1.0 / (T - a)  # ∫ speed profile over [0, T] is T − a (each ramp contributes a/2)
        if tau_h <= 0.0:
            return (0.0, 0.0, 0.0)
        if tau_h >= T:
            return (1.0, 0.0, 0.0)
        if tau_h < a:
            x = tau_h / a
            return (c * a * (x**3 - 0.5 * x**4), c * (3 * x * x - 2 * x**3), c * (6 * x - 6 * x * x) / a)
        if tau_h > T - a:
            x = (T - tau_h) / a  # mirror image of the ramp-up
            return (1.0 - c * a * (x**3 - 0.5 * x**4), c * (3 * x * x - 2 * x**3), -c * (6 * x - 6 * x * x) / a)
        return (c * (a / 2.0 + (tau_h - a)), c, 0.0)

    def _path(self, u: float) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """Horizontal offset from start p(u) and its u-derivatives p′(u), p″(u), NED metres."""
        hn, he = math.cos(self.heading_rad), math.sin(self.heading_rad)
        rn, re = -he, hn  # right of the heading
        k = 2.0 * math.pi
        L, A = self.length_m, self.amplitude_m
        s, c = math.sin(k * u), math.cos(k * u)
        f, df, ddf = L * u, L, 0.0
        g, dg, ddg = A * s, A * k * c, -A * k * k * s
        return (
            (f * hn + g * rn, f * he + g * re),
            (df * hn + dg * rn, df * he + dg * re),
            (ddf * hn + ddg * rn, ddf * he + ddg * re),
        )

    def sample(self, t_s: float) -> TrajectorySample:
        tau = t_s - self.t0_s
        x0, y0, z0 = self.start_ned_m
        # Vertical: quintic smoothstep during the climb, then constant altitude.
        if tau <= 0.0:
            z, vz, az = z0, 0.0, 0.0
        elif tau >= self.climb_s:
            z, vz, az = z0 - self.altitude_m, 0.0, 0.0
        else:
            x = tau / self.climb_s
            h = self.altitude_m
            z = z0 - h * (10 * x**3 - 15 * x**4 + 6 * x**5)
            vz = -h * (30 * x**2 - 60 * x**3 + 30 * x**4) / self.climb_s
            az = -h * (60 * x - 180 * x**2 + 120 * x**3) / self.climb_s**2
        u, du, ddu = self._progress(tau - self.climb_s)
        (pn, pe), (d1n, d1e), (d2n, d2e) = self._path(u)
        vn, ve = d1n * du, d1e * du
        an, ae = d2n * du * du + d1n * ddu, d2e * du * du + d1e * ddu
        # Tangent heading from p′(u) (never zero since length_m > 0), so yaw is defined at rest.
        yaw = math.atan2(d1e, d1n)
        yaw_rate = (d1n * d2e - d1e * d2n) / (d1n * d1n + d1e * d1e) * du
        return TrajectorySample((x0 + pn, y0 + pe, z), (vn, ve, vz), (an, ae, az), yaw, yaw_rate)


@dataclass(frozen=True)
class TrajectoryConfig:
    """`[trajectory]` table: `kind` picks the trajectory; only its own parameters may be set.

    Angles are in degrees here (for people editing TOML); the trajectory objects use radians.
    Parameters that `kind` does not use must be left at their defaults.

    kind "waypoints" (formation.route): `waypoints` (NED m about the leader's home, or with
    `frame = "global_relative_alt"` [lat deg, lon deg, m above home]) or `file` (a QGroundControl
    .plan or QGC WPL 110 .waypoints file; relative to the config file), flown at `speed_m_s`
    (horizontal) with corners of `corner_radius_m`, speed changes at `accel_m_s2`, climbs at most
    `climb_m_s`, `yaw` "path" (along the path) or degrees (fixed). Global coordinates are placed
    about the leader's home by formation.scenario (`placed`), which also checks that the fleet can
    fly it (formation.route.feasible).

    kind "external": no parameters. The gcs does not command the leader (no arm, take-off, mode or
    setpoint): it follows the leader's state estimated from its telemetry (formation.leader_estimate),
    wherever its own mission, a pilot or another ground station flies it.
    """

    kind: Literal["hover", "line", "circle", "s_curve", "waypoints", "external"] = "s_curve"
    t0_s: float = 0.0
    start_ned_m: Vec3 = (0.0, 0.0, -5.0)  # hover point / line start / S-curve start (5 m up: never the ground)
    yaw_deg: float = 0.0  # hover
    heading_deg: float = -67.5  # line, s_curve
    speed_m_s: float = 1.0  # line, circle, waypoints
    centre_ned_m: Vec3 = (0.0, 0.0, -10.0)  # circle
    radius_m: float = 10.0  # circle
    phase_deg: float = 0.0  # circle
    altitude_m: float = 20.0  # s_curve climb above start
    length_m: float = 52.0  # s_curve
    amplitude_m: float = 18.0  # s_curve
    climb_s: float = 20.0  # s_curve
    ramp_s: float = 20.0  # s_curve
    duration_s: float = 250.0  # s_curve
    waypoints: tuple[Vec3, ...] = ()  # waypoints: the points, in `frame`
    frame: Literal["local_ned", "global_relative_alt"] = "local_ned"  # waypoints
    file: str | None = None  # waypoints: a .plan / .waypoints file instead of `waypoints`
    corner_radius_m: float = 10.0  # waypoints
    accel_m_s2: float = 1.0  # waypoints: peak acceleration of a speed change (start, stop, new speed)
    climb_m_s: float = 1.5  # waypoints: vertical speed limit
    yaw: Any = "path"  # waypoints: "path" or degrees from north
    min_altitude_m: float = 2.0  # every kind: the lowest the trajectory may go above the leader's home
    # kind "waypoints": the points as given, and once placed about the leader's home the route.
    spec: Any = field(default=None, init=False, repr=False, compare=False)
    route: Any = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        defaults = TrajectoryConfig.__dataclass_fields__
        used = _PARAMS_OF_KIND[self.kind] | {"kind", "t0_s", "min_altitude_m", "spec", "route"}
        for name, f in defaults.items():
            if name not in used and getattr(self, name) != f.default:
                raise ValueError(f"{name} is not a parameter of kind {self.kind!r}")
        if not self.min_altitude_m > 0.0:
            raise ValueError(f"min_altitude_m must be > 0, got {self.min_altitude_m}")
        if self.kind == "waypoints":
            from formation.route.config import route_spec

            object.__setattr__(self, "spec", route_spec(self))
            if self.spec.needs_home:
                return  # placed (and checked) about the leader's home by the scenario
        if self.kind == "external":
            return  # wherever its flyer takes it: nothing to check before take-off
        traj = make_trajectory(self)  # let the trajectory's own checks run at load time
        lowest = traj.lowest_altitude_m() if self.kind == "waypoints" else lowest_altitude_m(traj)
        if lowest < self.min_altitude_m:
            raise ValueError(f"the trajectory goes down to {lowest:.1f} m above home; it must stay at least "
                             f"{self.min_altitude_m:g} m up (NED: down is positive, so start_ned_m z = -5.0 is 5 m up)")


# The file keys read relative to the config file: (table, key).
_FILE_KEYS = (("trajectory", "file"), ("sim", "leader_mission"))


def resolve_route_file(data: Any, source: str) -> Any:
    """The parsed config with a relative ``[trajectory] file`` (and ``[sim] leader_mission``) made
    relative to the config file's directory (as the loaders read it); anything else unchanged."""
    if not isinstance(data, dict) or source.startswith("<"):
        return data
    for table, key in _FILE_KEYS:
        t = data.get(table)
        if not isinstance(t, dict):
            continue
        f = t.get(key)
        if isinstance(f, str) and f and not Path(f).is_absolute():
            data = {**data, table: {**t, key: str(Path(source).parent / f)}}
    return data


MIN_ALTITUDE_M = TrajectoryConfig.min_altitude_m  # the default lowest a trajectory may go above the leader's home
CHECK_HORIZON_S = 600.0  # how much of an endless trajectory the altitude check samples


def lowest_altitude_m(traj: Trajectory) -> float:
    """The trajectory's lowest altitude above home (m; NED down negated), at rest and over its
    first CHECK_HORIZON_S (every trajectory here is monotone in altitude or periodic)."""
    times = [traj.t0_s - 1.0] + [traj.t0_s + 0.5 * k for k in range(int(CHECK_HORIZON_S / 0.5) + 1)]
    return min(-traj.sample(t).pos_ned_m[2] for t in times)


# Which TrajectoryConfig fields each kind reads (strictness: others must stay default).
_PARAMS_OF_KIND: dict[str, frozenset[str]] = {
    "hover": frozenset({"start_ned_m", "yaw_deg"}),
    "line": frozenset({"start_ned_m", "heading_deg", "speed_m_s"}),
    "circle": frozenset({"centre_ned_m", "radius_m", "speed_m_s", "phase_deg"}),
    "s_curve": frozenset(
        {"start_ned_m", "heading_deg", "altitude_m", "length_m", "amplitude_m", "climb_s", "ramp_s", "duration_s"}
    ),
    "waypoints": frozenset(
        {"waypoints", "frame", "file", "speed_m_s", "corner_radius_m", "accel_m_s2", "climb_m_s", "yaw"}
    ),
    "external": frozenset(),
}


def make_trajectory(cfg: TrajectoryConfig) -> Any:
    """Build the trajectory object that `cfg` describes (Hover, Line, Circle, SCurve, External or a
    formation.route Route)."""
    if cfg.kind == "waypoints":
        if cfg.route is not None:
            return cfg.route
        from formation.route.config import build_from_spec

        return build_from_spec(cfg, None)
    if cfg.kind == "external":
        return External(yaw_rad=0.0, t0_s=cfg.t0_s)
    if cfg.kind == "hover":
        return Hover(cfg.start_ned_m, math.radians(cfg.yaw_deg), cfg.t0_s)
    if cfg.kind == "line":
        return Line(cfg.start_ned_m, math.radians(cfg.heading_deg), cfg.speed_m_s, cfg.t0_s)
    if cfg.kind == "circle":
        return Circle(cfg.centre_ned_m, cfg.radius_m, cfg.speed_m_s, math.radians(cfg.phase_deg), cfg.t0_s)
    return SCurve(
        start_ned_m=cfg.start_ned_m,
        altitude_m=cfg.altitude_m,
        heading_rad=math.radians(cfg.heading_deg),
        length_m=cfg.length_m,
        amplitude_m=cfg.amplitude_m,
        climb_s=cfg.climb_s,
        ramp_s=cfg.ramp_s,
        duration_s=cfg.duration_s,
        t0_s=cfg.t0_s,
    )
