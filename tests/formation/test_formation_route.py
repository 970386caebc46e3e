"""The route trajectory (formation.route): corner geometry, continuity, speed, corner acceleration
v²/R, arc length, holds, climbs, yaw; and the feasibility rule for the followers' slots."""

from __future__ import annotations

import math

import pytest

from formation.kinematics import wrap_pi
from formation.route.feasible import Limits, _follower, route_problem
from formation.route.geometry import THETA_S_MAX, Path, corner
from formation.route.route import Kinematics, RouteError, RouteParams, RoutePoint, build_route
from formation.shapes import Offset

SQUARE = [(0.0, 0.0, -10.0), (40.0, 0.0, -10.0), (40.0, 40.0, -10.0), (0.0, 40.0, -10.0), (0.0, 0.0, -10.0)]


def route(points=SQUARE, speed=5.0, holds=None, **params):
    holds = holds or {}
    pts = [RoutePoint(p, speed, holds.get(i, 0.0), f"wp{i}") for i, p in enumerate(points)]
    return build_route(pts, RouteParams(**{"corner_radius_m": 10.0, **params}))


def times(r, dt=0.01):
    n = int((r.duration_s + 2.0) / dt)
    return [r.t0_s - 1.0 + i * dt for i in range(n + 1)]


def test_a_corner_leaves_on_the_outgoing_leg_with_continuous_curvature():
    c = corner((10.0, 0.0), 0.0, math.pi / 2, 8.0)
    assert c is not None and c.deflection_rad == pytest.approx(math.pi / 2)
    start, end = c.segments[0].at(0.0), c.segments[-1].end()
    assert (start.n_m, start.e_m) == pytest.approx((10.0 - c.tangent_m, 0.0), abs=1e-9)
    assert (end.n_m, end.e_m) == pytest.approx((10.0, c.tangent_m), abs=1e-9)  # on the outgoing leg, T from V
    assert end.heading_rad == pytest.approx(math.pi / 2, abs=1e-12)
    assert start.curvature_1_m == 0.0 and end.curvature_1_m == pytest.approx(0.0, abs=1e-12)
    for a, b in zip(c.segments, c.segments[1:], strict=False):  # joins: same point, heading, curvature
        pa, pb = a.end(), b.at(0.0)
        assert (pa.n_m, pa.e_m, pa.heading_rad, pa.curvature_1_m) == pytest.approx(
            (pb.n_m, pb.e_m, pb.heading_rad, pb.curvature_1_m), abs=1e-9)
    assert max(g.end().curvature_1_m for g in c.segments[:-1]) == pytest.approx(1.0 / 8.0)
    # Its length: two clothoids of 2·R·θs and the arc between.
    assert c.length_m == pytest.approx(2 * 2 * 8.0 * THETA_S_MAX + 8.0 * (math.pi / 2 - 2 * THETA_S_MAX))


def test_a_clothoid_position_is_the_integral_of_its_heading():
    c = corner((0.0, 0.0), 0.3, -0.9, 5.0)
    g = c.segments[0]
    n = 20000
    h = g.length_m / n
    pn = sum(math.cos(g.heading((i + 0.5) * h)) for i in range(n)) * h  # midpoint rule
    pe = sum(math.sin(g.heading((i + 0.5) * h)) for i in range(n)) * h
    p = g.end()
    assert (p.n_m - g.n0_m, p.e_m - g.e0_m) == pytest.approx((pn, pe), abs=1e-7)


def test_velocity_acceleration_and_yaw_rate_are_the_derivatives_and_continuous():
    # Twice round the square, a hold on the way: the yaw passes ±π and turns 4π in all.
    r = route(SQUARE + SQUARE[1:], 5.0, holds={2: 3.0})
    dt = 1e-4
    top_a = 0.0
    for t in times(r, 0.05):
        a, b = r.sample(t), r.sample(t + dt)
        for i in range(3):
            assert (b.pos_ned_m[i] - a.pos_ned_m[i]) / dt == pytest.approx(
                0.5 * (a.vel_ned_m_s[i] + b.vel_ned_m_s[i]), abs=1e-6), t
            assert (b.vel_ned_m_s[i] - a.vel_ned_m_s[i]) / dt == pytest.approx(
                0.5 * (a.acc_ned_m_s2[i] + b.acc_ned_m_s2[i]), abs=2e-3), t
        assert abs(b.yaw_rad - a.yaw_rad) < 0.01, t  # no 2π jumps: the yaw is continuous, unwrapped
        assert wrap_pi(b.yaw_rad - a.yaw_rad) / dt == pytest.approx(
            0.5 * (a.yaw_rate_rad_s + b.yaw_rate_rad_s), abs=2e-3), t
        top_a = max(top_a, math.hypot(*a.acc_ned_m_s2[:2]))
    assert top_a <= 5.0**2 / 10.0 + 1e-9  # bounded: at most v²/R
    # Continuous velocity at every piece boundary (acceleration too: the ramps and corners meet at 0 or v²κ).
    for p in r.pieces[1:]:
        t = r.t0_s + p.t_s
        a, b = r.sample(t - 1e-9), r.sample(t + 1e-9)
        assert math.dist(a.vel_ned_m_s, b.vel_ned_m_s) < 1e-6
        assert math.dist(a.pos_ned_m, b.pos_ned_m) < 1e-6


def test_the_speed_is_speed_m_s_on_the_legs_and_round_the_corners_and_the_corner_pulls_v2_over_r():
    r = route(SQUARE, 4.0, corner_radius_m=12.0)
    corners = [p for p in r.pieces if p.corner is not None]
    assert len(corners) == 3
    for p in corners:
        for x in (0.0, 0.3, 0.5, 0.8, 1.0):
            s = r.sample(r.t0_s + p.t_s + x * p.duration_s)
            assert math.hypot(*s.vel_ned_m_s[:2]) == pytest.approx(4.0, abs=1e-9)
        mid = r.sample(r.t0_s + p.t_s + 0.5 * p.duration_s)  # on the arc
        assert math.hypot(*mid.acc_ned_m_s2[:2]) == pytest.approx(4.0**2 / 12.0, rel=1e-9)
        assert mid.yaw_rate_rad_s == pytest.approx(4.0 / 12.0, rel=1e-9)  # turning right (clockwise)
    cruise = [p for p in r.pieces if p.kind == "move" and p.corner is None and p.dv == 0.0]
    for p in cruise:
        s = r.sample(r.t0_s + p.t_s + 0.5 * p.duration_s)
        assert math.hypot(*s.vel_ned_m_s[:2]) == pytest.approx(4.0) and s.acc_ned_m_s2 == pytest.approx((0, 0, 0))


def test_the_arc_length_flown_is_the_legs_less_what_the_corners_cut():
    r = route(SQUARE, 5.0)
    c = corner((40.0, 0.0), 0.0, math.pi / 2, 10.0)
    assert c is not None
    expected = 4 * 40.0 - 3 * (2 * c.tangent_m - c.length_m)
    dt = 0.004
    flown = sum(math.hypot(*r.sample(t).vel_ned_m_s[:2]) * dt for t in
                (r.t0_s + (i + 0.5) * dt for i in range(int(r.duration_s / dt) + 1)))
    assert flown == pytest.approx(expected, abs=0.02)
    assert r.sample(r.t0_s + r.duration_s + 5).pos_ned_m == pytest.approx(SQUARE[-1], abs=1e-9)
    assert r.sample(r.t0_s - 5).pos_ned_m == pytest.approx(SQUARE[0], abs=1e-9)
    assert r.sample(r.t0_s - 5).vel_ned_m_s == (0.0, 0.0, 0.0)


def test_a_hold_stops_at_the_waypoint_and_turns_there():
    r = route(SQUARE, 5.0, holds={2: 6.0})
    dwell = [p for p in r.pieces if p.kind == "dwell"]
    assert len(dwell) == 1 and dwell[0].duration_s >= 6.0 and dwell[0].label == "wp2"
    for x in (0.0, 0.5, 1.0):
        s = r.sample(r.t0_s + dwell[0].t_s + x * dwell[0].duration_s)
        assert s.pos_ned_m == pytest.approx(SQUARE[2]) and s.vel_ned_m_s == (0.0, 0.0, 0.0)
    before = r.sample(r.t0_s + dwell[0].t_s)
    after = r.sample(r.t0_s + dwell[0].t_s + dwell[0].duration_s)
    assert before.yaw_rad == pytest.approx(math.pi / 2, abs=1e-9)  # arrived heading east (it stopped: no corner)
    assert wrap_pi(after.yaw_rad - math.pi) == pytest.approx(0.0, abs=1e-9)  # leaves heading south


def test_a_fixed_yaw_never_turns():
    r = route(SQUARE, 5.0, yaw_rad=math.radians(30.0))
    for t in times(r, 0.5):
        s = r.sample(t)
        assert s.yaw_rad == pytest.approx(math.radians(30.0)) and s.yaw_rate_rad_s == 0.0


def test_climbs_keep_within_climb_m_s_and_a_vertical_leg_climbs_in_place():
    pts = [(0.0, 0.0, -5.0), (0.0, 0.0, -15.0), (30.0, 0.0, -25.0), (60.0, 0.0, -25.0)]
    r = route(pts, 5.0, climb_m_s=1.5)
    climb = [p for p in r.pieces if p.kind == "climb"]
    assert len(climb) == 1
    top = max(abs(r.sample(t).vel_ned_m_s[2]) for t in times(r, 0.02))
    assert top <= 1.5 + 1e-9 and top > 1.4
    mid = r.sample(r.t0_s + climb[0].t_s + 0.5 * climb[0].duration_s)
    assert mid.pos_ned_m[:2] == pytest.approx((0.0, 0.0)) and mid.pos_ned_m[2] == pytest.approx(-10.0)
    assert max(abs(r.sample(t).acc_ned_m_s2[2]) for t in times(r, 0.02)) > 0.0
    short = route([(0.0, 0.0, -5.0), (0.0, 0.0, -6.0), (30.0, 0.0, -6.0)], 5.0, climb_m_s=1.5, accel_m_s2=0.5)
    assert max(abs(short.sample(t).acc_ned_m_s2[2]) for t in times(short, 0.005)) <= 0.5 + 1e-6  # a 1 m climb
    # The sloped leg (10 m up over 30 m) is flown at 4.5 m/s so that it climbs at 1.5 m/s.
    assert min(r.sample(t).pos_ned_m[2] for t in times(r, 0.1)) >= -25.0 - 1e-9


def test_routes_that_cannot_be_laid_out_name_the_waypoint():
    with pytest.raises(RouteError, match=r"wp2: the leg to it is 8\.0 m, shorter than its corners need"):
        route([(0, 0, -10), (40, 0, -10), (40, 8, -10), (0, 8, -10)], 5.0)
    with pytest.raises(RouteError, match="wp1: the route turns back on itself"):
        route([(0, 0, -10), (40, 0, -10), (0, 0, -10)], 5.0)
    with pytest.raises(RouteError, match="at least two different points"):
        route([(0, 0, -10), (0, 0, -10)], 5.0)
    # A reversal with a hold is a stop and a turn on the spot.
    assert route([(0, 0, -10), (40, 0, -10), (0, 0, -10)], 5.0, holds={1: 1.0}).duration_s > 0


def test_a_follower_on_the_outside_of_a_corner_flies_the_bigger_radius():
    R, v = 10.0, 4.0
    arc = Kinematics((0, 0, 0), (v, 0.0, 0.0), (0.0, v * v / R, 0.0), 0.0, v / R, 0.0)  # turning right, heading N
    for dx, dy in ((0.0, -5.0), (0.0, 5.0), (-5.0, -5.0), (3.0, 2.0)):
        speed, acc = _follower(arc, Offset(dx, dy))
        rf = math.hypot(dx, R - dy)
        assert speed == pytest.approx(v * rf / R) and acc == pytest.approx(v * v * rf / R**2)


LIMITS = Limits(2.5, "WPNAV_ACCEL 250 cm/s², ArduCopter's default", 5.0, 5.0, 2.0)


def test_a_corner_too_tight_for_the_outside_follower_is_refused_with_a_radius_that_works():
    big = [(2.5 * n, 2.5 * e, d) for n, e, d in SQUARE]  # 100 m legs
    r = route(big, 3.0)
    slots = {2: Offset(-5.0, 5.0), 3: Offset(-5.0, -5.0)}
    assert route_problem(r, slots, LIMITS) is None
    wide = {2: Offset(-5.0, 15.0), 3: Offset(-5.0, -15.0)}
    msg = route_problem(r, wide, LIMITS)
    assert msg is not None and msg.startswith("wp1: the corner (90° right, radius 10 m at 3.00 m/s) is too tight")
    assert "a follower in slot (-5, -15 m) needs 2.85 m/s², above the followers' acceleration limit 2.5 m/s² " \
           "(WPNAV_ACCEL 250 cm/s², ArduCopter's default) and flies at" in msg
    radius = float(msg.split("corner_radius_m ≥ ")[1])
    assert route_problem(route(big, 3.0, corner_radius_m=radius + 0.1), wide, LIMITS) is None
    assert route_problem(route(big, 3.0, corner_radius_m=radius - 0.5), wide, LIMITS) is not None
    speed = float(msg.split("would fly at ")[1].split(" m/s")[0])
    assert route_problem(route(big, speed - 0.01), wide, LIMITS) is None
    assert route_problem(route(big, speed + 0.05), wide, LIMITS) is not None
    # With a fixed yaw the slots do not swing: every vehicle needs the leader's v²/R only.
    assert route_problem(route(big, 3.0, yaw_rad=0.0), wide, LIMITS) is None
    # The leader alone: v²/R against the limit.
    msg = route_problem(route(big, 5.0, corner_radius_m=8.0), {}, LIMITS)
    assert msg is not None and "the leader needs 3.1" in msg and "corner_radius_m ≥ 10.0" in msg


def test_a_climb_too_sharp_for_the_vertical_limit_is_refused():
    steep = [(0, 0, -10), (30, 0, -10), (60, 0, -25), (90, 0, -25)]  # 15 m up over 30 m, collinear
    lim = Limits(2.5, "", 5.0, 5.0, 2.0, 1.0, "WPNAV_ACCEL_Z 100 cm/s², ArduCopter's default")
    msg = route_problem(route(steep, 5.0, climb_m_s=5.0), {}, lim)
    assert msg is not None and msg.startswith("wp1: the altitude change there needs ")
    assert "above the vertical acceleration limit 1 m/s² (WPNAV_ACCEL_Z 100 cm/s², ArduCopter's default)" in msg
    assert route_problem(route(steep, 4.0, climb_m_s=5.0), {}, lim) is None  # 0.8 m/s²


def test_a_leg_at_or_below_the_ground_is_refused():
    low = [(0, 0, -10), (40, 0, 0.0), (80, 0, -10)]
    assert route_problem(route(low, 3.0), {}, LIMITS) == ("wp1: 0.0 m above the leader's home: the route goes "
                                                           "below the ground")
    msg = route_problem(route([(0, 0, -10), (40, 0, -1.5)], 3.0), {}, LIMITS)
    assert msg == "wp1: 1.5 m above the leader's home, below trajectory.min_altitude_m 2"


def test_path_lookup_clamps_to_its_ends():
    p = Path(list(corner((5.0, 0.0), 0.0, 1.0, 3.0).segments))  # type: ignore[union-attr]
    assert p.at(-1.0) == p.at(0.0) and p.at(p.length_m + 1.0) == p.at(p.length_m)


def test_the_acceleration_limits_are_the_autopilots_parameters_in_their_units():
    from formation.route.feasible import fleet_limits, lowest

    ap = fleet_limits({}, "ardupilot", 3.0, 5.0, 2.0)
    assert (ap.accel_m_s2, ap.accel_source) == (2.5, "WPNAV_ACCEL 250 cm/s², ArduCopter's default")
    assert (ap.accel_z_m_s2, ap.accel_z_source) == (1.0, "WPNAV_ACCEL_Z 100 cm/s², ArduCopter's default")
    assert fleet_limits({"WPNAV_ACCEL": 350.0}, "ardupilot", 3.0, 5.0, 2.0).accel_m_s2 == pytest.approx(3.5)
    px4 = fleet_limits({"MPC_ACC_HOR": 4.0}, "px4", 3.0, 5.0, 2.0, "vehicle 3's params")
    assert (px4.accel_m_s2, px4.accel_source) == (4.0, "MPC_ACC_HOR 4 m/s², vehicle 3's params")
    assert px4.accel_z_m_s2 == 3.0 and "PX4's default" in px4.accel_z_source
    fleet = lowest([px4, ap])
    assert (fleet.accel_m_s2, fleet.accel_z_m_s2) == (2.5, 1.0)
