"""Is the fleet keeping the time it was asked to? The station's real-time watch.

Every vehicle's clock rate against the station's (``gcs.mavlink.clockrate.ClockRate``, fed by
the fleet from ``time_boot_ms``) times the requested speedup is its real-time factor (RTF): 1 at
``--speedup 1`` is real time, 0.95 is 5 % behind. A simulated fleet whose machine cannot keep up
runs slow long before its telemetry is late enough to trip supervision (position stale), so the
watch says so first, once, in one typed notice (``NoticeKind.BEHIND_REAL_TIME``; the words are
``formation.mission.text``'s), with the remedy when the station spawned the vehicles: fewer
vehicles, a lower ``--speedup``, a higher ``[fleet] spawn_nice``. For real vehicles it is only
the estimate (their clocks are not ours to fix).

Pure: ``check(rates, now_s)`` with the rates (None: no estimate yet) and the station's clock in
sim seconds; hold times are wall seconds (× speedup on that clock).
"""

from __future__ import annotations

from collections.abc import Mapping

from formation.mission.effects import Notice, NoticeKind, Severity

BEHIND_FRACTION = 0.98  # an RTF below this fraction of the requested speedup is behind
BEHIND_FOR_WALL_S = 3.0  # ... for this long (wall seconds) before it is said
REARM_WALL_S = 30.0  # said again only after the whole fleet kept time this long
RATE_WINDOW_WALL_S = 6.0  # the estimator's window (wall seconds)


class RealTimeWatch:
    """Per-vehicle RTF, the worst seen, and the one overload notice (see the module)."""

    def __init__(self, speedup: float, *, spawned: bool = False) -> None:
        self.speedup = speedup
        self.spawned = spawned
        self.latest: dict[int, float] = {}  # sysid -> latest RTF estimate
        self.worst: dict[int, float] = {}  # sysid -> lowest RTF estimate seen (run.json)
        self._behind_since: dict[int, float] = {}  # sysid -> station time it fell behind
        self._said = False
        self._all_kept_since: float | None = None
        self.notices: list[Notice] = []  # said, in order

    def rtf(self, sysid: int) -> float | None:
        return self.latest.get(sysid)

    def check(self, rates: Mapping[int, float | None], now_s: float) -> Notice | None:
        """Update with each vehicle's clock rate (remote/ours); the notice, when it is due now."""
        limit = BEHIND_FRACTION * self.speedup
        hold_s = BEHIND_FOR_WALL_S * self.speedup
        behind: dict[int, float] = {}
        for s, rate in rates.items():
            if rate is None:
                self._behind_since.pop(s, None)
                continue
            rtf = rate * self.speedup
            self.latest[s] = rtf
            if rtf < self.worst.get(s, float("inf")):
                self.worst[s] = rtf
            if rtf < limit:
                since = self._behind_since.setdefault(s, now_s)
                if now_s - since >= hold_s:
                    behind[s] = rtf
            else:
                self._behind_since.pop(s, None)
        if self._behind_since:
            self._all_kept_since = None
        elif self._said:
            if self._all_kept_since is None:
                self._all_kept_since = now_s
            elif now_s - self._all_kept_since >= REARM_WALL_S * self.speedup:
                self._said = False
        if not behind or self._said:
            return None
        self._said = True
        kept = [r for r in self.latest.values() if r is not None]
        notice = Notice(NoticeKind.BEHIND_REAL_TIME, Severity.WARNING,
                        sysid=next(iter(behind)) if len(behind) == 1 else None,
                        data={"sysids": sorted(behind), "n": len(kept), "slowest": min(behind.values()),
                              "fastest_behind": max(behind.values()), "speedup": self.speedup,
                              "spawned": self.spawned, "for_s": hold_s / self.speedup})
        self.notices.append(notice)
        return notice

    def report(self) -> dict[str, object]:
        """For run.json: the requested speedup and each vehicle's lowest and latest RTF."""
        return {"speedup": self.speedup, "behind_said": len(self.notices),
                "lowest": {str(s): round(r, 4) for s, r in sorted(self.worst.items())},
                "latest": {str(s): round(r, 4) for s, r in sorted(self.latest.items())}}


__all__ = ["BEHIND_FOR_WALL_S", "BEHIND_FRACTION", "RATE_WINDOW_WALL_S", "REARM_WALL_S", "RealTimeWatch"]
