"""How close the vehicles came to each other: the run's minimum pairwise separation (3-D), the
closest pair, and per pair the time spent inside the safety radius. Pure.

``SeparationMonitor`` takes one snapshot at a time (a control tick's observations, a recorded
sample, a tlog's positions) and keeps the figures; ``separation_of`` runs one over time-aligned
tracks. Only airborne vehicles count (the caller says which: on the ground at their homes,
vehicles may stand closer than any radius). Positions in one Cartesian frame, metres (the
formation frame: NED about the leader's home); times in seconds on one clock.

Time inside the radius: each snapshot's pairs inside count for the time to the next snapshot,
at most ``max_gap_s`` (a gap in the samples is not time spent close).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.distance import pdist

__all__ = ["AIRBORNE_ALT_M", "Closest", "PairInside", "SeparationMonitor", "SeparationReport", "separation_of"]

AIRBORNE_ALT_M = 0.5
"""A vehicle this high above its home (m) counts as airborne for the separation figures."""


@dataclass(frozen=True)
class Closest:
    """The closest pair of one snapshot (``a`` < ``b``), their 3-D distance (m) and when (s)."""

    a: int
    b: int
    distance_m: float
    t_s: float


@dataclass(frozen=True)
class PairInside:
    """A pair that came within the radius: seconds inside, and its own minimum (m)."""

    a: int
    b: int
    inside_s: float
    min_m: float


@dataclass(frozen=True)
class SeparationReport:
    radius_m: float
    closest: Closest | None  # the run's closest approach (None: never two vehicles airborne together)
    inside: tuple[PairInside, ...]  # every pair that came within radius_m, closest first
    # Each snapshot's closest distance over time (the figure's curve): times s, distances m.
    t_s: tuple[float, ...] = field(default=(), compare=False, repr=False)
    closest_m: tuple[float, ...] = field(default=(), compare=False, repr=False)

    @property
    def min_m(self) -> float:
        return self.closest.distance_m if self.closest is not None else float("inf")

    def to_json(self, t0_s: float = 0.0) -> dict[str, Any]:
        """run.json's ``separation``: min_m, pair, at_s (since ``t0_s``), radius_m, inside (the
        pairs that came within the radius: pair, inside_s, min_m)."""
        c = self.closest
        return {"min_m": None if c is None else c.distance_m, "pair": None if c is None else [c.a, c.b],
                "at_s": None if c is None else c.t_s - t0_s, "radius_m": self.radius_m,
                "inside": [{"pair": [p.a, p.b], "inside_s": p.inside_s, "min_m": p.min_m} for p in self.inside]}


class SeparationMonitor:
    """The separation figures of a run, one snapshot at a time."""

    def __init__(self, radius_m: float, *, max_gap_s: float = 1.0) -> None:
        self.radius_m = radius_m
        self.max_gap_s = max_gap_s
        self.closest: Closest | None = None  # the run's
        self.now: Closest | None = None  # the latest snapshot's
        self._inside: dict[tuple[int, int], list[float]] = {}  # pair -> [seconds inside, min m]
        self._last_t: float | None = None
        self._last_inside: list[tuple[tuple[int, int], float]] = []
        self._t: list[float] = []
        self._d: list[float] = []

    def update(self, t_s: float, sysids: Sequence[int], positions: Any) -> Closest | None:
        """A snapshot at ``t_s``: the airborne vehicles ``sysids`` at ``positions`` (N×3, m).
        Returns the snapshot's closest pair (None: fewer than two)."""
        if self._last_t is not None:
            dt = min(max(t_s - self._last_t, 0.0), self.max_gap_s)
            for pair, _ in self._last_inside:
                self._inside[pair][0] += dt
        self._last_t = t_s
        self._last_inside = []
        if len(sysids) < 2:
            self.now = None
            return None
        p = np.asarray(positions, dtype=float).reshape(len(sysids), 3)
        d = pdist(p)
        k = int(np.argmin(d))
        i, j = _pair_index(len(sysids), k)
        a, b = sorted((sysids[i], sysids[j]))
        self.now = Closest(a, b, float(d[k]), t_s)
        self._t.append(t_s)
        self._d.append(self.now.distance_m)
        if self.closest is None or self.now.distance_m < self.closest.distance_m:
            self.closest = self.now
        for kk in np.flatnonzero(d < self.radius_m):
            i, j = _pair_index(len(sysids), int(kk))
            pair = (min(sysids[i], sysids[j]), max(sysids[i], sysids[j]))
            dist = float(d[kk])
            rec = self._inside.setdefault(pair, [0.0, dist])
            rec[1] = min(rec[1], dist)
            self._last_inside.append((pair, dist))
        return self.now

    def report(self) -> SeparationReport:
        inside = sorted((PairInside(a, b, s, m) for (a, b), (s, m) in self._inside.items()),
                        key=lambda p: (p.min_m, p.a, p.b))
        return SeparationReport(self.radius_m, self.closest, tuple(inside), tuple(self._t), tuple(self._d))


def _pair_index(n: int, k: int) -> tuple[int, int]:
    """(i, j), i < j, of entry ``k`` of ``pdist``'s condensed matrix over ``n`` points."""
    # Row i holds n - 1 - i entries, starting at i*n - i*(i+1)/2.
    i = int(n - 2 - int(np.floor(np.sqrt(-8 * k + 4 * n * (n - 1) - 7) / 2.0 - 0.5)))
    j = int(k + i + 1 - n * (n - 1) // 2 + (n - i) * ((n - i) - 1) // 2)
    return i, j


def separation_of(t_s: np.ndarray, tracks: Mapping[int, tuple[np.ndarray, np.ndarray, np.ndarray]],
                  radius_m: float, *, airborne: Mapping[int, np.ndarray] | None = None,
                  max_gap_s: float = 1.0) -> SeparationReport:
    """The figures of time-aligned tracks: ``tracks[sysid] = (n, e, d)`` arrays on the times
    ``t_s``; ``airborne[sysid]``: a boolean array (default: ``-d > AIRBORNE_ALT_M``, homes at
    the frame's height)."""
    mon = SeparationMonitor(radius_m, max_gap_s=max_gap_s)
    ids = sorted(tracks)
    pos = np.stack([np.column_stack(tracks[s]) for s in ids], axis=1)  # (T, N, 3)
    up = (np.stack([airborne[s] for s in ids], axis=1) if airborne is not None
          else -pos[:, :, 2] > AIRBORNE_ALT_M)
    for k, t in enumerate(np.asarray(t_s, dtype=float)):
        mask = up[k]
        mon.update(float(t), [s for s, m in zip(ids, mask, strict=True) if m], pos[k, mask])
    return mon.report()
