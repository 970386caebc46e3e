"""Extra link endpoints: a tcp client link (ArduPilot SITL 5760 style) and --out forwarding."""

from __future__ import annotations

import asyncio
import contextlib
import socket
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.config import ENDPOINT_KINDS, parse_endpoint
from gcs.mavlink.link import LinkConfig, LinkManager
from gcs.shell.udp import UdpLink
from tests.support.procs import GCS_LISTENING, start
from tests.support.scripted_peer import ArduPilotPeer
from tests.support.wait import eventually, eventually_async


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
        await eventually_async(lambda: 7 in link.vehicles, 5.0, "vehicle 7's heartbeat over tcp")
        assert link.vehicles[7].peer_id == peer_id
        gcs.send_to(7, mavlink2.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        async def receive() -> None:
            with contextlib.suppress(TimeoutError):
                data = await asyncio.wait_for(loop.sock_recv(conn, 4096), 0.1)
                seen.extend(m.get_type() for m in rx.parse_buffer(data) or [])
        await eventually_async(lambda: "COMMAND_LONG" in seen and "HEARTBEAT" in seen, 10.0,
                               "the command and the gcs's heartbeat over tcp", between=receive, detail=lambda: seen)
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
             "--log-dir", str(tmp_path), "--listen", "udpin:127.0.0.1:0",
             "--out", f"udp:127.0.0.1:{port}"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60,
        )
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


@pytest.mark.e2e
@pytest.mark.asyncio
async def test_tcp_endpoint_reconnects_after_the_peer_drops_without_blocking_the_loop():
    loop = asyncio.get_running_loop()
    accepted: asyncio.Queue = asyncio.Queue()

    async def on_client(reader, writer):
        await accepted.put((reader, writer))

    server = await asyncio.start_server(on_client, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    link = LinkManager(LinkConfig(streams=()))
    events: list[str] = []
    gcs = await UdpLink.open(link, "127.0.0.1", 0, tick_s=0.01, on_event=events.append, tcp_reconnect_s=0.05)
    peer = ArduPilotPeer(7)
    rx = mavlink2.MAVLink(None)

    async def wait_for(predicate, what: str, timeout_s: float = 5.0) -> None:
        await eventually_async(predicate, timeout_s, what, poll_s=0.01, detail=lambda: f"events {events}")

    async def command_arrives(reader) -> bool:
        gcs.send_to(7, mavlink2.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        got: list[str] = []

        async def receive() -> None:
            with contextlib.suppress(TimeoutError):
                data = await asyncio.wait_for(reader.read(4096), 0.1)
                got.extend(m.get_type() for m in rx.parse_buffer(data) or [])
        return await eventually_async(lambda: "COMMAND_LONG" in got, 5.0, "the command over tcp", between=receive)

    try:
        peer_id = gcs.add_stream("tcp", "127.0.0.1", port)
        stream = gcs.streams[peer_id]
        reader, writer = await asyncio.wait_for(accepted.get(), 5)
        writer.write(peer.heartbeat())
        await wait_for(lambda: 7 in link.vehicles, "vehicle 7")
        assert await command_arrives(reader)
        # The peer drops the connection and stops listening (a SITL restarting).
        writer.write(peer.heartbeat()[:7])  # half a packet, then gone
        await writer.drain()
        writer.close()
        server.close()
        await server.wait_closed()
        await wait_for(lambda: not stream.connected, "the drop")
        # While it is down (connection refused every 50 ms), the loop keeps running on time.
        worst_lag = 0.0
        for _ in range(20):
            t = loop.time()
            await asyncio.sleep(0.01)
            worst_lag = max(worst_lag, loop.time() - t - 0.01)
        assert worst_lag < 0.05, worst_lag
        gcs.send_to(7, mavlink2.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))  # dropped, no error
        assert stream.dropped_bytes > 0
        # The peer is back on the same port: the link reconnects by itself, same peer id, same vehicle.
        server = await asyncio.start_server(on_client, "127.0.0.1", port)
        reader, writer = await asyncio.wait_for(accepted.get(), 5)
        heard_before = link.vehicles[7].last_heartbeat_s
        writer.write(peer.heartbeat())
        await wait_for(lambda: link.vehicles[7].last_heartbeat_s > heard_before, "a HEARTBEAT after reconnect")
        assert link.vehicles[7].peer_id == peer_id and stream.connects == 2
        assert await command_arrives(reader)
        assert [e.split(": ")[1].split(" (")[0] for e in events if "cannot connect" not in e] == [
            "connected", "connection lost", "reconnected"], events
        assert sum("cannot connect" in e for e in events) == 1, events  # said once, not every retry
        writer.close()
    finally:
        gcs.close()
        server.close()


@pytest.mark.e2e
def test_out_routes_both_ways_a_station_there_reads_a_vehicles_parameter(tmp_path):
    """As MAVProxy's outputs: a QGC on --out can talk to a vehicle through the gcs."""
    import time

    qgc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    qgc.bind(("127.0.0.1", 0))
    qgc.settimeout(0.2)
    proc = start([sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--speedup", "5", "--duration", "20",
                  "--log-dir", str(tmp_path), "--listen", "udpin:127.0.0.1:0",
                  "--out", f"udp:127.0.0.1:{qgc.getsockname()[1]}"], ready=GCS_LISTENING, merge=True)
    try:
        mav = mavlink2.MAVLink(None, srcSystem=250, srcComponent=190)  # another station, not the gcs
        rx = mavlink2.MAVLink(None)
        got: list[mavlink2.MAVLink_message] = []
        next_ask = 0.0

        def ask_and_receive() -> None:
            nonlocal next_ask
            if time.monotonic() >= next_ask:
                next_ask = time.monotonic() + 0.5
                req = mav.param_request_read_encode(2, 1, b"WPNAV_SPEED", -1)
                qgc.sendto(req.pack(mav), ("127.0.0.1", proc.port))
            try:
                data = qgc.recv(65536)
            except TimeoutError:
                return
            got.extend(m for m in rx.parse_buffer(data) or []
                       if m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == 2 and m.param_id == "WPNAV_SPEED")
        eventually(lambda: got, 40, "a PARAM_VALUE from vehicle 2 back through --out", between=ask_and_receive)
        assert got[0].param_value > 0
    finally:
        proc.stop(grace_s=60)  # SIGTERM: lands what flies, then stops its vehicles (a kill would orphan them)
        qgc.close()
