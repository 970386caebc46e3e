"""How fast a vehicle's clock runs against ours: its real-time factor, from its telemetry stamps.

A vehicle stamps its telemetry with its own clock (``time_boot_ms``: boot time, in sim seconds
for a simulator, so a SITL or vehicle_sim that cannot keep up runs it slow). ``ClockRate`` is
fed (remote stamp, our receive time) pairs and estimates d(remote)/d(ours) over a sliding
window. Pure: no clock of its own, both times in seconds; "ours" is whatever clock the caller
feeds (the station's sim clock: wall × speedup, so a rate of 1 is "as fast as asked").

Robust to what a link and a loaded machine do to the pairs:

- jitter and late delivery (a starved receiver reads a burst at once): the receive time is
  stamp + delay with delay ≥ 0, so per bucket of our time only the least-delayed pair (the
  smallest ours − remote) is kept: the lower envelope, where the delay is nearly constant;
- loss: buckets without a pair are simply missing; the window needs only ``min_points``;
- reordering and duplicates: an older stamp that arrives later has a larger delay and is not
  the bucket's minimum; a stamp older than the newest one kept is ignored;
- the rate itself: a rough rate first, the median of the slopes between each point of the
  window's first half and the point half a window later (robust to a few bad points); then the
  slope between the least-delayed point (at that rate) of the window's first third and that of
  its last third: two points of the lower envelope most of a window apart, so a residual delay
  of d seconds errs by ~1.5·d / window;
- a reboot (the remote clock jumps back) or a long silence starts the window afresh.
"""

from __future__ import annotations

import math
from collections import deque
from statistics import median

REBOOT_JUMP_S = 1.0  # the remote clock went back by more than this: the vehicle restarted


class ClockRate:
    """d(remote clock)/d(our clock) over the last ``window_s`` of our clock (see the module)."""

    __slots__ = ("_dirty", "_points", "_rate", "bucket_s", "min_points", "min_span_s", "window_s")

    def __init__(self, window_s: float = 6.0, *, bucket_s: float = 0.25, min_span_s: float = 3.0,
                 min_points: int = 6) -> None:
        if not 0.0 < bucket_s < min_span_s <= window_s:
            raise ValueError("need 0 < bucket_s < min_span_s <= window_s")
        self.window_s = window_s
        self.bucket_s = bucket_s
        self.min_span_s = min_span_s
        self.min_points = max(2, min_points)
        self._points: deque[tuple[int, float, float]] = deque()  # (bucket, ours_s, remote_s), oldest first
        self._rate: float | None = None
        self._dirty = False  # points changed since the rate was computed

    def reset(self) -> None:
        self._points.clear()
        self._rate, self._dirty = None, False

    def add(self, remote_s: float, ours_s: float) -> None:
        """One stamp ``remote_s`` (the vehicle's clock) received at ``ours_s`` (our clock)."""
        pts = self._points
        if pts:
            _, last_ours, last_remote = pts[-1]
            if remote_s < last_remote - REBOOT_JUMP_S or ours_s - last_ours > self.window_s:
                pts.clear()  # rebooted, or silent for a whole window: the old points say nothing now
            elif ours_s < last_ours or remote_s <= pts[0][2]:
                return  # our clock never goes back; a stamp older than the window's start is stale
        bucket = math.floor(ours_s / self.bucket_s)
        if pts and pts[-1][0] == bucket:
            _, o, r = pts[-1]
            if ours_s - remote_s >= o - r:
                return  # no less delayed than the bucket's point
            pts[-1] = (bucket, ours_s, remote_s)
        else:
            pts.append((bucket, ours_s, remote_s))
            start = ours_s - self.window_s
            while pts[0][1] < start:
                pts.popleft()
        self._dirty = True

    def rate(self) -> float | None:
        """The estimate, or None until the window spans ``min_span_s`` with ``min_points`` points."""
        if self._dirty:
            self._rate, self._dirty = self._compute(), False
        return self._rate

    def _compute(self) -> float | None:
        pts = self._points
        n = len(pts)
        if n < self.min_points or pts[-1][1] - pts[0][1] < self.min_span_s:
            return None
        half = n // 2
        slopes = []
        for i in range(n - half):
            _, o0, r0 = pts[i]
            _, o1, r1 = pts[i + half]
            if o1 > o0:
                slopes.append((r1 - r0) / (o1 - o0))
        if not slopes:
            return None
        rough = median(slopes)
        if rough <= 0.0:
            return rough
        # The least-delayed point of the window's first and last thirds (delay: ours − remote/rate,
        # at the rough rate): two points on the lower envelope, most of a window apart.
        third = (pts[-1][1] - pts[0][1]) / 3.0
        first_end, last_start = pts[0][1] + third, pts[-1][1] - third
        a = min((p for p in pts if p[1] <= first_end), key=lambda p: p[1] - p[2] / rough)
        b = min((p for p in pts if p[1] >= last_start), key=lambda p: p[1] - p[2] / rough)
        return (b[2] - a[2]) / (b[1] - a[1]) if b[1] > a[1] else rough


__all__ = ["REBOOT_JUMP_S", "ClockRate"]
