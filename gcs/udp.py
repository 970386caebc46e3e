"""Thin asyncio UDP shell around ``LinkManager`` (the only IO in this part of gcs).

One datagram socket (``udpin``-style: bind and answer whoever speaks), peer id = the sender
address, targeted ``sendto`` per vehicle; plus optional byte-stream links (``tcp``, ``serial``)
opened with mavutil, peer id ``(kind, target, number)``. A timer task calls ``tick`` every ``tick_s``.
``clock`` supplies ``now_s`` (pass a scaled sim clock when running with ``--speedup``).
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable

from gcs.codec import Message
from gcs.commands import CommandSpec, CommandTransaction
from gcs.link import LinkManager, Outgoing
from gcs.tlog import TlogWriter

DEFAULT_TICK_S = 0.02


class UdpLink(asyncio.DatagramProtocol):
    def __init__(
        self,
        link: LinkManager,
        *,
        clock: Callable[[], float] = time.monotonic,
        on_message: Callable[[Message], None] | None = None,
        tlog: TlogWriter | None = None,
    ) -> None:
        self.link = link
        self.clock = clock
        self.on_message = on_message
        self.tlog = tlog
        self.transport: asyncio.DatagramTransport | None = None
        self._ticker: asyncio.Task[None] | None = None
        self.streams: dict[object, object] = {}  # peer id -> mavutil connection (tcp, serial)
        self._stream_fds: list[int] = []

    @classmethod
    async def open(
        cls, link: LinkManager, host: str = "0.0.0.0", port: int = 14550, *, tick_s: float = DEFAULT_TICK_S, **kw
    ) -> UdpLink:
        loop = asyncio.get_running_loop()
        _, proto = await loop.create_datagram_endpoint(lambda: cls(link, **kw), local_addr=(host, port))
        proto._ticker = loop.create_task(proto._tick_forever(tick_s))
        return proto

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._ingest(addr, data)

    def _ingest(self, peer_id: object, data: bytes) -> None:
        for msg in self.link.receive(peer_id, data, self.clock()):
            if self.tlog is not None:
                self.tlog.write_message(msg, time.time())
            if self.on_message is not None:
                self.on_message(msg)
        self.flush(self.link.data_to_send())

    def flush(self, outgoing: list[Outgoing]) -> None:
        if self.transport is None:
            return
        for peer_id, data in outgoing:
            if self.tlog is not None:
                self.tlog.write_packet(data, time.time())
            stream = self.streams.get(peer_id)
            if stream is not None:
                stream.write(data)
            else:
                self.transport.sendto(data, peer_id)  # type: ignore[arg-type]

    def add_stream(self, kind: str, target: str, number: int) -> tuple[str, str, int]:
        """Open a byte-stream vehicle link: ``tcp`` (client to HOST:PORT, e.g. ArduPilot SITL's
        5760) or ``serial`` (DEVICE at BAUD). pymavlink's mavutil only opens the port; the bytes go
        through this link's own codec. Returns the peer id."""
        from pymavlink import mavutil

        if kind == "tcp":
            conn = mavutil.mavlink_connection(f"tcp:{target}:{number}", autoreconnect=True)
            fd = conn.port.fileno()
        elif kind == "serial":
            conn = mavutil.mavlink_connection(target, baud=number)
            fd = conn.fd
        else:
            raise ValueError(f"not a stream endpoint: {kind!r}")
        peer_id = (kind, target, number)
        self.streams[peer_id] = conn
        self.link.add_peer(peer_id)

        def readable() -> None:
            try:
                data = conn.recv(4096)
            except OSError:
                data = b""
            if data:
                self._ingest(peer_id, bytes(data))

        asyncio.get_running_loop().add_reader(fd, readable)
        self._stream_fds.append(fd)
        return peer_id

    def send_to(self, sysid: int, msg: Message) -> None:
        self.flush([self.link.send_to(sysid, msg)])

    def command(self, sysid: int, spec: CommandSpec, **txn_options: object) -> asyncio.Future[CommandTransaction]:
        """Submit a command; the future resolves with the transaction or raises ``CommandError``."""
        fut: asyncio.Future[CommandTransaction] = asyncio.get_running_loop().create_future()
        txn = self.link.submit_command(sysid, spec, self.clock(), **txn_options)

        def done(t: CommandTransaction) -> None:
            if fut.done():
                return
            if t.error is not None:
                fut.set_exception(t.error)
            else:
                fut.set_result(t)

        txn.add_done_callback(done)
        self.flush(self.link.data_to_send())
        return fut

    async def _tick_forever(self, tick_s: float) -> None:
        while True:
            self.flush(self.link.tick(self.clock()))
            await asyncio.sleep(tick_s)

    def close(self) -> None:
        if self._ticker is not None:
            self._ticker.cancel()
        loop = asyncio.get_event_loop()
        for fd in self._stream_fds:
            loop.remove_reader(fd)
        self._stream_fds.clear()
        for conn in self.streams.values():
            with contextlib.suppress(Exception):
                conn.close()  # type: ignore[attr-defined]
        if self.transport is not None:
            self.transport.close()
