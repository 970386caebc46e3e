"""Rate-limited log lines for events that can come in floods (bad packets, send errors).

``RateLimitedLog(logger).event(kind, level, fmt, *args)`` counts one event of ``kind`` and logs it
at once if this kind has not been logged for ``interval_s`` seconds of the injected clock (wall
time by default: a flood is a flood whatever the sim speed), with the count since the kind's last
line; in between, events are only counted. ``flush()`` logs what is still counted (at shutdown).
The counters for status and tests stay in the owner's stats; this is only what a person reads.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

DEFAULT_INTERVAL_S = 5.0


@dataclass(slots=True)
class _Kind:
    last_line_s: float
    pending: int = 0          # events since the last line
    total: int = 0
    level: int = logging.WARNING
    fmt: str = ""
    args: tuple[object, ...] = ()


class RateLimitedLog:
    def __init__(self, logger: logging.Logger, interval_s: float = DEFAULT_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.logger = logger
        self.interval_s = interval_s
        self._clock = clock
        self._kinds: dict[str, _Kind] = {}

    def event(self, kind: str, level: int, fmt: str, *args: object) -> bool:
        """One event of ``kind``; True if a line was logged for it now."""
        if not self.logger.isEnabledFor(level):
            return False
        now = self._clock()
        k = self._kinds.get(kind)
        if k is None:
            k = self._kinds[kind] = _Kind(last_line_s=now - self.interval_s)
        k.pending += 1
        k.total += 1
        k.level, k.fmt, k.args = level, fmt, args
        if now - k.last_line_s < self.interval_s:
            return False
        self._emit(kind, k, now)
        return True

    def flush(self) -> None:
        """Log every kind with events counted since its last line."""
        now = self._clock()
        for kind, k in self._kinds.items():
            if k.pending:
                self._emit(kind, k, now)

    def _emit(self, kind: str, k: _Kind, now: float) -> None:
        self.logger.log(k.level, k.fmt + " [%s: %d since the last report, %d in all]", *k.args, kind, k.pending,
                        k.total)
        k.pending = 0
        k.last_line_s = now
