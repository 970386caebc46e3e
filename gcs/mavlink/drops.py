"""Dropped and failing packets: their kinds (``DropKind``) and the rate-limited log (``DropLog``). Sans-IO.

Every packet the ground station throws away, and every handler that raises on one, is noted
under a ``DropKind``: the codec's (malformed bytes, signing rejects), the link's (a handler that
raised, a stranger's HEARTBEAT, an address claim) and the transport shell's (socket, serial and
timer failures). A kind is either a *failure* (something here raised) or a dropped packet; the
log line says which.
"""

from __future__ import annotations

import enum
import logging
import math
from collections import Counter, OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass

import mavwire

logger = logging.getLogger(__name__)

PeerId = Hashable
"""Whatever hashable value the shell uses for an endpoint (an address tuple, a connection name)."""


class DropKind(enum.StrEnum):
    """Why a packet was dropped (or what failed on it). The value is the drop log's name for it."""

    # The codec: bytes that are not a message of ours.
    BAD_CRC = "bad CRC"
    BAD_DATA = "bad data"  # bad prefix, bad length, anything else pymavlink calls BAD_DATA
    UNKNOWN_ID = "unknown message id"  # not in the ardupilotmega dialect: its CRC cannot be checked
    TRUNCATED = "truncated"  # a datagram that ends inside a packet
    DECODE_ERROR = "decode error"  # pymavlink raised while parsing (the rest of that chunk is lost)
    # The codec, with signing on (mavwire's reasons).
    UNSIGNED = mavwire.UNSIGNED
    BAD_SIGNATURE = mavwire.BAD_SIGNATURE
    REPLAY = mavwire.REPLAY
    # The link.
    HANDLER_ERROR = "handler error"  # a message handler (or a command's done callback) raised
    NOT_OURS = "unconfigured sysid"  # a HEARTBEAT from a sysid that is not one of our vehicles
    CLAIM = "address claim"  # a live vehicle's sysid from another source address
    # The transport shell.
    SOCKET_ERROR = "socket error"  # the UDP socket reported an error (e.g. ICMP port unreachable)
    READ_ERROR = "read error"  # a serial port read failed
    TICK_ERROR = "tick error"  # LinkManager.tick raised: the timers carry on at the next tick

    @property
    def failure(self) -> bool:
        """Something here raised (a handler, the parser, the socket), rather than a packet dropped."""
        return self in _FAILURES


_FAILURES = frozenset({DropKind.DECODE_ERROR, DropKind.HANDLER_ERROR, DropKind.SOCKET_ERROR,
                       DropKind.READ_ERROR, DropKind.TICK_ERROR})

SIGNING_REJECTS: dict[str, DropKind] = {
    mavwire.UNSIGNED: DropKind.UNSIGNED,
    mavwire.BAD_SIGNATURE: DropKind.BAD_SIGNATURE,
    mavwire.REPLAY: DropKind.REPLAY,
}
"""``mavwire.Signing.check``'s reasons as drop kinds."""

DROP_LOG_INTERVAL_S = 5.0
DROP_LOG_LEVELS: dict[DropKind, int] = {DropKind.UNKNOWN_ID: logging.INFO, DropKind.HANDLER_ERROR: logging.ERROR}
"""Log level of a drop-log line by kind (``note(level=...)`` overrides it); WARNING for the others."""

OTHER_SOURCES = "other sources"  # the DropLog key of peers beyond its cap (a flood of addresses)


@dataclass
class _PendingDrops:
    count: int = 0
    level: int = logging.WARNING
    detail: str = ""
    error: BaseException | None = None



class DropLog:
    """Rate-limited log lines for dropped or failing packets, keyed by (peer, kind). Sans-IO.

    ``note`` counts; a line is logged at once for the first of a (peer, kind), then at most once
    per ``interval_s`` of ``now_s``, saying how many there were since the previous line. Counts
    that wait when the traffic stops come out of ``flush(now_s)`` (the link calls it in ``tick``)
    once their interval has passed. A line of a ``DropKind.failure`` kind counts failures, the
    others dropped packets; a failure's traceback is attached when DEBUG is enabled. ``totals``
    counts everything noted, logged or not.

    Bounded against a flood of source addresses: at most ``max_keys`` (peer, kind) pairs are
    tracked (the most recent); the rest count under ``(OTHER_SOURCES, kind)``; and at most
    ``max_lines`` lines are logged per ``interval_s`` in all: the lines over that budget are
    counted and said in one line when the interval has passed.
    """

    def __init__(self, interval_s: float = DROP_LOG_INTERVAL_S, log: logging.Logger = logger, *,
                 max_keys: int = 1024, max_lines: int = 20) -> None:
        self.interval_s = interval_s
        self.log = log
        self.max_keys = max_keys
        self.max_lines = max_lines
        self.totals: Counter[tuple[PeerId, DropKind]] = Counter()
        self.lines = 0
        self.suppressed = 0  # lines not logged because of the budget, in all
        self._pending: dict[tuple[PeerId, DropKind], _PendingDrops] = {}
        self._last_line_s: OrderedDict[tuple[PeerId, DropKind], float] = OrderedDict()
        self._budget_since_s = -math.inf
        self._budget_used = 0
        self._budget_skipped = 0
        self._budget_skipped_keys: set[tuple[PeerId, DropKind]] = set()

    def _key(self, peer_id: PeerId, kind: DropKind) -> tuple[PeerId, DropKind]:
        key = (peer_id, kind)
        if key in self._last_line_s or key in self._pending:
            return key
        if len(self._last_line_s) + len(self._pending) >= self.max_keys:
            return (OTHER_SOURCES, kind)
        return key

    def note(self, peer_id: PeerId, kind: DropKind, now_s: float, *, count: int = 1, detail: str = "",
             error: BaseException | None = None, level: int | None = None) -> None:
        key = self._key(peer_id, kind)
        self.totals[key] += count
        pending = self._pending.get(key)
        if pending is None:
            pending = self._pending[key] = _PendingDrops(level=DROP_LOG_LEVELS.get(kind, logging.WARNING))
        pending.count += count
        if level is not None:
            pending.level = level
        pending.detail = detail or pending.detail
        pending.error = error or pending.error
        self._emit_if_due(key, now_s)

    def flush(self, now_s: float) -> None:
        """Log the waiting counts whose interval has passed (and forget the quiet peers' times)."""
        for key in list(self._pending):
            self._emit_if_due(key, now_s)
        self._spend(now_s, 0)
        while self._last_line_s:  # the oldest first: a line older than the interval changes nothing
            key, t = next(iter(self._last_line_s.items()))
            if now_s - t < self.interval_s or key in self._pending:
                break
            del self._last_line_s[key]
        if len(self.totals) > 4 * self.max_keys:  # fold the totals of forgotten sources
            for key in [k for k in self.totals if k not in self._last_line_s and k[0] != OTHER_SOURCES]:
                self.totals[(OTHER_SOURCES, key[1])] += self.totals.pop(key)

    def _spend(self, now_s: float, lines: int) -> bool:
        """Take ``lines`` from this interval's budget; False if over it. A new interval first says
        what the last one suppressed."""
        if now_s - self._budget_since_s >= self.interval_s:
            if self._budget_skipped:
                self.log.warning("drop log: %d more line%s suppressed in the last %.1f s (%d source/kind pairs; "
                                 "counted in the totals)", self._budget_skipped, "s" if self._budget_skipped != 1
                                 else "", now_s - self._budget_since_s, len(self._budget_skipped_keys))
                self.lines += 1
            self._budget_since_s, self._budget_used, self._budget_skipped = now_s, 0, 0
            self._budget_skipped_keys = set()
        if lines == 0:
            return True
        if self._budget_used + lines > self.max_lines:
            self._budget_skipped += lines
            self.suppressed += lines
            return False
        self._budget_used += lines
        return True

    def _emit_if_due(self, key: tuple[PeerId, DropKind], now_s: float) -> None:
        last_s = self._last_line_s.get(key)
        if last_s is not None and last_s <= now_s < last_s + self.interval_s:
            return
        pending = self._pending.pop(key)
        self._last_line_s[key] = now_s
        self._last_line_s.move_to_end(key)
        if not self.log.isEnabledFor(pending.level):
            return
        if not self._spend(now_s, 1):
            self._budget_skipped_keys.add(key)
            return
        peer_id, kind = key
        n = pending.count
        if kind.failure:
            what = f"{n} failure{'s' if n != 1 else ''} on"
        else:
            what = f"{n} packet{'s' if n != 1 else ''} dropped from"
        since = "" if last_s is None else f" in the last {now_s - last_s:.1f} s"
        detail = f" (last: {pending.detail})" if pending.detail else ""
        exc_info = pending.error if pending.error is not None and self.log.isEnabledFor(logging.DEBUG) else None
        self.log.log(pending.level, "%s: %s %r%s%s", kind, what, peer_id, since, detail, exc_info=exc_info)
        self.lines += 1
