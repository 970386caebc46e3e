"""The safety filter (formation.safety) against analytic cases, and a property: vehicles flying
the filtered setpoints (acceleration-limited velocity tracking) never get inside the radius."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation.safety import FleetState, SafetyParams, barrier_slack_m_s, filter_velocities
from formation.safety.barrier import alpha

A = 2.5  # m/s², every vehicle's acceleration limit here
V = 3.0  # m/s, horizontal speed limit


def fleet(pos, vel, desired, commanded=None, max_speed=V):
    n = len(pos)
    return FleetState(np.array(pos, float), np.array(vel, float), np.array(desired, float),
                      np.ones(n, bool) if commanded is None else np.array(commanded, bool),
                      np.full(n, float(max_speed)), np.full(n, 1.0), np.full(n, A))


DEFAULT = SafetyParams()


def allowed_closing(d_m, accel_m_s2, p=DEFAULT):
    """The closing speed the barrier allows at distance ``d_m`` with relative braking ``accel_m_s2``."""
    return float(alpha(np.array([d_m - p.radius_m]), np.array([p.brake_fraction * accel_m_s2]), p.gamma_per_s)[0])


PLAIN = SafetyParams(sidestep=0.0, reach_s=10.0)  # no tie-break, any velocity reachable: the barrier alone


def test_head_on_both_slow_by_half_the_excess():
    """Two vehicles 6 m apart on a line, each asked for 3 m/s at the other (at rest now): the
    closing speed is cut to the barrier's, half from each; nothing sideways, nothing vertical."""
    s = fleet([[0, 0, -5], [0, 6, -5]], [[0, 0, 0], [0, 0, 0]], [[0, 3, 0], [0, -3, 0]])
    out = filter_velocities(s, PLAIN)
    allowed = allowed_closing(6.0, 2 * A) - PLAIN.margin_m_s
    assert out.solved and out.changed.all() and not out.braked.any()
    assert out.velocity_m_s[0, 1] == pytest.approx(allowed / 2, abs=1e-3)
    assert out.velocity_m_s[1, 1] == pytest.approx(-allowed / 2, abs=1e-3)
    assert np.abs(out.velocity_m_s[:, [0, 2]]).max() < 1e-4


def test_head_on_tie_break_turns_both_the_same_way_round():
    """With the tie-break, the pair also steps sideways, in opposite directions (a roundabout):
    a perfectly aligned head-on meeting does not end face to face at the radius."""
    s = fleet([[0, 0, -5], [0, 6, -5]], [[0, 0, 0], [0, 0, 0]], [[0, 3, 0], [0, -3, 0]])
    out = filter_velocities(s, SafetyParams())
    side = out.velocity_m_s[:, 0]
    assert side[0] * side[1] < 0 and abs(side[0]) > 0.1
    assert (barrier_slack_m_s(s, out.velocity_m_s, SafetyParams()) >= -1e-3).all()


def test_overtaking_the_faster_slows_the_slower_speeds_up():
    s = fleet([[0, 0, -5], [4, 0, -5]], [[0, 0, 0], [0, 0, 0]], [[3, 0, 0], [1, 0, 0]])
    out = filter_velocities(s, PLAIN)
    allowed = allowed_closing(4.0, 2 * A) - PLAIN.margin_m_s
    excess = 2.0 - allowed
    assert excess > 0
    assert out.velocity_m_s[0, 0] == pytest.approx(3.0 - excess / 2, abs=1e-3)
    assert out.velocity_m_s[1, 0] == pytest.approx(1.0 + excess / 2, abs=1e-3)


def test_an_uncommanded_vehicle_is_an_obstacle_flying_its_velocity():
    """A vehicle the gcs does not command (a failsafe landing, a leader flown by someone else)
    is never changed and brakes for nobody: the commanded one does all the avoiding, with its
    own braking only, against the obstacle's MEASURED velocity (its 'desired' row is ignored)."""
    s = fleet([[0, 0, -5], [5, 0, -5]], [[0, 0, 0], [-1, 0, 0]], [[3, 0, 0], [9, 9, 9]], commanded=[True, False])
    out = filter_velocities(s, PLAIN)
    ahead = 5.0 - 1.0 * PLAIN.lookahead_s  # the obstacle half a second on
    allowed = allowed_closing(ahead, A) - PLAIN.margin_m_s
    assert not out.changed[1] and (out.velocity_m_s[1] == s.desired_m_s[1]).all()
    assert out.velocity_m_s[0, 0] == pytest.approx(allowed - 1.0, abs=1e-3)


def test_a_stationary_obstacle_is_approached_no_faster_than_it_can_be_braked_for():
    s = fleet([[0, 0, -5], [5, 0, -5]], [[0, 0, 0], [0, 0, 0]], [[3, 0, 0], [0, 0, 0]], commanded=[True, False])
    out = filter_velocities(s, PLAIN)
    assert out.velocity_m_s[0, 0] == pytest.approx(allowed_closing(5.0, A) - PLAIN.margin_m_s, abs=1e-3)
    assert out.velocity_m_s[0, 0] < 3.0


def test_a_vehicle_is_asked_only_for_what_it_can_reach_soon():
    """Flying 3 m/s north at an obstacle 6 m ahead, the barrier's speed is within reach: asked
    for it. At 4 m it would take a reversal no acceleration limit allows within reach_s: the
    filter does not pretend, it brakes (zero velocity)."""
    p = SafetyParams(sidestep=0.0)
    far = fleet([[0, 0, -5], [6, 0, -5]], [[3, 0, 0], [0, 0, 0]], [[3, 0, 0], [0, 0, 0]], commanded=[True, False])
    out = filter_velocities(far, p)
    ahead = 6.0 - 3.0 * p.lookahead_s
    assert out.velocity_m_s[0, 0] == pytest.approx(allowed_closing(ahead, A) - p.margin_m_s, abs=1e-3)
    assert out.velocity_m_s[0, 0] >= 3.0 - A * p.reach_s and not out.braked[0]
    near = fleet([[0, 0, -5], [4, 0, -5]], [[3, 0, 0], [0, 0, 0]], [[3, 0, 0], [0, 0, 0]], commanded=[True, False])
    out = filter_velocities(near, p)
    assert out.braked[0] and (out.velocity_m_s[0] == 0.0).all()


def test_infeasible_crowding_brakes_the_vehicles_involved():
    """Three vehicles inside the radius of each other that may fly only 1 cm/s cannot open as
    fast as the barrier asks: no QP answer, so the involved vehicles brake (zero); a vehicle far
    away keeps its setpoint exactly."""
    s = fleet([[0, 0, -5], [0.5, 0, -5], [0, 0.5, -5], [50, 50, -5]], [[0, 0, 0]] * 4,
              [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0.3, 0.2, 0.1]], max_speed=0.01)
    out = filter_velocities(s, SafetyParams())
    assert out.braked[:3].all() and not out.braked[3]
    assert (out.velocity_m_s[:3] == 0.0).all()
    assert (out.velocity_m_s[3] == s.desired_m_s[3]).all() and not out.changed[3]


def test_nobody_near_is_an_exact_passthrough_without_a_solve():
    s = fleet([[0, 0, -5], [0, 40, -5], [40, 0, -5]], [[1, 0, 0]] * 3,
              [[1.1, 0.2, 0.0], [1.0, -0.3, 0.1], [0.9, 0.0, 0.0]])
    out = filter_velocities(s, SafetyParams())
    assert out.velocity_m_s is s.desired_m_s and not out.solved and not out.changed.any()


def test_near_but_not_closing_is_a_passthrough_too():
    """Formation neighbours 3 m apart flying in parallel: inside the grid's range, no row binds."""
    s = fleet([[0, 0, -5], [0, 3, -5]], [[1, 0, 0]] * 2, [[1, 0, 0], [1, 0.1, 0]])
    out = filter_velocities(s, SafetyParams())
    assert out.velocity_m_s is s.desired_m_s and not out.solved


def _fly(pos, goals, steps, dt=0.05, params=DEFAULT):
    """Vehicles under the filter: each wants 3 m/s toward its goal (slowing within 1 m), its
    velocity follows the filtered setpoint at most A m/s² (a double integrator with a bounded
    acceleration, the autopilot's velocity loop): the smallest pairwise distance flown, and the
    farthest any vehicle ends from its goal."""
    p = np.array(pos, float)
    v = np.zeros_like(p)
    n = len(p)
    worst = math.inf
    for _ in range(steps):
        to_goal = goals - p
        dist = np.linalg.norm(to_goal, axis=1, keepdims=True)
        desired = to_goal / np.maximum(dist, 1e-9) * np.minimum(V * 0.99, dist)
        s = FleetState(p, v, desired, np.ones(n, bool), np.full(n, V), np.full(n, 1.0), np.full(n, A))
        u = filter_velocities(s, params).velocity_m_s
        dv = u - v
        norm = np.linalg.norm(dv, axis=1, keepdims=True)
        v = v + dv * np.minimum(1.0, A * dt / np.maximum(norm, 1e-12))
        p = p + v * dt
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2) + np.eye(n) * 1e9
        worst = min(worst, float(d.min()))
    return worst, float(np.linalg.norm(goals - p, axis=1).max())


point = st.tuples(st.floats(-12, 12), st.floats(-12, 12))


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(point, point), min_size=2, max_size=6))
def test_property_a_double_integrator_under_the_filter_never_enters_the_radius(pairs):
    """Random starts (at rest, apart) and goals (apart): whatever they cross, the flown pairwise
    distance stays outside the safety radius (within 2 % for the discrete time step)."""
    starts = np.array([[a[0], a[1], -5.0] for a, _ in pairs])
    goals = np.array([[b[0], b[1], -5.0] for _, b in pairs])
    for pts in (starts, goals):
        d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2) + np.eye(len(pts)) * 1e9
        if d.min() < 2.5:
            return  # start and goal sets must themselves be safe
    assert _fly(starts, goals, steps=160)[0] >= SafetyParams().radius_m * 0.98


def test_a_line_reversing_through_itself_keeps_the_radius_and_arrives():
    """Seven vehicles line abreast, each flying to the mirror of its place (all through the middle)."""
    e = np.array([-15.0, -10.0, -5.0, 0.0, 5.0, 10.0, 15.0])
    starts = np.stack([np.zeros(7), e, np.full(7, -5.0)], axis=1)
    goals = np.stack([np.zeros(7), -e, np.full(7, -5.0)], axis=1)
    goals[3] = starts[3]
    closest, missed = _fly(starts, goals, steps=800)
    assert closest >= SafetyParams().radius_m * 0.98 and missed < 0.05


def test_the_candidate_pairs_are_every_pair_closer_than_the_cell_whichever_way_found(monkeypatch) -> None:
    """All distances at once (numpy) up to DENSE_MAX vehicles, the grid beyond: the former is
    exactly the pairs closer than the cell (3-D), the latter a superset; a NaN position is close
    to nothing."""
    import itertools

    import formation.safety.grid as grid

    rng = np.random.default_rng(7)
    pos = rng.uniform(-40.0, 40.0, size=(60, 3)) * np.array([1.0, 1.0, 0.1])
    pos[5] = np.nan
    cell = 9.0
    want = {(a, b) for a, b in itertools.combinations(range(60), 2)
            if np.isfinite(pos[[a, b]]).all() and np.linalg.norm(pos[a] - pos[b]) < cell}
    i, j = grid.close_pairs(pos, cell)
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == sorted(want)
    monkeypatch.setattr(grid, "DENSE_MAX", 10)
    gi, gj = grid.close_pairs(pos, cell)
    found = set(zip(gi.tolist(), gj.tolist(), strict=True))
    assert want <= found and all(5 not in p for p in found)
    assert grid.close_pairs(np.array([[0.0, 0.0, 0.0], [50.0, 0.0, 0.0]]), cell) is None



def test_a_line_at_the_radius_setting_off_together_is_left_alone():
    """Homes one radius apart (to the float: a hair inside, as measured poses are), everybody at
    rest asked for the same speed along the line (a form-up): no pair closes, the rows miss by
    micrometres per second, less than the solver's tolerance: no QP, the setpoints go out as
    made. (Taking such misses for conflicts solved one QP over the whole line at every tick,
    and it braked everybody: a hundred vehicles never formed up.)"""
    n = 8
    pos = [[0.0, k * (DEFAULT.radius_m - 1e-5), -5.0] for k in range(n)]
    s = fleet(pos, [[0.0, 0.0, 0.0]] * n, [[0.0, 2.9, 0.0]] * n)
    out = filter_velocities(s, DEFAULT)
    assert out.velocity_m_s is s.desired_m_s and not out.solved
    # A miss of more than the tolerance is a conflict: the rear pair closing at 1 cm/s.
    closing = fleet(pos, [[0.0, 0.0, 0.0]] * n, [[0.0, 2.91, 0.0]] + [[0.0, 2.9, 0.0]] * (n - 1))
    out = filter_velocities(closing, DEFAULT)
    assert out.solved and out.changed[0] and not out.braked.any()
    assert (barrier_slack_m_s(closing, out.velocity_m_s, DEFAULT) >= -1e-3).all()


def test_a_vehicle_held_behind_one_that_must_slow_is_freed_before_the_solve():
    """Three vehicles at rest one radius apart on an east-west line: the west one asked to stay,
    the other two to fly west at 3 m/s. The middle one closes on the west one (a conflict); the
    east one, held at its 3 m/s, would close on the middle one faster than the middle one can
    go within its reach box: it is freed with them before the QP (``_pinned``), and the answer
    slows all three, nobody braked, every row kept."""
    from formation.safety.filter import _acting, _pinned, _rows

    r = DEFAULT.radius_m
    s = fleet([[0, 0, -5], [0, r, -5], [0, 2 * r, -5]], [[0, 0, 0]] * 3, [[0, 0, 0], [0, -3, 0], [0, -3, 0]])
    rows = _rows(s, DEFAULT)
    assert rows is not None
    assert _pinned(s, rows, _acting(s), np.array([True, True, False]), DEFAULT).tolist() == [True, True, True]
    # Far enough behind, the east one is no constraint the middle one cannot meet: left held.
    far = fleet([[0, 0, -5], [0, r, -5], [0, 30, -5]], [[0, 0, 0]] * 3, [[0, 0, 0], [0, -3, 0], [0, -3, 0]])
    far_rows = _rows(far, DEFAULT)
    assert far_rows is not None
    assert _pinned(far, far_rows, _acting(far), np.array([True, True, False]), DEFAULT).tolist() == [True, True, False]
    out = filter_velocities(s, DEFAULT)
    assert out.solved and not out.braked.any() and out.changed[1:].all()
    assert (barrier_slack_m_s(s, out.velocity_m_s, DEFAULT) >= -1e-3).all()
