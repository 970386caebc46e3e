"""The fast set starts no process and opens no network socket (the README's ``-m "not e2e"``).

``forbid_processes_and_sockets`` (used by tests/conftest.py for every test without the ``e2e``
mark) makes spawning — ``subprocess`` (and so asyncio's subprocesses), ``os.fork``,
``os.posix_spawn``, ``os.system`` — and binding, connecting or sending on an IP socket raise
``NotMarkedE2e``, and so does opening a zenoh session (its sockets are native, not Python's).
Unix socket pairs (an asyncio loop's self-pipe) stay allowed.
"""

from __future__ import annotations

import os
import socket
import subprocess
from collections.abc import Callable
from typing import Any

import pytest

IP_FAMILIES = (socket.AF_INET, socket.AF_INET6)
SPAWNERS = ("fork", "forkpty", "posix_spawn", "posix_spawnp", "system")
SOCKET_CALLS = ("bind", "connect", "connect_ex", "sendto")


class NotMarkedE2e(AssertionError):
    """A test without the ``e2e`` mark started a process or used a network socket."""


def _refusal(what: str) -> NotMarkedE2e:
    return NotMarkedE2e(f"{what} in a test not marked e2e (mark it @pytest.mark.e2e: the fast set starts no "
                        "process and opens no socket)")


def _refuse(what: str) -> Callable[..., Any]:
    def refused(*_args: object, **_kw: object) -> Any:
        raise _refusal(what)
    return refused


def _ip_only(name: str, original: Callable[..., Any]) -> Callable[..., Any]:
    def guarded(self: socket.socket, *args: object, **kw: object) -> Any:
        if self.family in IP_FAMILIES:
            raise _refusal(f"socket.{name} on {self.family.name}")
        return original(self, *args, **kw)
    return guarded


def forbid_processes_and_sockets(monkeypatch: pytest.MonkeyPatch) -> None:
    """Until ``monkeypatch`` undoes it: no child process, no IP socket use."""
    monkeypatch.setattr(subprocess.Popen, "_execute_child", _refuse("starting a process"))
    for name in SPAWNERS:
        if hasattr(os, name):
            monkeypatch.setattr(os, name, _refuse(f"os.{name}"))
    for name in SOCKET_CALLS:
        monkeypatch.setattr(socket.socket, name, _ip_only(name, getattr(socket.socket, name)))
    monkeypatch.setattr("zenoh.open", _refuse("opening a zenoh session"))
