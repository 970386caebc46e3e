"""The link emulator's proxy (``python -m gcs.shell.linkem``): the sockets, timers and counters.

One UDP socket listens for the vehicle side; each vehicle source address gets its own upstream
socket to the gcs (an ephemeral port), so the gcs sees one peer per vehicle, as on a real
network; at most ``max_sources`` are kept, the least recently heard closed first. One
``Direction`` per way (``up``: vehicles → gcs, ``down``: gcs → vehicles) holds the pure
``gcs.mavlink.impairment.ImpairedPath`` that decides what is dropped, corrupted, duplicated and
when each datagram goes out, and a heap of datagrams waiting for their time. Times are seconds
since ``open()``.
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import itertools
import socket
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gcs.mavlink.impairment import Counters, ImpairedPath, Impairment

DEFAULT_MAX_SOURCES = 64
DEFAULT_MAX_PENDING = 100_000
RCVBUF_BYTES = 1 << 22  # asked for (best effort): a burst of datagrams must not overflow the kernel's queue
MAX_DATAGRAM = 65_535

Address = tuple[Any, ...]  # a socket address as the socket module gives it


@dataclass
class ShellCounters:
    delivered: int = 0
    send_errors: int = 0
    queue_full: int = 0


@dataclass
class Direction:
    """One direction: the pure model, the delivery queue and what the sockets did."""

    name: str
    label: str
    path: ImpairedPath
    max_pending: int
    shell: ShellCounters = field(default_factory=ShellCounters)
    _heap: list[tuple[float, int, Callable[[bytes], None], bytes]] = field(default_factory=list)
    _seq: itertools.count[int] = field(default_factory=itertools.count)
    _timer: asyncio.TimerHandle | None = None
    _loop: asyncio.AbstractEventLoop | None = None
    _t0: float = 0.0

    def bind(self, loop: asyncio.AbstractEventLoop, t0: float) -> None:
        self._loop, self._t0 = loop, t0

    def now_s(self) -> float:
        assert self._loop is not None
        return self._loop.time() - self._t0

    @property
    def pending(self) -> int:
        return len(self._heap)

    def feed(self, data: bytes, send: Callable[[bytes], None]) -> None:
        now = self.now_s()
        for deliver_at, out in self.path.feed(data, now):
            if len(self._heap) >= self.max_pending:
                self.shell.queue_full += 1
                continue
            heapq.heappush(self._heap, (deliver_at, next(self._seq), send, out))
        self._run_due()

    def _run_due(self) -> None:
        now = self.now_s()
        heap = self._heap
        while heap and heap[0][0] <= now:
            _, _, send, data = heapq.heappop(heap)
            try:
                send(data)
            except OSError:  # full buffer, ICMP port unreachable, a closed (evicted) upstream
                self.shell.send_errors += 1
            else:
                self.shell.delivered += 1
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if heap and self._loop is not None:
            self._timer = self._loop.call_at(self._t0 + heap[0][0], self._run_due)

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def summary(self) -> str:
        c: Counters = self.path.counters
        s = self.shell
        dropped = c.dropped + s.queue_full
        return (f"linkem {self.name} ({self.label}): received {c.received}, delivered {s.delivered}, "
                f"dropped {dropped} (blackout {c.blacked_out}, queue full {s.queue_full}), "
                f"duplicated {c.duplicated}, corrupted {c.corrupted}, reordered {c.reordered}, "
                f"pending {self.pending}, send errors {s.send_errors}")


class Upstream:
    """The socket that speaks for one vehicle source address to the gcs."""

    def __init__(self, em: LinkEmulator, source: Address) -> None:
        self.source = source
        self.sock = socket.socket(em.to_family, socket.SOCK_DGRAM)
        try:
            self.sock.setblocking(False)
            with contextlib.suppress(OSError):
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
            self.sock.connect(em.to_addr)  # replies only from the gcs; the kernel picks the port
            em.loop.add_reader(self.sock.fileno(), self._readable, em)
        except BaseException:
            self.sock.close()
            raise

    def _readable(self, em: LinkEmulator) -> None:
        for _ in range(256):  # then let the loop breathe
            try:
                data = self.sock.recv(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from an earlier send: the gcs is not up (yet)
                em.icmp_errors += 1
                continue
            em.from_gcs(data, self.source)

    def send(self, data: bytes) -> None:
        self.sock.send(data)

    def close(self, loop: asyncio.AbstractEventLoop) -> None:
        with contextlib.suppress(Exception):
            loop.remove_reader(self.sock.fileno())
        self.sock.close()


class LinkEmulator:
    """The proxy: ``open()`` inside a running loop, ``close()`` when done."""

    def __init__(self, loop: asyncio.AbstractEventLoop, listen: tuple[str, int], to: tuple[str, int],
                 up: Impairment, down: Impairment, *, max_sources: int = DEFAULT_MAX_SOURCES,
                 max_pending: int = DEFAULT_MAX_PENDING) -> None:
        self.loop = loop
        self.max_sources = max_sources
        self.up = Direction("up", "vehicles -> gcs", ImpairedPath(up), max_pending)
        self.down = Direction("down", "gcs -> vehicles", ImpairedPath(down), max_pending)
        self.sources: OrderedDict[Address, Upstream] = OrderedDict()
        self.sources_seen = 0
        self.evicted = 0
        self.icmp_errors = 0
        self.to_family, self.to_addr = _resolve(*to)
        family, addr = _resolve(*listen)
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self.sock.setblocking(False)
            with contextlib.suppress(OSError):
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
            self.sock.bind(addr)
        except OSError as e:
            self.sock.close()
            raise OSError(f"cannot listen on {format_addr(addr)}: {e.strerror or e}") from None
        except BaseException:
            self.sock.close()
            raise
        self.listen_addr: Address = self.sock.getsockname()

    def open(self) -> None:
        t0 = self.loop.time()
        self.up.bind(self.loop, t0)
        self.down.bind(self.loop, t0)
        self.loop.add_reader(self.sock.fileno(), self._readable)

    def _readable(self) -> None:
        for _ in range(256):
            try:
                data, source = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP from a vehicle that went away
                self.icmp_errors += 1
                continue
            self.from_vehicle(data, source)

    def upstream(self, source: Address) -> Upstream:
        up = self.sources.get(source)
        if up is not None:
            self.sources.move_to_end(source)
            return up
        while len(self.sources) >= self.max_sources:
            _, old = self.sources.popitem(last=False)
            old.close(self.loop)
            self.evicted += 1
        up = self.sources[source] = Upstream(self, source)
        self.sources_seen += 1
        return up

    def from_vehicle(self, data: bytes, source: Address) -> None:
        try:
            up = self.upstream(source)
        except OSError:  # out of file descriptors or ports: count it as a failed send
            self.up.path.counters.received += 1
            self.up.shell.send_errors += 1
            return
        self.up.feed(data, up.send)

    def from_gcs(self, data: bytes, source: Address) -> None:
        sock = self.sock
        self.down.feed(data, lambda d: _sendto(sock, d, source))

    def summary(self) -> list[str]:
        return [self.up.summary(), self.down.summary(),
                f"linkem sources: {len(self.sources)} active, {self.sources_seen} seen, {self.evicted} evicted "
                f"(max {self.max_sources}); ICMP errors {self.icmp_errors}"]

    def close(self) -> None:
        self.up.close()
        self.down.close()
        for up in self.sources.values():
            up.close(self.loop)
        self.sources.clear()
        with contextlib.suppress(Exception):
            self.loop.remove_reader(self.sock.fileno())
        self.sock.close()


def _sendto(sock: socket.socket, data: bytes, addr: Address) -> None:
    sock.sendto(data, addr)


def _resolve(host: str, port: int) -> tuple[socket.AddressFamily, Address]:
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except OSError as e:
        raise OSError(f"{host}:{port}: {e.strerror or e}") from None
    family, _, _, _, addr = infos[0]
    return family, addr



def format_addr(addr: Address) -> str:
    host, port = addr[0], addr[1]
    return f"[{host}]:{port}" if ":" in str(host) else f"{host}:{port}"
