"""Pairs of points that may be closer than a distance: from a spatial grid at ~N cost instead of
N²/2 (``neighbours``: the separation guard's), or for the safety filter from every distance at
once in numpy, the grid only beyond ``DENSE_MAX`` points (``close_pairs``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["DENSE_MAX", "close_pairs", "neighbours"]


def neighbours(points: Sequence[tuple[float, float, float]], cell_m: float) -> set[tuple[int, int]]:
    """Index pairs ``(i, j)``, ``i < j``, of points (NED m) in the same or adjacent north-east cells
    of ``cell_m``: every pair closer than ``cell_m`` (3-D) is among them. Points that are not
    finite are never close to anything (their distances are NaN) and are left out."""
    cells: dict[tuple[int, int], list[int]] = {}
    isfinite, floor = math.isfinite, math.floor
    for i, (n, e, d) in enumerate(points):
        if isfinite(n) and isfinite(e) and isfinite(d):
            cells.setdefault((floor(n / cell_m), floor(e / cell_m)), []).append(i)
    pairs: set[tuple[int, int]] = set()
    for (cn, ce), members in cells.items():
        if len(members) > 1:
            pairs.update((i, j) for k, i in enumerate(members) for j in members[k + 1:])  # indices ascend
        # Half of the 8 neighbouring cells: each pair of cells is visited once.
        for key in ((cn, ce + 1), (cn + 1, ce - 1), (cn + 1, ce), (cn + 1, ce + 1)):
            others = cells.get(key)
            if others is not None:
                pairs.update((i, j) if i < j else (j, i) for i in members for j in others)
    return pairs


DENSE_MAX = 400  # up to this many vehicles the pairs come from all distances at once (numpy), beyond from the grid


def close_pairs(pos_m: NDArray[np.float64], cell_m: float) -> tuple[NDArray[np.intp], NDArray[np.intp]] | None:
    """Index pairs ``(i, j)``, ``i < j``, in ascending order, of every two vehicles closer than
    ``cell_m`` (3-D; the grid's candidates beyond ``DENSE_MAX`` vehicles, a superset); None if
    none. Vehicles at a non-finite position are close to nothing. All n² distances in numpy
    cost ~0.1 ms at 100 vehicles where the grid's Python sets cost ~0.6 ms."""
    n = len(pos_m)
    if n > DENSE_MAX:
        pairs = neighbours([tuple(p) for p in pos_m.tolist()], cell_m)
        if not pairs:
            return None
        ij = np.array(sorted(pairs), dtype=np.intp)
        return ij[:, 0], ij[:, 1]
    square = np.zeros((n, n))
    for axis in range(3):  # (axis by axis: one (n, n, 3) array of differences cost twice as much)
        x = pos_m[:, axis]
        delta = x[:, None] - x[None, :]
        square += delta * delta
    with np.errstate(invalid="ignore"):
        near = square < cell_m * cell_m  # NaN compares False
    i, j = np.nonzero(np.triu(near, k=1))
    if len(i) == 0:
        return None
    return i.astype(np.intp), j.astype(np.intp)
