"""Every test's child processes are its own: a process a test leaves running is stopped after it.

Each test runs with ``SKEIN_TEST_TOKEN`` set to a value of its own; the processes it starts (and
theirs: a gcs's spawned ``vehicle_sim``, which run in their own sessions and outlive a SIGKILLed
gcs) inherit it. After the test, any process still carrying the token is sent SIGTERM, then
SIGKILL, and the test gets a ``LeftRunning`` warning (a process that exits by itself within
``GRACE_S`` is not one) naming them (listed by ``-ra``), so a leak
is seen and never piles up over a suite run.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
import uuid
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

TOKEN_ENV = "SKEIN_TEST_TOKEN"
GRACE_S = 2.0  # a process still exiting when the test ends is not a leak


class LeftRunning(UserWarning):
    """A test left processes running (they were stopped)."""


def _carrying(token: str) -> dict[int, str]:
    """pid -> command line of the live processes whose environment holds ``TOKEN_ENV=token``."""
    needle = f"{TOKEN_ENV}={token}".encode()
    found = {}
    me = os.getpid()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == me:
            continue
        with contextlib.suppress(OSError):
            if needle not in (d / "environ").read_bytes().split(b"\0"):
                continue
            if (d / "stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                continue  # a zombie: its parent (the test) reaps it
            found[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")[:160]
    return found


def _stop(pids: list[int], grace_s: float = 5.0) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    left = set(pids)
    while left and time.monotonic() < deadline:
        for pid in list(left):
            with contextlib.suppress(ChildProcessError):
                os.waitpid(pid, os.WNOHANG)  # our own child: reap it
            if not Path(f"/proc/{pid}").exists() or _zombie(pid):
                left.discard(pid)
        time.sleep(0.05)
    for pid in left:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


@pytest.fixture(autouse=True)
def _own_processes(request: pytest.FixtureRequest) -> Iterator[None]:
    token = uuid.uuid4().hex
    before = os.environ.get(TOKEN_ENV)
    os.environ[TOKEN_ENV] = token
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(TOKEN_ENV, None)
        else:
            os.environ[TOKEN_ENV] = before
        left = _carrying(token)
        deadline = time.monotonic() + GRACE_S  # what the test just told to stop (tmux kill-server) may still be exiting
        while left and time.monotonic() < deadline:
            time.sleep(0.05)
            left = _carrying(token)
        if left:
            _stop(sorted(left))
            warnings.warn(LeftRunning(f"{request.node.nodeid} left {len(left)} process(es) running, stopped now: "
                                      + "; ".join(f"{pid}: {cmd}" for pid, cmd in sorted(left.items()))),
                          stacklevel=1)
