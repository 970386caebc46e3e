"""``gcs router``: zenoh's router for a bus across hosts. Two zenoh *clients* (which talk only
through a router, never to each other) exchange a sample through it; a bad endpoint is one line."""

from __future__ import annotations

import subprocess
import sys
import threading

import pytest
import zenoh
from wire import free_tcp_port

from gcs.bus.node import BusConfig

pytestmark = pytest.mark.e2e


def test_two_clients_talk_through_the_router():
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    r = subprocess.Popen([sys.executable, "-m", "gcs.cli", "router", "--listen", ep],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert r.stdout is not None
        first = r.stdout.readline()
        assert f"routing on {ep}" in first, first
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
        r.terminate()
        assert r.wait(timeout=10) == 0


def test_a_router_that_cannot_listen_is_one_line_and_status_2():
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "router", "--listen", "tcp/10.255.255.1:7447"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "cannot start on tcp/10.255.255.1:7447" in r.stderr and ".rs:" not in r.stderr, r.stderr
