"""The asyncio UDP shell on loopback against a scripted vehicle on a real socket."""

import asyncio
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.adapters import ArduPilotAdapter
from gcs.mavlink.commands import CommandTransaction
from gcs.mavlink.link import LinkConfig, LinkManager
from gcs.shell.udp import UdpLink
from tests.support.scripted_peer import ArduPilotPeer
from tests.support.wait import eventually_async


@pytest.mark.e2e
@pytest.mark.asyncio
async def test_arm_over_udp_loopback():
    loop = asyncio.get_running_loop()
    gcs = await UdpLink.open(LinkManager(LinkConfig(streams=())), "127.0.0.1", 0, tick_s=0.01)
    gcs_addr = gcs.transport.get_extra_info("sockname")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    peer = ArduPilotPeer(2)
    try:
        sock.sendto(peer.heartbeat(), gcs_addr)

        async def serve():
            while True:
                data = await loop.sock_recv(sock, 2048)
                reply = peer.receive(data, loop.time())
                if reply:
                    sock.sendto(reply, gcs_addr)

        server = loop.create_task(serve())
        await eventually_async(lambda: 2 in gcs.link.vehicles, 5.0, "vehicle 2's heartbeat", poll_s=0.01)
        async def command() -> CommandTransaction:  # the link's transaction, its ACK over real UDP
            done: asyncio.Future[CommandTransaction] = loop.create_future()
            txn = gcs.link.submit_command(2, ArduPilotAdapter().arm(), gcs.clock())
            txn.add_done_callback(lambda t: done.done() or done.set_result(t))
            gcs.flush(gcs.link.data_to_send())
            return await asyncio.wait_for(done, 2.0)

        txn = await command()
        assert txn.accepted and peer.armed
        peer.prearm_ok = False
        txn = await command()
        assert not txn.accepted and txn.result == mavlink2.MAV_RESULT_FAILED
        assert str(txn.error) == "vehicle 2: MAV_CMD_COMPONENT_ARM_DISARM failed: MAV_RESULT_FAILED"
        server.cancel()
    finally:
        gcs.close()
        sock.close()
