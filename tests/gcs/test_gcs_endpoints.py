"""Extra link endpoints: a tcp client link (ArduPilot SITL 5760 style) and --out forwarding."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from scripted_peer import ArduPilotPeer

from gcs.config import ENDPOINT_KINDS, parse_endpoint
from gcs.link import LinkConfig, LinkManager
from gcs.spawn import free_udp_port
from gcs.udp import UdpLink


def test_parse_stream_endpoints():
    assert parse_endpoint("tcp:127.0.0.1:5760", ENDPOINT_KINDS) == ("tcp", "127.0.0.1", 5760)
    assert parse_endpoint("serial:/dev/ttyUSB0:115200", ENDPOINT_KINDS) == ("serial", "/dev/ttyUSB0", 115200)
    with pytest.raises(ValueError):
        parse_endpoint("tcp:127.0.0.1:99999", ENDPOINT_KINDS)


@pytest.mark.e2e
@pytest.mark.asyncio
async def test_tcp_endpoint_discovers_a_vehicle_and_targets_it():
    loop = asyncio.get_running_loop()
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.setblocking(False)
    port = server.getsockname()[1]
    link = LinkManager(LinkConfig(streams=()))
    gcs = await UdpLink.open(link, "127.0.0.1", 0, tick_s=0.01)
    peer = ArduPilotPeer(7)
    try:
        accept = loop.create_task(loop.sock_accept(server))
        peer_id = gcs.add_stream("tcp", "127.0.0.1", port)  # connects at once: the server listens
        conn, _ = await asyncio.wait_for(accept, 5)
        conn.setblocking(False)
        await loop.sock_sendall(conn, peer.heartbeat())
        rx = mavlink2.MAVLink(None)
        seen: list[str] = []
        for _ in range(100):
            await asyncio.sleep(0.02)
            if 7 in link.vehicles:
                break
        assert link.vehicles[7].peer_id == peer_id
        gcs.send_to(7, mavlink2.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        for _ in range(100):
            try:
                data = await asyncio.wait_for(loop.sock_recv(conn, 4096), 0.1)
            except TimeoutError:
                continue
            seen += [m.get_type() for m in rx.parse_buffer(data) or []]
            if "COMMAND_LONG" in seen and "HEARTBEAT" in seen:
                break
        assert "HEARTBEAT" in seen and "COMMAND_LONG" in seen, seen
        conn.close()
    finally:
        gcs.close()
        server.close()


@pytest.mark.e2e
@pytest.mark.slow
def test_out_forwards_every_vehicles_traffic(tmp_path):
    watcher = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    watcher.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    watcher.bind(("127.0.0.1", 0))
    watcher.setblocking(False)
    port = watcher.getsockname()[1]
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--speedup", "10", "--duration", "3",
             "--log-dir", str(tmp_path), "--listen", f"udpin:127.0.0.1:{free_udp_port()}",
             "--out", f"udp:127.0.0.1:{port}"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stdout
        rx = mavlink2.MAVLink(None)
        heartbeats: set[int] = set()
        types: set[str] = set()
        while True:
            try:
                data = watcher.recv(65536)
            except BlockingIOError:
                break
            for m in rx.parse_buffer(data) or []:
                types.add(m.get_type())
                if m.get_type() == "HEARTBEAT":
                    heartbeats.add(m.get_srcSystem())
        assert heartbeats == {1, 2, 3}, heartbeats
        assert {"GLOBAL_POSITION_INT", "ATTITUDE"} <= types
    finally:
        watcher.close()
