"""A plain pymavlink ground station for a real SITL fleet that all send to one UDP port, as
``../shared/sitl/run-ardupilot PORT`` starts it (every vehicle ``--serial0 udpclient:127.0.0.1:PORT``).

What a user's MAVProxy would be here, for the benchmarks: one socket bound to 127.0.0.1:PORT,
each vehicle's address learnt from its packets (one parser per address), every packet received
written to a tlog (``gcs.shell.tlog``, the gcs's own format: ``tests.bench.tlog_rms`` reads it),
a 1 Hz HEARTBEAT to every vehicle heard, commands with retries, parameters set and read back,
the mission protocol's upload side (``tests.support.missions.upload``), and a forwarding of one
vehicle's messages to others — what MAVProxy does between its links, and what ArduCopter's FOLLOW
mode needs: a follower sees only what arrives on its own links (reference §4.3).
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.shell.tlog import TlogWriter
from tests.support import missions
from tests.support.wait import eventually

M = mavlink2
Msg = Any  # a pymavlink message (pymavlink ships no types)


@dataclass
class Forward:
    """Send ``msg_type`` from ``src`` on to ``to`` at most ``max_hz`` times a second by the sender's
    clock (``time_boot_ms``; 0: every one), as it arrives."""

    src: int
    msg_type: str
    to: tuple[int, ...]
    max_hz: float = 0.0
    last_boot_s: float = -1e9
    sent: list[float] = field(default_factory=list)  # the forwarded messages' time_boot_ms, s (the rate seen)

    def rate_hz(self) -> float:
        s = self.sent
        return (len(s) - 1) / (s[-1] - s[0]) if len(s) > 2 and s[-1] > s[0] else 0.0


class Station:
    """Ground station ``sysid``/``compid`` on 127.0.0.1:``port``, logging to ``tlog``."""

    def __init__(self, port: int, tlog: Path, sysid: int = 255, compid: int = 190) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.log = TlogWriter(tlog)
        self.parsers: dict[tuple[str, int], mavlink2.MAVLink] = {}
        self.addr: dict[int, tuple[str, int]] = {}
        self.latest: dict[tuple[int, str], Msg] = {}
        self.texts: list[tuple[int, str]] = []
        self.acks: list[Msg] = []
        self.params: dict[tuple[int, str], float] = {}   # every PARAM_VALUE heard (a vector's set echoes 3)
        self.forwards: list[Forward] = []
        self._hb_s = 0.0

    def close(self) -> None:
        self.sock.close()
        self.log.close()

    def __enter__(self) -> Station:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- wire -------------------------------------------------------------------------------------
    def send(self, sysid: int, msg: Msg) -> None:
        data = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(data, self.addr[sysid])
        self.log.write_packet(data, time.time())

    def pump(self, timeout: float = 0.02) -> None:
        """Receive (and log, and forward) whatever arrives within ``timeout``; heartbeats at 1 Hz."""
        now = time.monotonic()
        if now - self._hb_s >= 1.0:
            self._hb_s = now
            for s in list(self.addr):
                self.send(s, self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                       M.MAV_STATE_ACTIVE))
        end = now + timeout
        while True:
            r, _, _ = select.select([self.sock], [], [], max(0.0, end - time.monotonic()))
            if not r:
                return
            data, addr = self.sock.recvfrom(65535)
            parser = self.parsers.get(addr)
            if parser is None:
                parser = self.parsers[addr] = mavlink2.MAVLink(None)
                parser.robust_parsing = True
            for m in parser.parse_buffer(data) or []:
                self._received(m, addr)

    def _received(self, m: Msg, addr: tuple[str, int]) -> None:
        kind, src = m.get_type(), m.get_srcSystem()
        if kind == "BAD_DATA":
            return
        wall = time.time()
        self.log.write_packet(bytes(m.get_msgbuf()), wall)
        self.addr[src] = addr
        self.latest[(src, kind)] = m
        if kind == "COMMAND_ACK":
            self.acks.append(m)
        elif kind == "STATUSTEXT":
            self.texts.append((src, m.text))
        elif kind == "PARAM_VALUE":
            self.params[(src, m.param_id)] = float(m.param_value)
        for f in self.forwards:
            if f.src != src or f.msg_type != kind:
                continue
            boot = m.time_boot_ms * 1e-3
            if f.max_hz <= 0 or boot - f.last_boot_s >= 0.95 / f.max_hz:
                f.last_boot_s = boot
                f.sent.append(boot)
                for to in f.to:
                    if to in self.addr:
                        self.sock.sendto(bytes(m.get_msgbuf()), self.addr[to])

    def get(self, sysid: int, kind: str) -> Msg | None:
        return self.latest.get((sysid, kind))

    def wait(self, what: str, pred: Callable[[], object], timeout: float) -> None:
        self.pump()
        eventually(pred, timeout, what, between=self.pump, detail=lambda: f"last texts {self.texts[-6:]}")

    # -- requests ---------------------------------------------------------------------------------
    def command(self, sysid: int, command: int, *params: float, timeout: float = 6.0) -> int:
        """COMMAND_LONG, resent up to 4 times (confirmation += 1); the COMMAND_ACK's result."""
        p = [*params, *[0.0] * (7 - len(params))]
        for confirmation in range(4):
            self.acks.clear()
            self.send(sysid, self.mav.command_long_encode(sysid, 1, command, confirmation, *p))
            deadline = time.monotonic() + timeout / 4
            while time.monotonic() < deadline:
                self.pump()
                for a in self.acks:
                    if a.get_srcSystem() == sysid and a.command == command:
                        return int(a.result)
        raise RuntimeError(f"vehicle {sysid}: no COMMAND_ACK for command {command}; texts {self.texts[-6:]}")

    def interval(self, sysid: int, msg_id: int, hz: float) -> int:
        return self.command(sysid, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    def set_mode(self, sysid: int, mode: int) -> int:
        return self.command(sysid, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def set_param(self, sysid: int, name: str, value: float, timeout: float = 6.0) -> float:
        """PARAM_SET until the vehicle echoes PARAM_VALUE ``name``; returns the value it holds."""
        self.params.pop((sysid, name), None)
        for _ in range(4):
            self.send(sysid, self.mav.param_set_encode(sysid, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
            deadline = time.monotonic() + timeout / 4
            while time.monotonic() < deadline:
                self.pump()
                if (sysid, name) in self.params:
                    return self.params[(sysid, name)]
        raise RuntimeError(f"vehicle {sysid}: parameter {name} not echoed (unknown to it?)")

    def upload(self, sysid: int, items: list[missions.Item], timeout: float = 3.0) -> int:
        """The mission upload (tests.support.missions.upload) over this link; the MISSION_ACK type."""
        def send(msg: Msg) -> list[Msg]:
            for kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"):
                self.latest.pop((sysid, kind), None)
            self.send(sysid, msg)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                self.pump()
                got = [m for k in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK")
                       if (m := self.get(sysid, k)) is not None]
                if got:
                    return got[:1]
            raise RuntimeError(f"vehicle {sysid}: mission upload stalled after {msg.get_type()}")

        return missions.upload(send, items, target=(sysid, 1))

    def rel_alt_m(self, sysid: int) -> float:
        g = self.get(sysid, "GLOBAL_POSITION_INT")
        return g.relative_alt * 1e-3 if g is not None else float("nan")

    def mode(self, sysid: int) -> int | None:
        hb = self.get(sysid, "HEARTBEAT")
        return int(hb.custom_mode) if hb is not None else None

    def armed(self, sysid: int) -> bool:
        hb = self.get(sysid, "HEARTBEAT")
        return hb is not None and bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
