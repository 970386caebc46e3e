"""Slot assignment: which follower flies to which slot of the formation.

``assign(positions, slots)`` gives each follower a slot so that the total squared distance from
the followers to their slots is least (the linear assignment problem; the Hungarian method,
``scipy.optimize.linear_sum_assignment``). Why squared: no swap of two followers' slots can then
shorten the sum, which is exactly (p_i − p_j)·(s_i − s_j) ≥ 0 for every pair, so on straight
paths flown in step (start together, arrive together) two followers are never closer than
min(their start distance, their slot distance)/√2 (Turpin, Michael & Kumar 2014, "CAPT"); a
fixed assignment that sends two neighbours to each other's side has them meet in the middle.

Frame: positions and slots in the same frame, metres; the mission uses the leader's body frame
(forward, right, up), the frame of ``shapes.Offset`` (dx_m, dy_m, dalt_m). Pure.

Ties: the incumbent assignment (follower k -> slot k, as given) is kept whenever it is optimal
(within ``TIE_M2``): an already-optimal formation is never reshuffled, and a symmetric case
(two followers equally far from two slots) keeps the order it was given. Otherwise the solver's
answer, which is deterministic for a given input.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["TIE_M2", "Assignment", "assign", "warm_up"]

TIE_M2 = 1e-6
"""Two assignments whose total squared distances differ by less than this (m²) are equally good."""

Vec3 = tuple[float, float, float]


class Assignment(tuple[int, ...]):
    """Slot index per follower (in the order the followers were given), with the costs."""

    cost_m2: float  # total squared distance, this assignment
    incumbent_cost_m2: float  # ... the incumbent's (follower k -> slot k)

    def __new__(cls, slots: Sequence[int], cost_m2: float, incumbent_cost_m2: float) -> Assignment:
        self = super().__new__(cls, slots)
        self.cost_m2, self.incumbent_cost_m2 = cost_m2, incumbent_cost_m2
        return self

    @property
    def moved(self) -> tuple[int, ...]:
        """Indices of the followers that do not take their incumbent slot."""
        return tuple(k for k, j in enumerate(self) if j != k)


def warm_up() -> None:
    """Import the solver now (scipy.optimize, ~0.2 s), which the first assignment would otherwise
    do: a ground station calls this at start, while its vehicles boot, not at a failover in the air."""
    import scipy.optimize  # noqa: F401


def _costs(positions: Sequence[Vec3], slots: Sequence[Vec3]) -> np.ndarray:
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    q = np.asarray(slots, dtype=float).reshape(-1, 3)
    d = p[:, None, :] - q[None, :, :]
    out: np.ndarray = np.einsum("ijk,ijk->ij", d, d)
    return out


def assign(positions: Sequence[Vec3], slots: Sequence[Vec3]) -> Assignment:
    """The slot (an index into ``slots``) for each follower at ``positions``, least total squared
    distance; at least as many slots as followers (the spare ones stay empty). The incumbent
    (follower k -> slot k) wins ties. Raises ValueError with fewer slots than followers."""
    n = len(positions)
    if len(slots) < n:
        raise ValueError(f"{n} followers but only {len(slots)} slots")
    if n == 0:
        return Assignment((), 0.0, 0.0)
    c = _costs(positions, slots)
    incumbent = float(np.trace(c[:, :n]))
    from scipy.optimize import linear_sum_assignment  # here, not at import: see warm_up

    rows, cols = linear_sum_assignment(c)
    best = float(c[rows, cols].sum())
    if incumbent <= best + TIE_M2:
        return Assignment(range(n), incumbent, incumbent)
    return Assignment([int(j) for j in cols[np.argsort(rows)]], best, incumbent)
