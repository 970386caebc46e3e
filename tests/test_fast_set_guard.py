"""The fast set (``-m "not e2e"``) starts no process and opens no network socket: tests/conftest.py
fails a test without the ``e2e`` mark that tries (these tests are unmarked, so the guard is on)."""

from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys

import pytest

from tests.support.fast_set import NotMarkedE2e


def test_starting_a_process_fails_an_unmarked_test() -> None:
    with pytest.raises(NotMarkedE2e):
        subprocess.run([sys.executable, "-c", "pass"], check=False)
    with pytest.raises(NotMarkedE2e):
        os.system("true")


def test_an_asyncio_subprocess_fails_an_unmarked_test() -> None:
    async def spawn() -> None:
        await asyncio.create_subprocess_exec(sys.executable, "-c", "pass")

    with pytest.raises(NotMarkedE2e):
        asyncio.run(spawn())


@pytest.mark.parametrize("kind", [socket.SOCK_DGRAM, socket.SOCK_STREAM])
def test_an_ip_socket_fails_an_unmarked_test(kind: int) -> None:
    with socket.socket(socket.AF_INET, kind) as s, pytest.raises(NotMarkedE2e):
        s.bind(("127.0.0.1", 0))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s, pytest.raises(NotMarkedE2e):
        s.sendto(b"x", ("127.0.0.1", 9))


def test_a_zenoh_session_fails_an_unmarked_test() -> None:
    import zenoh

    with pytest.raises(NotMarkedE2e):
        zenoh.open(zenoh.Config())


def test_a_unix_socket_pair_is_allowed() -> None:
    a, b = socket.socketpair()  # what an asyncio loop makes for itself
    with a, b:
        a.sendall(b"x")
        assert b.recv(1) == b"x"


@pytest.mark.e2e
def test_an_e2e_test_may_start_a_process() -> None:
    assert subprocess.run([sys.executable, "-c", "pass"], check=False).returncode == 0
