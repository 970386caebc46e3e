"""The vehicle process's IO shell: one UDP port and a single-threaded select() loop.

The loop sleeps in select() until the next event that matters — the wall time of the step at
which the endpoint has work due, or a datagram — and lets the :class:`~vehicle_sim.pacer.Runner`
decide the rest: the steps due by then in batched ``advance(n)`` calls, ``endpoint.tick`` at each
deadline, received datagrams to ``endpoint.receive`` after the steps due at their arrival; it
sends whatever they return. At real time with a ground station's usual rates that is a few
dozen wake-ups per second, not one per physics step. Everything else is sans-IO. Socket errors
are counted and logged (rate-limited).

On Linux the port is two sockets (:mod:`vehicle_sim.steer`): datagrams that need no answer go
to a *quiet* socket the loop does not wait on; it reads them at every wake-up, with the kernel's
receive time of each, and the Runner handles each at the step it arrived at. Commands and
requests still wake the loop at once. Elsewhere (or ``quiet_ids`` empty) it is one socket.
"""

from __future__ import annotations

import logging
import select
import socket
import time
from collections.abc import Callable, Collection, Hashable
from typing import cast

from vehicle_sim import steer
from vehicle_sim.endpoint import Endpoint
from vehicle_sim.pacer import Pacer, Runner, Steppable
from vehicle_sim.ratelog import RateLimitedLog

logger = logging.getLogger(__name__)

Stamped = tuple[bytes, tuple[str, int], float]   # a datagram, its sender, when it arrived (wall clock)

MAX_DATAGRAM = 65535
MAX_RECV_PER_WAKE = 256
MAX_SELECT_S = 0.1         # wake at least this often to notice a stop request (< Pacer.max_lag_s)
ANC_SIZE = socket.CMSG_SPACE(steer.TIMESPEC.size)


def _bound(host: str, port: int) -> socket.socket:
    """A UDP socket bound to (host, port); ``OSError`` propagates (port in use), nothing leaks."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    return sock


class UdpSocket:
    """A bound, non-blocking UDP port. ``OSError`` from bind propagates (port in use).

    With ``quiet_ids`` (the endpoint's DEFERRABLE message ids) and a kernel that can steer
    (Linux), single-frame datagrams of those ids arrive on ``quiet`` instead (:mod:`vehicle_sim.steer`);
    otherwise ``quiet`` is None and everything arrives on ``sock``."""

    def __init__(self, host: str, port: int, log_clock: Callable[[], float] = time.monotonic,
                 quiet_ids: Collection[int] = ()) -> None:
        self.sock = _bound(host, port)
        self.quiet: socket.socket | None = None
        if quiet_ids:
            self._steer(host, quiet_ids)
        self.sock.setblocking(False)
        self.send_errors = 0
        self.recv_errors = 0
        self.log = RateLimitedLog(logger, clock=log_clock)

    def _steer(self, host: str, quiet_ids: Collection[int]) -> None:
        """Replace the socket by a steered pair on the same port; keep it as it is if the kernel
        cannot. The plain bind above already proved the port free (no one else shares it)."""
        port = self.address[1]
        pair: list[socket.socket] = []
        try:
            for kind in (steer.MAIN, steer.QUIET):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                pair.append(s)
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
                keep = steer.keep_filter(quiet_ids, quiet=kind == steer.QUIET)   # alive while the kernel copies it
                s.setsockopt(socket.SOL_SOCKET, steer.SO_ATTACH_FILTER, keep.fprog)
                if kind == steer.MAIN:
                    self.sock.close()   # free the port for the pair (bound in index order: MAIN first)
                s.bind((host, port))
            main, quiet = pair
            choose = steer.reuseport_program(quiet_ids)
            main.setsockopt(socket.SOL_SOCKET, steer.SO_ATTACH_REUSEPORT_CBPF, choose.fprog)
            for s in pair:   # both: what arrived on the two is handled in arrival order (serve)
                s.setsockopt(socket.SOL_SOCKET, steer.SO_TIMESTAMPNS, 1)
        except (OSError, AttributeError) as e:   # not Linux, an old kernel, or the port was taken meanwhile
            for s in pair:
                s.close()
            if self.sock.fileno() == -1:          # already given up: bind the plain socket again
                self.sock = _bound(host, port)
            logger.debug("no kernel-side steering of deferrable datagrams: %s", e)
            return
        quiet.setblocking(False)
        self.sock, self.quiet = main, quiet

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

    def recv_quiet(self, clock: Callable[[], float] = time.monotonic) -> list[Stamped]:
        """The datagrams waiting on the quiet socket, each with its kernel receive time on ``clock``
        (in the first moments after the machine's first socket asked for receive times, the kernel
        may stamp a datagram when it is read instead: it is then handled as if it arrived then)."""
        return [] if self.quiet is None else self._recv_stamped(self.quiet, clock)

    def recv_main(self, clock: Callable[[], float] = time.monotonic) -> list[Stamped]:
        """As ``recv_quiet``, from the main socket (steered pairs only: it asks for receive times)."""
        return self._recv_stamped(self.sock, clock)

    def _recv_stamped(self, sock: socket.socket, clock: Callable[[], float]) -> list[Stamped]:
        out = []
        offset = None
        for _ in range(MAX_RECV_PER_WAKE):
            try:
                data, anc, _flags, addr = sock.recvmsg(MAX_DATAGRAM, ANC_SIZE)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:
                self.recv_errors += 1
                self.log.event("recv_error", logging.INFO, "UDP receive error (an earlier send was refused?): %s", e)
                continue
            if offset is None:
                offset = time.time() - clock()
            arrived = None
            for level, kind, value in anc:
                if level == socket.SOL_SOCKET and kind == steer.SCM_TIMESTAMPNS and len(value) >= steer.TIMESPEC.size:
                    sec, nsec = steer.TIMESPEC.unpack_from(value)
                    arrived = sec + nsec * 1e-9 - offset
            out.append((data, addr, clock() if arrived is None else arrived))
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
        if self.quiet is not None:
            self.quiet.close()


def serve(vehicle: Steppable, endpoint: Endpoint, sock: UdpSocket, pacer: Pacer,
          should_stop: Callable[[], bool] = lambda: False,
          clock: Callable[[], float] = time.monotonic) -> Runner:
    """Run until ``should_stop()`` is true (checked at least every MAX_SELECT_S); returns the
    :class:`~vehicle_sim.pacer.Runner` (its counters say how the time was spent)."""
    runner = Runner(vehicle, endpoint, pacer)
    fds = [sock.sock]
    held: list[Stamped] = []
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
        if sock.quiet is not None:
            held = _serve_in_arrival_order(runner, sock, held, bool(readable), now, clock)
        elif readable:
            sock.send_all(runner.on_datagrams(sock.recv_all(), now))
        if not readable or now >= wake_s:   # a deadline, or the stop check: deferred datagrams too
            sock.send_all(runner.catch_up(now))
    return runner


def _serve_in_arrival_order(runner: Runner, sock: UdpSocket, held: list[Stamped], readable: bool, now: float,
                            clock: Callable[[], float]) -> list[Stamped]:
    """Hand the steered pair's datagrams to the runner in the order they arrived (kernel receive
    times): a signed link's timestamps only grow, so a setpoint handled before a command that
    arrived earlier made the command a "replay" (and it was dropped). The main socket is read
    first; quiet datagrams that arrived after that read are held for the next wake-up (a command
    may be arriving on the main socket right now). Returns the datagrams held."""
    main = sock.recv_main(clock) if readable else []
    read_s = clock()
    quiet = held + sock.recv_quiet(clock)
    held = [q for q in quiet if q[2] > read_s]
    merged = sorted([(t, 1, d, a) for d, a, t in main] + [(t, 0, d, a) for d, a, t in quiet if t <= read_s],
                    key=lambda x: (x[0], x[1]))
    i = 0
    while i < len(merged):   # runs of one socket's datagrams, in arrival order
        j = i
        while j < len(merged) and merged[j][1] == merged[i][1]:
            j += 1
        run = merged[i:j]
        if run[0][1]:
            sock.send_all(runner.on_datagrams([(d, a) for _, _, d, a in run], now))
        else:
            sock.send_all(runner.note([(d, a, t) for t, _, d, a in run], now))
        i = j
    return held
