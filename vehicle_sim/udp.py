"""The vehicle process's IO shell: one UDP socket and a single-threaded select() loop.

The loop sleeps in select() until the next event that matters — the wall time of the step at
which the endpoint has work due, or a datagram — and lets the :class:`~vehicle_sim.pacer.Runner`
decide the rest: the steps due by then in batched ``advance(n)`` calls, ``endpoint.tick`` at each
deadline, received datagrams to ``endpoint.receive`` after the steps due at their arrival; it
sends whatever they return. At real time with a ground station's usual rates that is a few
dozen wake-ups per second, not one per physics step. Everything else is sans-IO. Socket errors
are counted and logged (rate-limited).
"""

from __future__ import annotations

import logging
import select
import socket
import time
from collections.abc import Callable, Hashable
from typing import cast

from vehicle_sim.endpoint import Endpoint
from vehicle_sim.pacer import Pacer, Runner, Steppable
from vehicle_sim.ratelog import RateLimitedLog

logger = logging.getLogger(__name__)

MAX_DATAGRAM = 65535
MAX_RECV_PER_WAKE = 256
MAX_SELECT_S = 0.1         # wake at least this often to notice a stop request (< Pacer.max_lag_s)


class UdpSocket:
    """A bound, non-blocking UDP socket. ``OSError`` from bind propagates (port in use)."""

    def __init__(self, host: str, port: int, log_clock: Callable[[], float] = time.monotonic) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.send_errors = 0
        self.recv_errors = 0
        self.log = RateLimitedLog(logger, clock=log_clock)

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def fileno(self) -> int:
        return self.sock.fileno()

    def recv_all(self) -> list[tuple[bytes, tuple[str, int]]]:
        out = []
        for _ in range(MAX_RECV_PER_WAKE):
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:   # e.g. ECONNREFUSED reported for an earlier send: not fatal
                self.recv_errors += 1
                self.log.event("recv_error", logging.INFO, "UDP receive error (an earlier send was refused?): %s", e)
                continue
            out.append((data, addr))
        return out

    def send_all(self, packets: list[tuple[bytes, Hashable]]) -> None:
        """Send each packet; the endpoint's addresses are the (host, port) pairs ``recv_all`` gave it."""
        for data, addr in packets:
            try:
                self.sock.sendto(data, cast(tuple[str, int], addr))
            except OSError as e:   # unreachable peer, full buffer: drop like a radio would
                self.send_errors += 1
                self.log.event("send_error", logging.INFO, "dropped a packet to %s: %s", addr, e)

    def close(self) -> None:
        self.sock.close()


def serve(vehicle: Steppable, endpoint: Endpoint, sock: UdpSocket, pacer: Pacer,
          should_stop: Callable[[], bool] = lambda: False,
          clock: Callable[[], float] = time.monotonic) -> Runner:
    """Run until ``should_stop()`` is true (checked at least every MAX_SELECT_S); returns the
    :class:`~vehicle_sim.pacer.Runner` (its counters say how the time was spent)."""
    runner = Runner(vehicle, endpoint, pacer)
    fds = [sock.sock]
    sock.send_all(runner.catch_up(clock()))
    while not should_stop():
        wake_s = runner.wake_at()
        timeout = min(max(0.0, wake_s - clock()), MAX_SELECT_S)
        try:
            readable, _, _ = select.select(fds, [], [], timeout)
        except InterruptedError:
            continue
        now = clock()
        runner.wakeups += 1
        if readable:
            sock.send_all(runner.on_datagrams(sock.recv_all(), now))
        if not readable or now >= wake_s:   # a deadline, or the stop check: deferred datagrams too
            sock.send_all(runner.catch_up(now))
    return runner
