"""The fleet-wide safety filter: the velocity setpoints closest to the desired ones that keep
every pair of vehicles outside the safety radius (``barrier``), solved as one sparse QP with OSQP.

    minimise   Σ_i |u_i - u_des,i|²                      (only the vehicles involved: see below)
    subject to n_ij·(u_i - u_j) >= -alpha(h_ij)          every candidate pair with one of them involved
               |u_i| inside the speed limits              (an octagon inscribed in the horizontal
                                                           speed circle, and |u_z| <= max_vz)

Who is involved: the grid (``grid.neighbours``, cells as wide as the largest distance at which
any pair's barrier can bind at the fleet's speeds) gives the candidate pairs; a pair whose
desired velocities already satisfy its row (to ``margin_m_s``, the solver's own tolerance: a
line of vehicles setting off together one radius apart misses its rows by micrometres per
second, and the pairs drift at most margin/gamma, 1 mm, inside the radius before they count)
costs nothing. Only the commanded vehicles of the pairs that do not are the QP's variables;
every other vehicle is held at what it will do (a commanded one at its desired velocity, an
uncommanded one, the obstacle, at its measured velocity) and enters the involved vehicles' rows
as a constant; a held commanded vehicle that would close on a free one faster than the free one
can get away within its reach is freed too (``_pinned``). So with nobody closing in, the
output IS the input (no solve), and a conflict moves only the vehicles in it. If that QP is
infeasible, it is solved again with the commanded neighbours of the involved vehicles free too;
if that fails as well (a crowd the speed limits cannot clear, the solver's failure) the involved
vehicles brake: zero velocity. The ``min_separation_m`` guard (the mission's ``too_close``) stays
the last line behind it.

Pure: arrays in (NED, m and m/s), arrays out; no state but what the caller passes back: the warm
start and, optionally, its ``qp.SolverCache`` (which changes only how fast an answer is found).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from formation.safety.barrier import BoolArray, FloatArray, PairRows, SafetyParams, pair_rows
from formation.safety.grid import close_pairs
from formation.safety.qp import SolverCache, assemble, solve

__all__ = ["Filtered", "FleetState", "barrier_slack_m_s", "filter_velocities", "interaction_range_m", "warm_up"]



@dataclass(frozen=True)
class FleetState:
    """Every vehicle the filter must keep apart, one row each (NED; m, m/s, m/s²).

    ``pos_m`` are the poses predicted to when the setpoints act (the law's); ``vel_m_s`` the
    measured velocities; ``desired_m_s`` the setpoints (ignored where not ``commanded``: those
    vehicles are obstacles flying their measured velocity). Limits are per vehicle: horizontal
    speed, vertical speed, acceleration."""

    pos_m: FloatArray
    vel_m_s: FloatArray
    desired_m_s: FloatArray
    commanded: BoolArray
    max_speed_m_s: FloatArray
    max_vz_m_s: FloatArray
    max_accel_m_s2: FloatArray

    @property
    def n(self) -> int:
        return len(self.commanded)


@dataclass(frozen=True)
class Filtered:
    """The filter's answer: ``velocity_m_s`` (N, 3) NED; where ``changed`` is False it is the
    desired row itself. ``braked``: no safe setpoint was found, the vehicle stops. ``solved``: a QP
    ran this tick."""

    velocity_m_s: FloatArray
    changed: BoolArray
    braked: BoolArray
    solved: bool


def warm_up() -> None:
    """Import the solver now (~0.2 s), which the first solve would otherwise do: a ground station
    calls this at start, while its vehicles boot, not at its first conflict in the air."""
    import osqp  # noqa: F401
    import scipy.sparse  # noqa: F401


def interaction_range_m(state: FleetState, params: SafetyParams) -> float:
    """Beyond this distance no pair's row can bind: the closing speed of the two fastest vehicles
    is allowed by ``alpha`` at that gap even if only the slower-braking one brakes."""
    w = _acting(state)
    top = _top_speed(state, w)
    closing = float(top[state.commanded].max(initial=0.0)) + float(top.max(initial=0.0))
    cmd = state.max_accel_m_s2[state.commanded]
    # Two commanded vehicles both brake; against an obstacle only one does.
    sides = 1.0 if not state.commanded.all() else 2.0
    brake = params.brake_fraction * sides * float(cmd.min()) if cmd.size else 1.0
    reach = max(closing / params.gamma_per_s, closing * closing / (2.0 * brake))
    return params.radius_m + reach + closing * params.lookahead_s + 1e-6


def _top_speed(state: FleetState, w: FloatArray) -> FloatArray:
    """The fastest each vehicle can go (3-D): a commanded one within its limits, an obstacle as it flies."""
    limit = np.hypot(state.max_speed_m_s, state.max_vz_m_s)
    speed = np.sqrt(np.einsum("ij,ij->i", w, w))
    return np.asarray(np.where(state.commanded, np.maximum(limit, speed), speed), dtype=np.float64)


def _select(rows: PairRows, keep: BoolArray) -> PairRows:
    return PairRows(rows.i[keep], rows.j[keep], rows.normal[keep], rows.bound_m_s[keep])


def _ahead(state: FleetState, params: SafetyParams) -> FloatArray:
    """The poses ``lookahead_s`` ahead at the measured velocities (where the barrier is taken)."""
    return np.asarray(state.pos_m + state.vel_m_s * params.lookahead_s, dtype=np.float64)


def _acting(state: FleetState) -> FloatArray:
    """What each vehicle will fly if left alone: its setpoint, or (uncommanded) its velocity."""
    return np.asarray(np.where(state.commanded[:, None], state.desired_m_s, state.vel_m_s), dtype=np.float64)


def filter_velocities(state: FleetState, params: SafetyParams, warm_m_s: FloatArray | None = None,
                      cache: SolverCache | None = None) -> Filtered:
    """The safe setpoints for ``state`` (see the module). ``warm_m_s``: last tick's answer per
    row (NaN where unknown), the solver's warm start. ``cache``: the caller's solver kept between
    its ticks (``qp.SolverCache``; it changes how fast the answer is found, not the answer beyond
    the solver's tolerance); None: a fresh solver for every solve."""
    n = state.n
    same = np.zeros(n, dtype=bool)
    if n < 2 or not state.commanded.any():
        return Filtered(state.desired_m_s, same, same, False)
    rows = _rows(state, params)
    if rows is None:
        return Filtered(state.desired_m_s, same, same, False)
    w = _acting(state)
    # A row that no velocity within the limits can reach never binds: left out of the QP.
    reach = _top_speed(state, w)
    rows = _select(rows, -rows.bound_m_s < reach[rows.i] + reach[rows.j])
    slack = np.einsum("ij,ij->i", rows.normal, w[rows.i] - w[rows.j]) - rows.bound_m_s + params.margin_m_s
    violated = slack < -params.margin_m_s  # (a miss by less than the solver's tolerance is no conflict)
    if not violated.any():
        return Filtered(state.desired_m_s, same, same, False)
    involved = np.zeros(n, dtype=bool)
    involved[rows.i[violated]] = True
    involved[rows.j[violated]] = True
    involved &= state.commanded
    target = _tie_break(state, rows, violated, slack, params)
    involved = _pinned(state, rows, w, involved, params)
    x = _solve(state, target, rows, w, involved, params, warm_m_s, cache)
    if x is None:  # the neighbours free too: they may make room
        near = rows.i[involved[rows.j]], rows.j[involved[rows.i]]
        wider = involved.copy()
        wider[near[0]] = True
        wider[near[1]] = True
        wider &= state.commanded
        if (wider != involved).any():
            involved = wider
            x = _solve(state, target, rows, w, involved, params, warm_m_s, cache)
    out = state.desired_m_s.copy()
    braked = np.zeros(n, dtype=bool)
    if x is None:
        out[involved] = 0.0
        braked = involved
    else:
        out[involved] = x
    changed = involved & np.any(out != state.desired_m_s, axis=1)
    return Filtered(out, changed, braked, True)


def _pinned(state: FleetState, rows: PairRows, w: FloatArray, free: BoolArray, params: SafetyParams) -> BoolArray:
    """``free`` and every commanded vehicle that must be free too: one held at ``w`` with a row no
    velocity in its free neighbour's reach box can satisfy (a line at the radius: the vehicle
    behind one that slows down must slow down too, and the one behind it...), repeated until
    none is left. Without it such a QP was set up, found infeasible after a thousand iterations
    (~15 ms at 100 vehicles), then widened; with it the first QP is the one to solve."""
    free = free.copy()
    top = state.max_accel_m_s2 * params.reach_s
    span = np.abs(rows.normal).sum(axis=1)
    along_i = np.einsum("ij,ij->i", rows.normal, state.vel_m_s[rows.i])  # n·vel, each side's
    along_j = np.einsum("ij,ij->i", rows.normal, state.vel_m_s[rows.j])
    held_i = np.einsum("ij,ij->i", rows.normal, w[rows.i])  # n·w, each side's
    held_j = np.einsum("ij,ij->i", rows.normal, w[rows.j])
    # The row n·(u_i - u_j) >= bound with one side free in its box and the other held at w:
    # unreachable when the free side's best is short of it.
    short_j = along_i + span * top[rows.i] - held_j < rows.bound_m_s  # i free cannot make it: free j
    short_i = -along_j + span * top[rows.j] + held_i < rows.bound_m_s  # j free cannot make it: free i
    for _ in range(state.n):
        grow = np.zeros(state.n, dtype=bool)
        grow[rows.j[free[rows.i] & ~free[rows.j] & short_j]] = True
        grow[rows.i[free[rows.j] & ~free[rows.i] & short_i]] = True
        grow &= state.commanded & ~free
        if not grow.any():
            break
        free |= grow
    return free


def _tie_break(state: FleetState, rows: PairRows, violated: BoolArray, slack: FloatArray,
               params: SafetyParams) -> FloatArray:
    """The velocities the QP stays closest to: the desired ones, each vehicle of a violated pair
    nudged sideways (horizontally, a quarter turn clockwise seen from above from the direction
    away from the other) by ``sidestep`` of the closing speed the barrier takes off. Without it,
    two vehicles meeting head-on on one line (a line reversing) only slow down along it and stop
    face to face at the radius: the certificate's known deadlock. Every pair turns the same way,
    so the fleet goes round like traffic on a roundabout; the constraints themselves are exact."""
    target = state.desired_m_s.copy()
    if params.sidestep <= 0.0:
        return target
    i, j, normal = rows.i[violated], rows.j[violated], rows.normal[violated]
    side = np.stack([-normal[:, 1], normal[:, 0], np.zeros(len(i))], axis=1)
    norm = np.sqrt(np.einsum("ij,ij->i", side, side))
    flat = norm > 1e-6  # a pair one above the other has no horizontal side
    push = np.where(flat, params.sidestep * -slack[violated] / np.where(flat, norm, 1.0), 0.0)[:, None] * side
    np.add.at(target, i, push)
    np.add.at(target, j, -push)
    return target


def _solve(state: FleetState, target: FloatArray, rows: PairRows, w: FloatArray, free: BoolArray,
           params: SafetyParams, warm_m_s: FloatArray | None, cache: SolverCache | None) -> NDArray[np.float64] | None:
    """The QP over the ``free`` vehicles (the others held at ``w``) closest to ``target``: their
    velocities (k, 3), or None if infeasible, unsolved, or the solution misses a row."""
    index = np.full(state.n, -1, dtype=np.intp)
    who = np.flatnonzero(free)
    index[who] = np.arange(len(who))
    vi, vj = index[rows.i], index[rows.j]
    use = (vi >= 0) | (vj >= 0)
    vi, vj, normal, bound = vi[use], vj[use], rows.normal[use], rows.bound_m_s[use].copy()
    # A held vehicle's velocity is a constant of the row: n·u_i - n·w_j >= bound.
    held_i, held_j = vi < 0, vj < 0
    bound[held_j] += np.einsum("ij,ij->i", normal[held_j], w[rows.j[use][held_j]])
    bound[held_i] -= np.einsum("ij,ij->i", normal[held_i], w[rows.i[use][held_i]])
    # Reach rows: only velocities the vehicle can fly within ``reach_s`` of its measured one (its
    # acceleration limit): a setpoint it cannot follow in time would make the barrier a promise.
    # A barrier row that holds everywhere in those boxes is implied by them: left out, the QP and
    # its answer are the same, only smaller (most candidate pairs of a crowd are far apart).
    reach = state.max_accel_m_s2[who] * params.reach_s
    span = np.abs(normal).sum(axis=1)
    low = np.zeros(len(bound))
    for side, sign in ((vi, 1.0), (vj, -1.0)):
        on = side >= 0
        low[on] += sign * np.einsum("ij,ij->i", normal[on], state.vel_m_s[who[side[on]]]) - span[on] * reach[side[on]]
    binds = low < bound
    vi, vj, normal, bound = vi[binds], vj[binds], normal[binds], bound[binds]
    qp = assemble(vi, vj, normal, bound, state.max_speed_m_s[who], state.max_vz_m_s[who], state.vel_m_s[who],
                  reach, target[who])
    return solve(qp, None if warm_m_s is None else warm_m_s[who], cache)


def barrier_slack_m_s(state: FleetState, velocity_m_s: FloatArray, params: SafetyParams) -> FloatArray:
    """Each barrier row's ``n·(u_i - u_j) + alpha(h)`` for the velocities ``velocity_m_s`` (an
    uncommanded vehicle's own): >= 0 where the barrier holds. For tests and the benchmark."""
    rows = _rows(state, params)
    if rows is None:
        return np.zeros(0)
    v = np.where(state.commanded[:, None], velocity_m_s, state.vel_m_s)
    return np.asarray(np.einsum("ij,ij->i", rows.normal, v[rows.i] - v[rows.j]) - rows.bound_m_s
                      + params.margin_m_s)


def _rows(state: FleetState, params: SafetyParams) -> PairRows | None:
    """The barrier rows of every candidate pair (None: no pair near): taken at the poses now
    and ``lookahead_s`` ahead, since either may be the closer (closing, or passing side by side)."""
    found = close_pairs(state.pos_m, interaction_range_m(state, params))
    if found is None:
        return None
    i, j = found
    n = state.n
    # Both sets of rows from one call: the poses now are vehicles 0..n-1, those ahead n..2n-1.
    both = pair_rows(np.concatenate([state.pos_m, _ahead(state, params)]), np.tile(state.commanded, 2),
                     np.tile(state.max_accel_m_s2, 2), np.concatenate([i, i + n]), np.concatenate([j, j + n]), params)
    return PairRows(both.i % n, both.j % n, both.normal, both.bound_m_s)
