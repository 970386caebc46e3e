"""Neighbours from a spatial grid: candidate pairs of points that may be closer than a distance,
at ~N cost instead of N²/2 (the separation guard and the safety filter both ask it)."""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["neighbours"]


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
