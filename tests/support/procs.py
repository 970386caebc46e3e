"""A test's child programs (vehicle_sim, gcs, bus clients): started on a port nobody else can take,
their output read as it comes, stopped whatever the test's outcome.

Picking a free port by binding and releasing it races with every other process of the machine
(the port is free until someone else binds it, possibly between the release and the child's own
bind). Two ways around it:

- the child binds port 0 itself and says which port it got: ``start(argv, ready=GCS_LISTENING)``
  waits for that line and sets ``child.port`` (vehicle_sim: ``VEHICLE_LISTENING``; the gcs with
  ``--listen udpin:127.0.0.1:0``: ``GCS_LISTENING``). A vehicle's own port never needs a number:
  ``--port 0`` (the ground station learns it from the first datagram).
- where the child cannot choose (a zenoh endpoint such as ``--bus-listen tcp/127.0.0.1:PORT``, or
  a port two programs must agree on beforehand): ``on_a_free_port(attempt)`` calls
  ``attempt(port)`` and, when the attempt lost the race (raises ``PortTaken``, or one of the
  ``taken`` exceptions), again on another port. ``start`` and ``run`` raise ``PortTaken`` when the
  child exits with what every skein program says of a taken port: exit status 2 and "in use".

``stop(*children)`` is the one way to stop them: SIGTERM, a deadline, SIGKILL; for ``Child`` and
``Popen`` objects and for bare pids (processes that are not our children, e.g. a gcs's vehicles).
A ``Child`` is a context manager that stops it on the way out, also when the test failed.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import IO, Any, TypeVar

from tests.support.wait import eventually

T = TypeVar("T")

VEHICLE_LISTENING = r"on udp [^\s:]+:(?P<port>\d+) "          # vehicle_sim's start-up line (stdout)
GCS_LISTENING = r"\[gcs\] listening on [^\s:]+:(?P<port>\d+),"  # the gcs's (stdout)
GCS_BUS_LISTENING = r"\[gcs\] fleet bus '[^']*': listening on "  # the gcs's bus is open (--bus, the TUI)
TAKEN_STATUS = 2        # every skein program: a port in use is bad input, exit status 2 ...
TAKEN_TEXT = "in use"   # ... with one line that says so
ATTEMPTS = 5
STOP_GRACE_S = 5.0


class PortTaken(Exception):
    """The port picked for a child was taken before the child could bind it (try another)."""


def free_port(kind: int = socket.SOCK_STREAM, host: str = "127.0.0.1") -> int:
    """A port nobody holds right now (the OS picks it). Racy on its own: see ``on_a_free_port``."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


def on_a_free_port(attempt: Callable[[int], T], *, kind: int = socket.SOCK_STREAM,
                   taken: tuple[type[BaseException], ...] = (), attempts: int = ATTEMPTS) -> T:
    """``attempt(port)`` on a free port; again on another while it loses the bind race."""
    for i in range(attempts):
        try:
            return attempt(free_port(kind))
        except (PortTaken, *taken):
            if i == attempts - 1:
                raise
    raise AssertionError("unreachable")


def lost_the_race(returncode: int | None, output: str) -> bool:
    return returncode == TAKEN_STATUS and TAKEN_TEXT in output


class Child:
    """A started program with its stdout and stderr read into ``out_lines`` / ``err_lines`` as they
    come (stderr goes to stdout with ``merge=True``; either pipe can be replaced through ``popen``,
    e.g. ``stdin=subprocess.PIPE``)."""

    def __init__(self, argv: Sequence[str], *, merge: bool = False, **popen: Any) -> None:
        popen.setdefault("stdout", subprocess.PIPE)
        popen.setdefault("stderr", subprocess.STDOUT if merge else subprocess.PIPE)
        self.argv = [str(a) for a in argv]
        self.proc: subprocess.Popen[str] = subprocess.Popen(self.argv, text=True, **popen)
        self.port: int | None = None
        self.out_lines: list[str] = []
        self.err_lines: list[str] = []
        self._readers = [self._read(pipe, into) for pipe, into in ((self.proc.stdout, self.out_lines),
                                                                   (self.proc.stderr, self.err_lines)) if pipe]

    def _read(self, pipe: IO[str], into: list[str]) -> threading.Thread:
        def read() -> None:
            for line in pipe:
                into.append(line.rstrip("\n"))
        t = threading.Thread(target=read, daemon=True)
        t.start()
        return t

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def out(self) -> str:
        return "\n".join(self.out_lines)

    @property
    def err(self) -> str:
        return "\n".join(self.err_lines)

    @property
    def output(self) -> str:
        return "\n".join(self.out_lines + self.err_lines)

    @property
    def returncode(self) -> int | None:
        return self.proc.returncode

    def poll(self) -> int | None:
        return self.proc.poll()

    def send_signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def wait_line(self, pattern: str, timeout_s: float = 30.0) -> re.Match[str]:
        """The first output line matching ``pattern``; AssertionError if the child exits or
        ``timeout_s`` passes first (its output in the message)."""
        rx = re.compile(pattern)

        def seen() -> re.Match[str] | None:
            for line in self.out_lines + self.err_lines:
                if m := rx.search(line):
                    return m
            if self.proc.poll() is not None:
                self._drain()
                if m := next(filter(None, map(rx.search, self.out_lines + self.err_lines)), None):
                    return m
                raise AssertionError(f"{self.argv[:4]} exited ({self.proc.returncode}) before {pattern!r}:\n"
                                     + self.output[-3000:])
            return None
        return eventually(seen, timeout_s, repr(pattern), poll_s=0.02, detail=lambda: self.output[-3000:])

    def finish(self, timeout_s: float) -> int:
        """Its exit status, waiting at most ``timeout_s`` (``subprocess.TimeoutExpired`` after);
        all its output read."""
        rc = self.proc.wait(timeout=timeout_s)
        self._drain()
        return rc

    def _drain(self) -> None:
        for t in self._readers:
            t.join(timeout=5)

    def stop(self, grace_s: float = STOP_GRACE_S) -> None:
        stop(self, grace_s=grace_s)

    def __enter__(self) -> Child:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def start(argv: Sequence[str], *, ready: str | None = None, timeout_s: float = 30.0, **kw: Any) -> Child:
    """A started ``Child``; with ``ready``, once a line matching it was printed (its ``port`` group,
    if any, is ``child.port``). ``PortTaken`` if the child exited saying its port was in use."""
    child = Child(argv, **kw)
    if ready is None:
        return child
    try:
        m = child.wait_line(ready, timeout_s)
    except AssertionError:
        child.stop()
        if lost_the_race(child.poll(), child.output):
            raise PortTaken(child.output) from None
        raise
    if "port" in m.groupdict():
        child.port = int(m["port"])
    return child


def run(argv: Sequence[str], *, timeout_s: float, **kw: Any) -> subprocess.CompletedProcess[str]:
    """``subprocess.run`` (output captured as text); ``PortTaken`` if the child exited saying its
    port was in use (for ``on_a_free_port``)."""
    kw.setdefault("capture_output", True)
    r = subprocess.run([str(a) for a in argv], text=True, timeout=timeout_s, check=False, **kw)
    if lost_the_race(r.returncode, (r.stdout or "") + (r.stderr or "")):
        raise PortTaken(r.stderr or r.stdout)
    return r


def alive(pid: int) -> bool:
    """``pid`` runs (a zombie does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def stop(*targets: Child | subprocess.Popen[Any] | int | Iterable[Child | subprocess.Popen[Any] | int],
         grace_s: float = STOP_GRACE_S) -> None:
    """SIGTERM each target still running, wait until all are gone (``grace_s`` in all), SIGKILL
    what stays. Targets: ``Child``, ``Popen`` or pid (ours or not), or iterables of them."""
    flat: list[Child | subprocess.Popen[Any] | int] = []
    for t in targets:
        flat.extend(t if isinstance(t, Iterable) else [t])
    procs = [t.proc if isinstance(t, Child) else t for t in flat]
    pids = [p if isinstance(p, int) else p.pid for p in procs]

    def gone(p: subprocess.Popen[Any] | int) -> bool:
        if isinstance(p, int):
            with contextlib.suppress(ChildProcessError):
                os.waitpid(p, os.WNOHANG)  # our own child: reap it
            return not alive(p)
        return p.poll() is not None

    for p, pid in zip(procs, pids, strict=True):
        if not gone(p):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    while not all(gone(p) for p in procs) and time.monotonic() < deadline:
        time.sleep(0.05)
    for p, pid in zip(procs, pids, strict=True):
        if not gone(p):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
            if not isinstance(p, int):
                p.wait(timeout=grace_s)
    for t in flat:
        if isinstance(t, Child):
            t._drain()
