"""``gcs router``: zenoh's router for a bus across hosts. Two zenoh *clients* (which talk only
through a router, never to each other) exchange a sample through it; a bad endpoint is one line."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import threading
from collections.abc import Callable

import pytest
import zenoh

from gcs.bus.node import BusConfig
from tests.support.procs import Child, free_port, on_a_free_port, start

pytestmark = pytest.mark.e2e


def router_on_a_free_port(endpoint: Callable[[int], str], *args: str) -> tuple[Child, str]:
    """``gcs router --listen ENDPOINT`` once it routes (again on another port if that one was taken
    before the router could listen), and the endpoint."""
    def attempt(port: int) -> tuple[Child, str]:
        ep = endpoint(port)
        return start([sys.executable, "-m", "gcs.cli", "router", "--listen", ep, *args], ready="routing on",
                     merge=True), ep
    return on_a_free_port(attempt)


def test_two_clients_talk_through_the_router():
    r, ep = router_on_a_free_port(lambda port: f"tcp/127.0.0.1:{port}")
    try:
        assert f"routing on {ep}" in r.out_lines[0], r.out
        conf = BusConfig.client(ep, mode="client").to_zenoh()
        got = threading.Event()
        with zenoh.open(conf) as sub_session, zenoh.open(BusConfig.client(ep, mode="client").to_zenoh()) as pub:
            sub_session.declare_subscriber("skein/test/x", lambda s: got.set())
            for _ in range(100):  # until the subscription has reached the router
                pub.put("skein/test/x", b"1")
                if got.wait(0.1):
                    break
        assert got.is_set()
    finally:
        r.stop(grace_s=10)
    assert r.returncode == 0, r.out


def test_a_router_that_cannot_listen_is_one_line_and_status_2():
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        ep = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        r = subprocess.run([sys.executable, "-m", "gcs.cli", "router", "--listen", ep],
                           capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"cannot start on {ep}" in r.stderr and ".rs:" not in r.stderr, r.stderr


def test_a_router_beyond_loopback_without_authentication_is_refused():
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "router", "--listen", "tcp/0.0.0.0:7447"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "is not loopback: refusing to listen without authentication" in r.stderr, r.stderr


@pytest.mark.asyncio
async def test_behind_an_authenticating_router_observers_only_watch_and_strangers_see_nothing(tmp_path):
    from gcs.bus.auth import BusAuth
    from tests.gcs.test_gcs_bus_auth import (
        FLEET,
        assert_commands,
        assert_sees_nothing,
        assert_watches_only,
        peer,
        station_bus,
    )

    (tmp_path / "users.txt").write_text("gcs:g-secret\nops:o-secret\nviewer:v-secret\nidle:i-secret\n")
    (tmp_path / "users.txt").chmod(0o600)
    creds = {}
    for user in ("gcs", "ops", "viewer", "idle"):
        creds[user] = tmp_path / f"{user}.txt"
        creds[user].write_text(f"{user}:{user[0]}-secret\n")
        creds[user].chmod(0o600)
    r, listen = router_on_a_free_port(lambda port: f"tcp/0.0.0.0:{port}", "--fleet", FLEET, "--bus-users",
                                      str(tmp_path / "users.txt"), "--bus-station", "gcs", "--bus-commander", "ops",
                                      "--bus-observer", "viewer")
    router = listen.replace("0.0.0.0", "127.0.0.1")
    try:
        assert "routing on" in r.out_lines[0], r.out
        # The station: its own bus on loopback (no auth there), logged in to the router as "gcs".
        station_auth = BusAuth(credentials_file=str(creds["gcs"]))
        async with station_bus(f"tcp/127.0.0.1:{free_port()}", station_auth, connect=(router,)) as (_bus, sink):
            observer, stranger, idle = await asyncio.gather(
                peer(router, "--mode", "client", "--bus-credentials", str(creds["viewer"]), wait_s=6.0),
                peer(router, "--mode", "client", wait_s=2.0),
                peer(router, "--mode", "client", "--bus-credentials", str(creds["idle"]), wait_s=2.0))
            assert_watches_only(observer)
            for out in (stranger, idle):
                assert_sees_nothing(out)
            assert sink.requests == []
            assert_commands(await peer(router, "--mode", "client", "--bus-credentials", str(creds["ops"]), wait_s=6.0))
            assert [(q.verb, q.sysid) for q in sink.requests] == [("land", 1)]
    finally:
        r.stop(grace_s=10)
