"""Thin asyncio UDP shell around ``LinkManager`` (the only IO in this part of gcs).

One datagram socket (``udpin``-style: bind and answer whoever speaks), peer id = the sender
address, targeted ``sendto`` per vehicle; plus optional byte-stream links, peer id
``(kind, target, number)``: ``tcp`` (an asyncio client that reconnects by itself, see
``TcpStream``) and ``serial`` (opened with mavutil, read by an event-loop reader). A timer task
calls ``tick`` every ``tick_s``. ``clock`` supplies ``now_s`` (pass a scaled sim clock when
running with ``--speedup``). ``on_event`` hears about stream links going down and up.

Nothing here fails silently: an exception from ``on_message`` or the tlog, a socket error, a
serial read error or a failing timer tick is counted in the link's rate-limited drop log
(``LinkManager.note_drop``: one line per (peer, kind) per ~5 s) and the link carries on.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import time
from collections.abc import Callable
from typing import Any, Protocol, cast

from gcs.mavlink.codec import Message
from gcs.mavlink.drops import DropKind, PeerId
from gcs.mavlink.link import LinkManager, Outgoing
from gcs.shell.tlog import TlogWriter

logger = logging.getLogger(__name__)

DEFAULT_TICK_S = 0.02
TCP_RECONNECT_S = 1.0  # between connection attempts (mavutil's reconnect_delay; MAVProxy retries too)
RCVBUF_BYTES = 4 << 20  # the listener's receive buffer (the kernel caps it at net.core.rmem_max): 100 vehicles
# send ~4000 datagrams/s, ~1 KB of buffer each; the default 208 KB overflowed in a 50 ms stall
TCP_MAX_BUFFERED_BYTES = 1 << 20  # a peer that stops reading loses our bytes past this, like a datagram

TIMER_PEER = "timer"  # the peer id under which tick errors are counted
UDP_SOCKET_PEER = "udp socket"


class ByteStream(Protocol):
    """A byte-stream vehicle link: ``TcpStream`` or a mavutil serial connection."""

    def write(self, data: bytes) -> object: ...

    def close(self) -> None: ...


def _log_task_death(task: asyncio.Task[None]) -> None:
    """A background task must not die unseen: log why it ended (not for a cancel)."""
    if task.cancelled():
        return
    exc = task.exception()
    if exc is not None:
        logger.error("%s stopped: %s: %s", task.get_name(), type(exc).__name__, exc,
                     exc_info=exc if logger.isEnabledFor(logging.DEBUG) else None)


class TcpStream:
    """A TCP client link that reconnects: connect, read until EOF or error, wait, connect again.

    Nothing blocks the event loop (pymavlink's ``mavtcp`` reconnects with ``time.sleep`` inside
    ``recv`` and gives up after a few tries). The peer id stays the same across reconnects, so
    the vehicle behind it is the same vehicle: its link-loss timer simply stops when HEARTBEATs
    come again. While it is down, ``write`` drops the bytes (commands are retried by their
    transactions; setpoints are a stream). ``connects`` counts successful connections.
    """

    def __init__(self, owner: UdpLink, peer_id: PeerId, host: str, port: int, *,
                 reconnect_s: float = TCP_RECONNECT_S) -> None:
        self.owner = owner
        self.peer_id = peer_id
        self.host, self.port = host, port
        self.reconnect_s = reconnect_s
        self.connects = 0
        self.dropped_bytes = 0
        self._writer: asyncio.StreamWriter | None = None
        self._task = asyncio.get_running_loop().create_task(self._run(), name=f"tcp link {host}:{port}")
        self._task.add_done_callback(_log_task_death)

    @property
    def name(self) -> str:
        return f"tcp:{self.host}:{self.port}"

    @property
    def connected(self) -> bool:
        return self._writer is not None and not self._writer.is_closing()

    def write(self, data: bytes) -> None:
        w = self._writer
        if w is None or w.is_closing() or w.transport.get_write_buffer_size() > TCP_MAX_BUFFERED_BYTES:
            self.dropped_bytes += len(data)
            return
        w.write(data)

    async def _run(self) -> None:
        said_down = False
        while True:
            try:
                reader, writer = await asyncio.open_connection(self.host, self.port)
            except OSError as exc:
                if not said_down:
                    self.owner.event(f"{self.name}: cannot connect ({exc.strerror or exc}); "
                                     f"retrying every {self.reconnect_s:g} s")
                    said_down = True
                await asyncio.sleep(self.reconnect_s)
                continue
            sock = writer.get_extra_info("socket")
            if sock is not None:
                try:
                    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                except OSError as exc:  # not fatal: only latency
                    logger.debug("%s: cannot set TCP_NODELAY: %s", self.name, exc)
            self.owner.link.add_peer(self.peer_id).reset_rx()
            self._writer = writer
            self.connects += 1
            said_down = False
            self.owner.event(f"{self.name}: {'connected' if self.connects == 1 else 'reconnected'}")
            why = "closed by the peer"
            try:
                while True:
                    data = await reader.read(4096)
                    if not data:
                        break
                    self.owner._ingest(self.peer_id, data)
            except OSError as exc:
                why = exc.strerror or str(exc)
            finally:
                self._writer = None
                writer.close()
            logger.info("%s: connection lost (%s)", self.name, why)
            self.owner.event(f"{self.name}: connection lost ({why}); reconnecting")
            await asyncio.sleep(self.reconnect_s)

    def close(self) -> None:
        self._task.cancel()
        if self._writer is not None:
            self._writer.close()
            self._writer = None


class UdpLink(asyncio.DatagramProtocol):
    def __init__(
        self,
        link: LinkManager,
        *,
        clock: Callable[[], float] = time.monotonic,
        on_message: Callable[[Message], None] | None = None,
        tlog: TlogWriter | None = None,
        on_event: Callable[[str], None] | None = None,
        tcp_reconnect_s: float = TCP_RECONNECT_S,
        on_message_from: Callable[[PeerId, Message], None] | None = None,
    ) -> None:
        self.link = link
        self.clock = clock
        self.on_message = on_message
        self.on_message_from = on_message_from  # the same, with the peer it came from (for routing)
        self.on_event = on_event
        self.tcp_reconnect_s = tcp_reconnect_s
        self.tlog = tlog
        self.transport: asyncio.DatagramTransport | None = None
        self._ticker: asyncio.Task[None] | None = None
        self.streams: dict[PeerId, ByteStream] = {}  # peer id -> TcpStream or mavutil serial connection
        self._stream_fds: list[int] = []

    @classmethod
    async def open(
        cls, link: LinkManager, host: str = "0.0.0.0", port: int = 14550, *, tick_s: float = DEFAULT_TICK_S,
        **kw: Any,
    ) -> UdpLink:
        loop = asyncio.get_running_loop()
        _, proto = await loop.create_datagram_endpoint(lambda: cls(link, **kw), local_addr=(host, port))
        sock = proto.transport.get_extra_info("socket") if proto.transport is not None else None
        if sock is not None:
            try:  # a fleet's burst while the loop is busy must wait in the kernel, not be dropped there
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
            except OSError as exc:  # not fatal: the default buffer
                logger.debug("cannot set SO_RCVBUF to %d: %s", RCVBUF_BYTES, exc)
        proto._ticker = loop.create_task(proto._tick_forever(tick_s), name="gcs link ticker")
        proto._ticker.add_done_callback(_log_task_death)
        return proto

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._ingest(addr, data, datagram=True)

    def error_received(self, exc: Exception) -> None:
        # e.g. ICMP port unreachable for a vehicle that is not up yet: counted, rate-limited.
        self.link.note_drop(UDP_SOCKET_PEER, DropKind.SOCKET_ERROR, self.clock(), detail=f"{type(exc).__name__}: {exc}",
                            level=logging.INFO)

    def event(self, text: str) -> None:
        if self.on_event is not None:
            self.on_event(text)

    def _ingest(self, peer_id: PeerId, data: bytes, *, datagram: bool = False) -> None:
        now_s = self.clock()
        for msg in self.link.receive(peer_id, data, now_s, datagram=datagram):
            try:
                if self.tlog is not None:
                    self.tlog.write_message(msg, time.time())
                if self.on_message is not None:
                    self.on_message(msg)
                if self.on_message_from is not None:
                    self.on_message_from(peer_id, msg)
            except Exception as exc:  # a bug in a callback: the other messages and the link carry on
                self.link.note_drop(peer_id, DropKind.HANDLER_ERROR, now_s, error=exc,
                                    detail=f"{msg.get_type()} from sysid {msg.get_srcSystem()}: "
                                           f"{type(exc).__name__}: {exc}")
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
                self.transport.sendto(data, cast(tuple[str, int], peer_id))

    def add_stream(self, kind: str, target: str, number: int) -> tuple[str, str, int]:
        """Open a byte-stream vehicle link: ``tcp`` (client to HOST:PORT, e.g. ArduPilot SITL's
        5760; connects in the background and reconnects whenever the peer drops, see
        ``TcpStream``) or ``serial`` (DEVICE at BAUD, opened with pymavlink's mavutil). The bytes
        go through this link's own codec. Returns the peer id. Needs a running event loop."""
        peer_id = (kind, target, number)
        if kind == "tcp":
            self.link.add_peer(peer_id)
            self.streams[peer_id] = TcpStream(self, peer_id, target, number, reconnect_s=self.tcp_reconnect_s)
            return peer_id
        if kind != "serial":
            raise ValueError(f"not a stream endpoint: {kind!r}")
        from pymavlink import mavutil

        conn = mavutil.mavlink_connection(target, baud=number)
        fd = conn.fd
        self.streams[peer_id] = conn
        self.link.add_peer(peer_id)

        def readable() -> None:
            try:
                data = conn.recv(4096)
            except OSError as exc:
                self.link.note_drop(peer_id, DropKind.READ_ERROR, self.clock(), detail=f"{type(exc).__name__}: {exc}")
                return
            if data:
                self._ingest(peer_id, bytes(data))

        asyncio.get_running_loop().add_reader(fd, readable)
        self._stream_fds.append(fd)
        return peer_id

    def send_to(self, sysid: int, msg: Message) -> None:
        self.flush([self.link.send_to(sysid, msg)])

    async def _tick_forever(self, tick_s: float) -> None:
        while True:
            now_s = self.clock()
            try:
                self.flush(self.link.tick(now_s))
            except Exception as exc:  # a bug in a timer or a callback: the heartbeats must go on
                self.link.note_drop(TIMER_PEER, DropKind.TICK_ERROR, now_s, detail=f"{type(exc).__name__}: {exc}",
                                    error=exc, level=logging.ERROR)
            await asyncio.sleep(tick_s)

    def close(self) -> None:
        if self._ticker is not None:
            self._ticker.cancel()
        loop = asyncio.get_event_loop()
        for fd in self._stream_fds:
            loop.remove_reader(fd)
        self._stream_fds.clear()
        for peer_id, conn in self.streams.items():
            try:
                conn.close()
            except Exception as exc:  # closing is best effort; say what failed
                logger.debug("closing the stream link %r failed: %s", peer_id, exc, exc_info=True)
        if self.transport is not None:
            self.transport.close()
