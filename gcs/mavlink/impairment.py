"""A bad network as a pure function: seeded loss, delay, jitter, duplication, reordering,
corruption and blackout windows for one direction of a datagram link (sans-IO).

The kernel's netem is not available where skein runs its tests, so ``gcs.shell.linkem`` (the
UDP proxy, ``python -m gcs.shell.linkem``) puts one ``ImpairedPath`` on each direction of a real
socket pair; tests can drive one directly. Nothing here reads a clock, a socket or a global RNG:
``ImpairedPath.feed(datagram, now_s)`` returns what to emit and when, and the caller sends it.

The model, per datagram arriving at ``now_s`` (seconds on the caller's clock; blackout windows are
on the same clock, e.g. seconds since the proxy started):

1. **blackout**: arriving in a window ``start_s <= now_s < end_s``: dropped.
2. **loss**: Bernoulli with probability ``loss``; or, with ``loss_burst`` set, a two-state
   Gilbert (Gilbert–Elliott with loss 0 in the good state, 1 in the bad one) Markov chain with
   the same mean loss ``loss`` and a mean burst of ``loss_burst`` consecutive datagrams (needs
   ``loss_burst >= max(1, loss / (1 - loss))``; ``loss_burst = 1 / (1 - loss)`` is Bernoulli).
3. **corruption**: with probability ``corrupt``, one byte at a uniformly drawn position is XORed
   with a uniformly drawn non-zero value (so the datagram always differs; an empty one cannot be
   corrupted and is not counted). A duplicate is a copy of the datagram as corrupted.
4. **delay**: ``delay_s + U(-jitter_s, +jitter_s)`` (uniform: "100 ± 30 ms" is exactly the
   interval [70, 130] ms), clamped at 0. As with netem, jitter larger than the gap between two
   datagrams reorders them; with ``in_order`` a datagram is never emitted before the previous
   (non-reordered) one, so jitter only bunches them, as on a radio link that keeps order.
5. **reordering**: with probability ``reorder``, an extra ``reorder_delay_s`` on top of the delay
   (so later datagrams overtake it; ``in_order`` does not hold the others back for it).
6. **duplication**: with probability ``duplicate``, a second copy with its own delay draw (the
   same rule as 4., not ``in_order``-clamped and never reordered-delayed), listed after the first.

Determinism: the same ``Impairment`` (seed included) fed the same datagrams at the same times
returns the same output. Each concern (loss, corruption, delay, reorder, duplication) has its own
RNG stream seeded from ``(seed, concern)``, and every stream is drawn the same number of times
per datagram whatever the other settings are, so e.g. the loss pattern of a seed does not change
when a delay is added, and a blackout does not shift what happens after it.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field

__all__ = ["Counters", "ImpairedPath", "Impairment", "parse_blackout"]


def _probability(name: str, value: float) -> None:
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")


def _nonnegative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class Impairment:
    """What one direction of the link does to datagrams (see the module docstring)."""

    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0
    blackouts: Sequence[tuple[float, float]] = ()
    seed: int = 0
    loss_burst: float | None = None  # mean burst length in datagrams (Gilbert model); None: Bernoulli
    reorder_delay_s: float = 0.05
    in_order: bool = False

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder", "corrupt"):
            _probability(name, getattr(self, name))
        for name in ("delay_s", "jitter_s", "reorder_delay_s"):
            _nonnegative(name, getattr(self, name))
        windows: list[tuple[float, float]] = []
        for window in self.blackouts:
            start_s, end_s = (float(x) for x in window)
            if not (math.isfinite(start_s) and math.isfinite(end_s) and 0.0 <= start_s < end_s):
                raise ValueError(f"blackout window must be 0 <= start_s < end_s, got {window!r}")
            windows.append((start_s, end_s))
        object.__setattr__(self, "blackouts", tuple(sorted(windows)))
        if self.loss_burst is not None:
            burst = self.loss_burst
            if self.loss >= 1.0:
                raise ValueError("loss_burst needs loss < 1")
            floor = max(1.0, self.loss / (1.0 - self.loss))
            if not (math.isfinite(burst) and burst >= floor):
                raise ValueError(f"loss_burst must be >= {floor:g} datagrams for loss {self.loss:g}, got {burst!r}")

    @property
    def transparent(self) -> bool:
        """True when this changes nothing (every datagram emitted once, at once, unchanged)."""
        return (self.loss == 0.0 and self.delay_s == 0.0 and self.jitter_s == 0.0 and self.duplicate == 0.0
                and self.reorder == 0.0 and self.corrupt == 0.0 and not self.blackouts)

    def in_blackout(self, now_s: float) -> bool:
        return any(start_s <= now_s < end_s for start_s, end_s in self.blackouts)

    def describe(self) -> str:
        """One line for humans: the non-default settings."""
        parts: list[str] = []
        if self.loss:
            burst = f" (bursts of {self.loss_burst:g})" if self.loss_burst is not None else ""
            parts.append(f"loss {self.loss:.3g}{burst}")
        if self.delay_s or self.jitter_s:
            parts.append(f"delay {self.delay_s * 1e3:g} ± {self.jitter_s * 1e3:g} ms"
                         + (" in order" if self.in_order else ""))
        if self.duplicate:
            parts.append(f"duplicate {self.duplicate:.3g}")
        if self.reorder:
            parts.append(f"reorder {self.reorder:.3g} (+{self.reorder_delay_s * 1e3:g} ms)")
        if self.corrupt:
            parts.append(f"corrupt {self.corrupt:.3g}")
        if self.blackouts:
            parts.append("blackout " + ", ".join(f"{a:g}-{b:g} s" for a, b in self.blackouts))
        return ", ".join(parts) + f"; seed {self.seed}" if parts else "transparent"


@dataclass
class Counters:
    """What one ``ImpairedPath`` did so far. ``dropped`` counts both loss and blackouts."""

    received: int = 0
    emitted: int = 0
    dropped: int = 0
    blacked_out: int = 0
    duplicated: int = 0
    corrupted: int = 0
    reordered: int = 0


def _stream(seed: int, concern: str) -> random.Random:
    # A str seed is hashed with SHA-512 by random.seed (version 2): stable across runs and
    # interpreters, independent of PYTHONHASHSEED.
    return random.Random(f"skein-linkem/{seed}/{concern}")


@dataclass
class ImpairedPath:
    """One direction of an impaired link: ``feed`` each datagram as it arrives."""

    impairment: Impairment
    counters: Counters = field(default_factory=Counters)

    def __post_init__(self) -> None:
        seed = self.impairment.seed
        self._loss_rng = _stream(seed, "loss")
        self._corrupt_rng = _stream(seed, "corrupt")
        self._delay_rng = _stream(seed, "delay")
        self._reorder_rng = _stream(seed, "reorder")
        self._dup_rng = _stream(seed, "duplicate")
        imp = self.impairment
        if imp.loss_burst is not None:
            self._p_bad_to_good = 1.0 / imp.loss_burst
            self._p_good_to_bad = imp.loss * self._p_bad_to_good / (1.0 - imp.loss)
            self._bad = self._loss_rng.random() < imp.loss  # start in the stationary distribution
        self._last_in_order_s = -math.inf

    def _lost(self) -> bool:
        imp = self.impairment
        u = self._loss_rng.random()
        if imp.loss_burst is None:
            return u < imp.loss
        self._bad = u >= self._p_bad_to_good if self._bad else u < self._p_good_to_bad
        return self._bad

    def _delay(self, u: float) -> float:
        imp = self.impairment
        return max(0.0, imp.delay_s + (2.0 * u - 1.0) * imp.jitter_s)

    def feed(self, datagram: bytes, now_s: float) -> list[tuple[float, bytes]]:
        """The datagram that arrived at ``now_s``, as 0, 1 or 2 ``(deliver_at_s, datagram)``,
        ``deliver_at_s >= now_s``, in the order to emit them when their times are equal."""
        imp = self.impairment
        c = self.counters
        c.received += 1
        # Every stream is drawn the same number of times per datagram, whatever happens to it.
        lost = self._lost()
        u_corrupt, u_pos, u_xor = self._corrupt_rng.random(), self._corrupt_rng.random(), self._corrupt_rng.random()
        u_delay = self._delay_rng.random()
        u_reorder = self._reorder_rng.random()
        u_dup, u_dup_delay = self._dup_rng.random(), self._dup_rng.random()

        if imp.in_blackout(now_s):
            c.dropped += 1
            c.blacked_out += 1
            return []
        if lost:
            c.dropped += 1
            return []
        if u_corrupt < imp.corrupt and datagram:
            buf = bytearray(datagram)
            pos = min(len(buf) - 1, int(u_pos * len(buf)))
            buf[pos] ^= 1 + min(254, int(u_xor * 255))
            datagram = bytes(buf)
            c.corrupted += 1
        deliver_at = now_s + self._delay(u_delay)
        if u_reorder < imp.reorder:
            deliver_at += imp.reorder_delay_s
            c.reordered += 1
        elif imp.in_order:
            deliver_at = max(deliver_at, self._last_in_order_s)
            self._last_in_order_s = deliver_at
        out = [(deliver_at, datagram)]
        if u_dup < imp.duplicate:
            out.append((now_s + self._delay(u_dup_delay), datagram))
            c.duplicated += 1
        c.emitted += len(out)
        return out


def parse_blackout(text: str) -> tuple[float, float]:
    """``"30:35"`` (seconds) -> ``(30.0, 35.0)``; ``ValueError`` with the reason otherwise."""
    start, sep, end = text.partition(":")
    if not sep:
        raise ValueError(f"blackout {text!r} is not START:END (seconds, e.g. 30:35)")
    try:
        window = (float(start), float(end))
    except ValueError:
        raise ValueError(f"blackout {text!r} is not START:END (seconds, e.g. 30:35)") from None
    if not (all(math.isfinite(x) for x in window) and 0.0 <= window[0] < window[1]):
        raise ValueError(f"blackout {text!r} must have 0 <= START < END")
    return window
