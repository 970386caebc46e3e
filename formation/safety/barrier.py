"""The pairwise safety barrier the filter enforces (after Wang, Ames & Egerstedt 2017, "Safety
barrier certificates for collisions-free multirobot systems", IEEE T-RO 33(3)).

For two vehicles i, j at distance ``d`` (3-D) and a safety radius ``R`` the barrier is
``h = d - R`` (safe while h >= 0). The filter's inputs are velocity setpoints ``u`` (the
autopilot's velocity loop is the actuator), so the certificate is the velocity-level one:

    d/dt d = n·(u_i - u_j) >= -alpha(h),      n = (p_i - p_j) / d

with the extended class-K function ``alpha(h) = min(gamma·h, sqrt(2·A·h))`` for h >= 0 and
``gamma·h`` inside the radius (then the pair must open at ``gamma·|h|``). The square-root branch is
the paper's acceleration-limited safe set: a closing speed above ``sqrt(2·A·h)`` cannot be braked
within the remaining gap h with the relative deceleration A; ``A`` is ``brake_fraction`` of the sum
of the limits of the vehicles that will brake (a vehicle the gcs does not command brakes for
nobody, so it adds nothing), keeping headroom for the velocity loop's lag and jerk limit. The
linear branch makes the boundary an exponential approach (gamma, 1/s): the pair slows to a stop
at the radius instead of arriving at speed. Both are linear constraints in ``u``: the rows of the
filter's QP. Arrays are NED m and m/s; pairs are index arrays ``(I, J)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["PairRows", "SafetyParams", "alpha", "pair_rows"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class SafetyParams:
    """The filter's constants (the radius is the config's; the rest the method's)."""

    radius_m: float = 2.0  # keep every pair at least this far apart (3-D), m
    gamma_per_s: float = 1.0  # closing speed allowed per metre of gap near the radius, 1/s
    brake_fraction: float = 0.35  # of the vehicles' acceleration limits the barrier counts on braking with
    # Each row is asked this much more than the barrier (the solver's tolerance); desired velocities
    # that miss a row by less are no conflict (the filter).
    margin_m_s: float = 1e-3
    # The velocity loop takes time to fly a new setpoint (its acceleration and jerk limits): the
    # barrier is taken at the poses this far ahead at the measured velocities, so a pair closing
    # fast is slowed that much sooner (and the guard's own look-ahead never sees a breach).
    lookahead_s: float = 0.5
    # The QP asks each vehicle only for velocities within its acceleration limit x reach_s of
    # its measured one (per axis): what it can fly before the look-ahead runs out, about.
    reach_s: float = 0.5
    sidestep: float = 0.5  # the tie-break: sideways speed per m/s of closing the barrier removes (filter)

    def __post_init__(self) -> None:
        if not self.radius_m > 0.0 or not self.gamma_per_s > 0.0 or not 0.0 < self.brake_fraction <= 1.0:
            raise ValueError("radius_m and gamma_per_s must be > 0 and brake_fraction in (0, 1]")
        if self.sidestep < 0.0 or self.lookahead_s < 0.0 or not self.reach_s > 0.0:
            raise ValueError("sidestep and lookahead_s must be >= 0, reach_s > 0")


def alpha(h_m: FloatArray, accel_m_s2: FloatArray, gamma_per_s: float) -> FloatArray:
    """The closing speed (m/s) allowed at gap ``h_m`` (may be < 0: inside, the pair must open)."""
    lin = gamma_per_s * h_m
    root = np.sqrt(2.0 * accel_m_s2 * np.maximum(h_m, 0.0))
    return np.where(h_m > 0.0, np.minimum(lin, root), lin)


@dataclass(frozen=True)
class PairRows:
    """One barrier row per pair: ``n·(u_i - u_j) >= bound`` (``bound = -alpha(h) + margin``)."""

    i: IntArray
    j: IntArray
    normal: FloatArray  # (P, 3) unit vectors from j to i
    bound_m_s: FloatArray  # (P,)


def pair_rows(pos_m: FloatArray, commanded: BoolArray, accel_m_s2: FloatArray, i: IntArray, j: IntArray,
              params: SafetyParams) -> PairRows:
    """The barrier rows of pairs ``(i, j)`` of vehicles at ``pos_m`` (pairs of two uncommanded
    vehicles are left out: nobody can act on them). Two vehicles at one point get a north normal
    (any direction separates them; a fixed one keeps the filter deterministic)."""
    keep = commanded[i] | commanded[j]
    i, j = i[keep], j[keep]
    delta = pos_m[i] - pos_m[j]
    dist = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    coincident = dist < 1e-9
    safe_dist = np.where(coincident, 1.0, dist)
    normal = delta / safe_dist[:, None]
    normal[coincident] = (1.0, 0.0, 0.0)
    brake = params.brake_fraction * (accel_m_s2[i] * commanded[i] + accel_m_s2[j] * commanded[j])
    bound = -alpha(dist - params.radius_m, brake, params.gamma_per_s) + params.margin_m_s
    return PairRows(i, j, normal, bound)
