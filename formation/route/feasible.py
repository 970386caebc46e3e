"""Can the fleet fly this route? Checked before take-off; the answer names the waypoint and the limit.

The rule for a corner. With yaw along the path the formation turns with the leader: a follower
in slot (dx forward, dy right) of a leader flying a circle of radius R at speed v about a centre
on its right (a right turn) is at hypot(dx, R − dy) from that centre (a left turn: hypot(dx, R + dy)),
so it flies a circle of radius R_f = hypot(dx, R ∓ dy) at speed v·R_f/R with a centripetal
acceleration v²·R_f/R²: a follower on the outside of a corner (dy < 0 in a right turn) needs more
than the leader's v²/R, one on the inside less. In the clothoids that lead into and out of the arc
the turn rate changes, which adds the tangential v²·(dκ/ds)·|slot|. Both are evaluated exactly
(formation.route.geometry) along every corner and every turn on the spot at a stop (the whole
formation swinging about the leader), for the leader (slot 0, 0) and every follower:

- the horizontal acceleration must not exceed the followers' acceleration limit: the vehicles'
  own (ArduPilot WPNAV_ACCEL, PX4 MPC_ACC_HOR from ``[fleet.params]`` or a vehicle's ``params``, the
  fleet's lowest, as any follower may fly any slot; else the autopilot's default: 2.5 and 3 m/s²) —
  a vehicle's velocity controller cannot turn harder, and the law then lags;
- the speed must not exceed ``[formation.law] max_speed_m_s`` (a follower's setpoints are clipped
  there) and the leader's legs ``[leader] max_speed_m_s``.

With a fixed yaw the slots do not rotate: every vehicle flies the leader's path shifted, v²/R.
A corner's acceleration scales as v² (its shape is fixed), so the message says the speed at which
it would fly, and the smallest corner_radius_m that would.

Also: every waypoint at least ``min_altitude_m`` above the leader's home (a leg at or below the
ground is refused; a leg's altitude lies between its ends'), a speed change's accel_m_s2 within
the acceleration limit, and the vertical acceleration of the altitude changes (blended over the
corners, or a vertical leg) within the vertical limit (WPNAV_ACCEL_Z, default 1 m/s²; PX4
MPC_ACC_DOWN_MAX, default 3 m/s²).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

from formation.route.geometry import Corner, corner
from formation.route.route import Kinematics, Piece, Route
from formation.shapes import Offset

__all__ = ["Limits", "fleet_limits", "lowest", "route_problem"]

# The autopilots' documented defaults, used when [fleet.params] does not set the limit.
ARDUPILOT_ACCEL = ("WPNAV_ACCEL", 250.0, 0.01, "cm/s²")
PX4_ACCEL = ("MPC_ACC_HOR", 3.0, 1.0, "m/s²")
ARDUPILOT_ACCEL_Z = ("WPNAV_ACCEL_Z", 100.0, 0.01, "cm/s²")
PX4_ACCEL_Z = ("MPC_ACC_DOWN_MAX", 3.0, 1.0, "m/s²")  # the lower of PX4's up (4) and down (3) limits
_SAMPLES = 48  # points per corner segment / stop turn


@dataclass(frozen=True)
class Limits:
    accel_m_s2: float
    accel_source: str  # how messages name it, e.g. "WPNAV_ACCEL 250 cm/s², ArduCopter's default"
    follower_speed_m_s: float
    leader_speed_m_s: float
    min_altitude_m: float
    accel_z_m_s2: float = math.inf
    accel_z_source: str = ""


def _limit(params: Mapping[str, float], which: tuple[str, float, float, str], default_is: str,
           set_in: str) -> tuple[float, str]:
    name, default, scale, unit = which
    value = params.get(name)
    v = default if value is None else float(value)
    return v * scale, f"{name} {v:g} {unit}, {set_in if value is not None else default_is}"


def fleet_limits(params: Mapping[str, float], autopilot: str, follower_speed_m_s: float, leader_speed_m_s: float,
                 min_altitude_m: float, set_in: str = "[fleet.params]") -> Limits:
    """The limits of a vehicle with these parameter overrides (`set_in` names where they were set)."""
    px4 = autopilot == "px4"
    default_is = "PX4's default" if px4 else "ArduCopter's default"
    acc, acc_src = _limit(params, PX4_ACCEL if px4 else ARDUPILOT_ACCEL, default_is, set_in)
    acc_z, acc_z_src = _limit(params, PX4_ACCEL_Z if px4 else ARDUPILOT_ACCEL_Z, default_is, set_in)
    return Limits(acc, acc_src, follower_speed_m_s, leader_speed_m_s, min_altitude_m, acc_z, acc_z_src)


def lowest(limits: list[Limits]) -> Limits:
    """The fleet's limits: each the lowest of its vehicles'."""
    h = min(limits, key=lambda lim: lim.accel_m_s2)
    z = min(limits, key=lambda lim: lim.accel_z_m_s2)
    return replace(h, accel_z_m_s2=z.accel_z_m_s2, accel_z_source=z.accel_z_source)


def _follower(k: Kinematics, o: Offset) -> tuple[float, float]:
    """(horizontal speed m/s, horizontal acceleration m/s²) of slot `o` when the leader is at `k`."""
    c, s = math.cos(k.yaw), math.sin(k.yaw)
    rn, re = o.dx_m * c - o.dy_m * s, o.dx_m * s + o.dy_m * c  # the slot in NED
    jn, je = -re, rn  # d(slot)/dψ
    w, wd = k.yaw_rate, k.yaw_acc
    vn, ve = k.vel[0] + w * jn, k.vel[1] + w * je
    an, ae = k.acc[0] + wd * jn - w * w * rn, k.acc[1] + wd * je - w * w * re
    return math.hypot(vn, ve), math.hypot(an, ae)


def _corner_peak(c: Corner, v: float, o: Offset, path_yaw: bool) -> tuple[float, float]:
    """Peak (speed, acceleration) of slot `o` round corner `c` flown at `v`."""
    top_v = top_a = 0.0
    for g in c.segments:
        for i in range(_SAMPLES + 1):
            p = g.at(g.length_m * i / _SAMPLES)
            ch, sh = math.cos(p.heading_rad), math.sin(p.heading_rad)
            k2 = p.curvature_1_m * v * v
            yaw_rate, yaw_acc = (p.curvature_1_m * v, p.dcurvature_1_m2 * v * v) if path_yaw else (0.0, 0.0)
            k = Kinematics((p.n_m, p.e_m, 0.0), (ch * v, sh * v, 0.0), (-sh * k2, ch * k2, 0.0),
                           p.heading_rad, yaw_rate, yaw_acc)
            sp, ac = _follower(k, o)
            top_v, top_a = max(top_v, sp), max(top_a, ac)
    return top_v, top_a


def _turn_peak(p: Piece, o: Offset) -> tuple[float, float]:
    peaks = [_follower(p.kin(p.duration_s * i / _SAMPLES), o) for i in range(_SAMPLES + 1)]
    return max(x[0] for x in peaks), max(x[1] for x in peaks)


def _slot_text(sysid: int | None, o: Offset) -> str:
    # Any follower may fly any slot (assign_slots = "optimal"): the slot is what is named.
    return "the leader" if sysid is None else f"a follower in slot ({o.dx_m:g}, {o.dy_m:g} m)"


def _radius_needed(c: Corner, v: float, o: Offset, path_yaw: bool, lim: Limits, speed_limit: float) -> float | None:
    """The smallest corner radius at which slot `o` flies corner `c` at `v` within the limits."""
    def ok(r: float) -> bool:
        cc = corner((0.0, 0.0), 0.0, c.deflection_rad, r)
        assert cc is not None
        sp, ac = _corner_peak(cc, v, o, path_yaw)
        return ac <= lim.accel_m_s2 and sp <= speed_limit

    lo, hi = c.radius_m, c.radius_m * 2.0
    while not ok(hi):
        lo, hi = hi, hi * 2.0
        if hi > 1e4:
            return None
    for _ in range(30):
        m = 0.5 * (lo + hi)
        lo, hi = (lo, m) if ok(m) else (m, hi)
    return hi


def route_problem(route: Route, offsets: Mapping[int, Offset], lim: Limits) -> str | None:
    """Why the fleet cannot fly `route` with these slots and limits (None: it can)."""
    for p in route.points:
        alt = -p.ned_m[2]
        if abs(alt) < 1e-3:  # on the ground (a planner's 0 m, through the geodesy: ±1e-10)
            alt = 0.0
        if alt <= 0.0:
            return f"{p.label}: {alt:.1f} m above the leader's home: the route goes below the ground"
        if alt < lim.min_altitude_m:
            return (f"{p.label}: {alt:.1f} m above the leader's home, below trajectory.min_altitude_m "
                    f"{lim.min_altitude_m:g}")
    for p in route.points[1:]:
        if p.speed_m_s > lim.leader_speed_m_s:
            return (f"{p.label}: the leg to it is flown at {p.speed_m_s:g} m/s, above leader.max_speed_m_s "
                    f"{lim.leader_speed_m_s:g}")
    if route.params.accel_m_s2 > lim.accel_m_s2:
        return (f"trajectory.accel_m_s2 {route.params.accel_m_s2:g} is above the followers' acceleration limit "
                f"{lim.accel_m_s2:g} m/s² ({lim.accel_source})")
    for piece in route.pieces:
        if piece.kind == "dwell":
            continue
        az = max(abs(piece.kin(piece.duration_s * i / 16).acc[2]) for i in range(17))
        if az > lim.accel_z_m_s2 + 1e-9:
            return (f"{piece.label}: the altitude change there needs {az:.2f} m/s² vertically, above the vertical "
                    f"acceleration limit {lim.accel_z_m_s2:g} m/s² ({lim.accel_z_source}): a gentler climb, a longer "
                    f"leg or a lower speed")
    path_yaw = route.params.yaw_rad is None
    slots: list[tuple[int | None, Offset]] = [(None, Offset(0.0, 0.0)), *offsets.items()]
    for piece in route.pieces:
        c = piece.corner
        if piece.kind == "move" and c is not None:
            v = piece.v0
            for sysid, o in slots:
                sp, ac = _corner_peak(c, v, o, path_yaw)
                speed_limit = lim.follower_speed_m_s if sysid is not None else math.inf  # the leader's: its legs'
                if ac <= lim.accel_m_s2 and sp <= speed_limit:
                    continue
                v_ok = v * min(math.sqrt(lim.accel_m_s2 / ac), speed_limit / sp)
                r = _radius_needed(c, v, o, path_yaw, lim, speed_limit)
                turn = "right" if c.deflection_rad > 0 else "left"
                over = []
                if ac > lim.accel_m_s2:
                    over.append(f"needs {ac:.2f} m/s², above the followers' acceleration limit {lim.accel_m_s2:g} "
                                f"m/s² ({lim.accel_source})")
                if sysid is not None and sp > lim.follower_speed_m_s:
                    over.append(f"flies at {sp:.2f} m/s, above formation.law.max_speed_m_s {lim.follower_speed_m_s:g}")
                need = " and ".join(over)
                fix = f"corner_radius_m ≥ {r:.1f}" if r is not None else "a hold time there (stop and turn)"
                return (f"{piece.label}: the corner ({math.degrees(abs(c.deflection_rad)):.0f}° {turn}, radius "
                        f"{c.radius_m:g} m at {v:.2f} m/s) is too tight: {_slot_text(sysid, o)} {need}; it would "
                        f"fly at {v_ok:.2f} m/s or with {fix}")
        elif piece.kind == "dwell" and piece.dyaw:
            for sysid, o in slots[1:]:
                sp, ac = _turn_peak(piece, o)
                if ac > lim.accel_m_s2 or sp > lim.follower_speed_m_s:
                    return (f"{piece.label}: turning {math.degrees(abs(piece.dyaw)):.0f}° on the spot in "
                            f"{piece.duration_s:.1f} s swings {_slot_text(sysid, o)} at {sp:.2f} m/s, "
                            f"{ac:.2f} m/s² (limits {lim.follower_speed_m_s:g} m/s, {lim.accel_m_s2:g} m/s², "
                            f"{lim.accel_source}): a longer hold time there")
    return None
