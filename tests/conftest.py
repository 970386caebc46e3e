"""Every test's child processes are its own: a process a test leaves running is stopped after it.

Each test runs with ``SKEIN_TEST_TOKEN`` set to a value of its own; the processes it starts (and
theirs: a gcs's spawned ``vehicle_sim``, which run in their own sessions and outlive a SIGKILLed
gcs) inherit it. After the test, any process still carrying the token is sent SIGTERM, then
SIGKILL, and the test gets a ``LeftRunning`` warning (a process that exits by itself within
``GRACE_S`` is not one) naming them (listed by ``-ra``), so a leak
is seen and never piles up over a suite run.

A test not marked ``e2e`` may start no process and open no network socket (the README's promise
for ``-m "not e2e"``; ``tests.support.fast_set``): trying fails it with ``NotMarkedE2e``.

Every test runs with ``SKEIN_NO_PLOTS=1``: the gcs runs it starts draw no PNG figures (a test that
checks them deletes it).
"""

from __future__ import annotations

import contextlib
import os
import time
import uuid
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

from gcs.shell.runfiles import NO_PLOTS_ENV
from tests.support.fast_set import forbid_processes_and_sockets
from tests.support.procs import stop

TOKEN_ENV = "SKEIN_TEST_TOKEN"
GRACE_S = 2.0  # a process still exiting when the test ends is not a leak


class LeftRunning(UserWarning):
    """A test left processes running (they were stopped)."""


@pytest.fixture(autouse=True)
def _no_figures(monkeypatch: pytest.MonkeyPatch) -> None:
    """A gcs run here draws no PNG figures (~2.5 s of matplotlib per run, and no test looks at
    them) unless its test asks with ``monkeypatch.delenv(NO_PLOTS_ENV)``, as the paper over UDP does."""
    monkeypatch.setenv(NO_PLOTS_ENV, "1")


@pytest.fixture(autouse=True)
def _fast_set_spawns_nothing(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    if request.node.get_closest_marker("e2e") is None:
        forbid_processes_and_sockets(monkeypatch)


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
            stop(sorted(left))
            warnings.warn(LeftRunning(f"{request.node.nodeid} left {len(left)} process(es) running, stopped now: "
                                      + "; ".join(f"{pid}: {cmd}" for pid, cmd in sorted(left.items()))),
                          stacklevel=1)
