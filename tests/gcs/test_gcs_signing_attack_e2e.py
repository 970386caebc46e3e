"""Signed links under attack, on real processes: three vehicle_sim and a gcs, all signing.

Vehicle 2 talks to the gcs through a wire the attacker taps (a UDP relay in this test that
records every datagram both ways). The attacker, from its own address:

- **relays** vehicle 2's signed packets to the gcs: one in ten originals is held back and sent
  from the attacker's address instead (a valid signature with a fresh timestamp, from elsewhere —
  the case that diverted 200 setpoints in issue 12), and every packet is resent 1.5 s later
  (a replay);
- **replays** the gcs's signed setpoints and commands to vehicle 2 1.5 s after they were sent, and
  after the mission (fleet landed and disarmed) every captured COMMAND_LONG (mode, arm, take-off);
- meanwhile an ``--out`` station sends unsigned commands (LAND to vehicle 2) and checks that
  everything forwarded to it is signed with the key.

Nothing may work: no setpoint or anything else goes to the attacker, the mission flies to the end,
vehicle 2 stays disarmed after the replayed ARM/take-off, the replays are counted as replays by
both sides, and the gcs logs the attacker's and the out station's rejected packets once each.
"""

from __future__ import annotations

import hashlib
import random
import re
import select
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.config import load_config
from gcs.shell.spawn import vehicle_command
from tests.support.procs import GCS_LISTENING, Child, start, stop
from tests.support.short_flights import FAST_LANDING, default_with
from tests.support.wait import eventually

pytestmark = pytest.mark.e2e

M = mavlink2
PASSPHRASE = "attack-test passphrase"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()
SPEEDUP = 5.0
LOOP = "127.0.0.1"
REPLAY_AFTER_S = 1.5


def udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((LOOP, 0))
    return s


def parse(data: bytes) -> list[mavlink2.MAVLink_message]:
    rx = mavlink2.MAVLink(None)
    rx.robust_parsing = True
    try:
        return [m for m in (rx.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
    except Exception:
        return []


def signed_with_key(msg: mavlink2.MAVLink_message) -> bool:
    buf = bytes(msg.get_msgbuf())
    return (len(buf) > 13 and buf[0] == M.PROTOCOL_MARKER_V2 and bool(buf[2] & M.MAVLINK_IFLAG_SIGNED)
            and hashlib.sha256(KEY + buf[:-6]).digest()[:6] == buf[-6:])


class TappedWire(threading.Thread):
    """Vehicle 2 <-> gcs through us; the attacker's socket on the side. Counts what reaches the attacker."""

    def __init__(self, gcs_addr: tuple[str, int]) -> None:
        super().__init__(daemon=True)
        self.gcs_addr = gcs_addr
        self.vehicle_side = udp()  # vehicle 2's --gcs
        self.gcs_side = udp()  # what the gcs sees as vehicle 2
        self.attacker = udp()
        self.attacker_port = self.attacker.getsockname()[1]
        self.vehicle_addr: tuple[str, int] | None = None
        self.rng = random.Random(12)
        self.pending: list[tuple[float, socket.socket, bytes, tuple[str, int]]] = []  # (due, from, data, to)
        self.to_vehicle: list[bytes] = []  # captured gcs -> vehicle 2
        self.at_attacker: Counter[str] = Counter()
        self.sent = Counter[str]()
        self.vehicle_armed: list[tuple[float, bool]] = []  # vehicle 2's HEARTBEATs seen on the wire
        self.stop_flag = threading.Event()

    def run(self) -> None:
        socks = [self.vehicle_side, self.gcs_side, self.attacker]
        while not self.stop_flag.is_set():
            now = time.monotonic()
            due = [p for p in self.pending if p[0] <= now]
            self.pending = [p for p in self.pending if p[0] > now]
            for _, sock, data, to in due:
                sock.sendto(data, to)
            readable, _, _ = select.select(socks, [], [], 0.01)
            for s in readable:
                data, addr = s.recvfrom(65535)
                if s is self.vehicle_side:
                    self._from_vehicle(data, addr, now)
                elif s is self.gcs_side:
                    self._from_gcs(data, now)
                else:
                    for m in parse(data):
                        self.at_attacker[m.get_type()] += 1

    def _from_vehicle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        self.vehicle_addr = addr
        for m in parse(data):
            if m.get_type() == "HEARTBEAT":
                self.vehicle_armed.append((now, bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)))
        if self.rng.random() < 0.1:  # held back on the wire, relayed from the attacker's address
            self.attacker.sendto(data, self.gcs_addr)
            self.sent["relayed"] += 1
        else:
            self.gcs_side.sendto(data, self.gcs_addr)
        self.pending.append((now + REPLAY_AFTER_S, self.attacker, data, self.gcs_addr))
        self.sent["replayed to gcs"] += 1

    def _from_gcs(self, data: bytes, now: float) -> None:
        if self.vehicle_addr is None:
            return
        self.vehicle_side.sendto(data, self.vehicle_addr)
        self.to_vehicle.append(data)
        self.pending.append((now + REPLAY_AFTER_S, self.attacker, data, self.vehicle_addr))
        self.sent["replayed to vehicle"] += 1

    def replay_commands(self) -> int:
        """After the mission: every captured COMMAND_LONG (mode, arm, take-off) again, from the attacker."""
        assert self.vehicle_addr is not None
        n = 0
        for data in self.to_vehicle:
            if any(m.get_type() == "COMMAND_LONG" for m in parse(data)):
                self.attacker.sendto(data, self.vehicle_addr)
                n += 1
        return n

    def close(self) -> None:
        self.stop_flag.set()
        self.join(timeout=5)
        for s in (self.vehicle_side, self.gcs_side, self.attacker):
            s.close()


class OutStation(threading.Thread):
    """An --out station without the key: counts what it gets (and whether it is signed), sends LANDs."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.sock = udp()
        self.port = self.sock.getsockname()[1]
        self.got: Counter[str] = Counter()
        self.gcs_addr: tuple[str, int] | None = None
        self.mav = mavlink2.MAVLink(None, srcSystem=250, srcComponent=190)
        self.stop_flag = threading.Event()

    def run(self) -> None:
        last = 0.0
        while not self.stop_flag.is_set():
            r, _, _ = select.select([self.sock], [], [], 0.05)
            if r:
                data, addr = self.sock.recvfrom(65535)
                self.gcs_addr = addr
                for m in parse(data):
                    self.got["signed" if signed_with_key(m) else f"unsigned {m.get_type()}"] += 1
            if self.gcs_addr is not None and time.monotonic() - last > 1.0:
                last = time.monotonic()
                land = self.mav.command_long_encode(2, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
                self.sock.sendto(land.pack(self.mav), self.gcs_addr)
                self.got["lands sent"] += 1

    def close(self) -> None:
        self.stop_flag.set()
        self.join(timeout=5)
        self.sock.close()


def test_relayed_and_replayed_signed_packets_divert_nothing_and_command_nothing(tmp_path: Path) -> None:
    keyfile = tmp_path / "swarm.key"
    keyfile.write_text(PASSPHRASE + "\n")
    config = default_with(tmp_path, FAST_LANDING)  # the default fleet, landing at 1.5 m/s
    cfg = load_config(config)
    replayed = 0
    out = OutStation()
    vehicles: dict[int, Child] = {}
    gcs = wire = None
    try:
        out.start()
        gcs = start([sys.executable, "-m", "gcs.cli", "--headless", "--config", str(config),
                     "--listen", f"udpin:{LOOP}:0", "--speedup", f"{SPEEDUP:g}", "--duration", "15",
                     "--log-dir", str(tmp_path / "run"), "--signing-key-file", str(keyfile),
                     "--out", f"udp:{LOOP}:{out.port}"], ready=GCS_LISTENING)
        assert gcs.port is not None
        wire = TappedWire((LOOP, gcs.port))
        wire.start()
        for v in cfg.fleet.vehicles:
            to_port = wire.vehicle_side.getsockname()[1] if v.sysid == 2 else gcs.port
            cmd = vehicle_command(cfg, v.sysid, LOOP, to_port, 0, SPEEDUP)
            vehicles[v.sysid] = Child([*cmd, "--signing-key-file", str(keyfile)])
        assert gcs.finish(240) == 0, gcs.out[-3000:] + gcs.err[-2000:]  # the formation flew and landed

        # Vehicle 2 is down and disarmed: the captured ARM / take-off / mode commands, replayed.
        assert wire.vehicle_armed and not wire.vehicle_armed[-1][1]
        replayed = wire.replay_commands()
        assert replayed >= 3  # mode, arm, take-off at least
        t0 = time.monotonic()

        def after() -> list[bool]:
            return [armed for t, armed in wire.vehicle_armed if t > t0]
        # three heartbeats of vehicle 2 sent after the replays: it has handled them (commands at once)
        eventually(lambda: len(after()) >= 3, 20.0, "three heartbeats of vehicle 2 after the replay",
                   detail=after)
        assert not any(after()), after()  # heard it, still disarmed
    finally:
        stop(gcs or [], *vehicles.values(), grace_s=10)  # SIGTERM: each vehicle prints its counters
        outputs = {sysid: p.out for sysid, p in vehicles.items()}
        if wire is not None:
            wire.close()
        out.close()

    m2 = re.search(r"dropped (\d+) unsigned, (\d+) badly signed, (\d+) replayed packets", outputs[2])
    assert m2, outputs[2]
    print(f"attack: {dict(wire.sent)}; at the attacker: {dict(wire.at_attacker)}; vehicle 2: {m2.group(0)}; "
          f"out station: {dict(out.got)}; COMMAND_LONGs replayed after landing: {replayed}")
    # Nothing was diverted: not one datagram of any kind went to the attacker.
    assert sum(wire.at_attacker.values()) == 0, wire.at_attacker
    assert wire.sent["relayed"] > 20 and wire.sent["replayed to vehicle"] > 100, wire.sent
    # Vehicle 2 dropped the replays as replays (and accepted no command from them: it stayed disarmed).
    assert m2 and int(m2.group(3)) >= wire.sent["replayed to vehicle"] * 0.9, outputs[2]
    # The gcs logged the attacker's replays and the out station's unsigned packets, once each.
    attacker = f"('127.0.0.1', {wire.attacker_port})"
    assert gcs is not None and wire is not None
    lines = [ln for ln in gcs.out_lines if "signing: dropping" in ln]
    assert sum(attacker in ln and "replayed" in ln for ln in lines) == 1, lines
    assert sum(f"('127.0.0.1', {out.port})" in ln and "unsigned" in ln for ln in lines) == 1, lines
    # What was forwarded to the out station was signed with the key; its LANDs did nothing.
    assert out.got["signed"] > 100 and not [k for k in out.got if k.startswith("unsigned")], out.got
    assert out.got["lands sent"] >= 5


@pytest.mark.parametrize(("mode", "signing", "answered", "said"), [
    ("signed", True, False, "dropping unsigned packets"),
    ("none", True, False, "dropping unsigned packets"),  # dropped as unsigned before it could be routed
    ("any", True, True, None),
    ("none", False, False, "not forwarded (link.out_commands = none)"),
])
def test_what_an_unsigned_out_station_may_send_is_configured(tmp_path: Path, mode: str, signing: bool,
                                                             answered: bool, said: str | None) -> None:
    """``--out-commands``: an --out station without the key asks vehicle 1 for a parameter. Only
    ``any`` forwards it (signed by the gcs on the way, so the signing vehicle takes it); ``signed``
    and ``none`` drop it as unsigned and say so once; without signing ``none`` still forwards nothing."""
    keyfile = tmp_path / "swarm.key"
    keyfile.write_text(PASSPHRASE + "\n")
    station = udp()
    port = station.getsockname()[1]
    mav = mavlink2.MAVLink(None, srcSystem=250, srcComponent=190)
    ask = mav.param_request_read_encode(1, 1, b"FOLL_DIST_MAX", -1)
    got: Counter[str] = Counter()
    config = default_with(tmp_path, FAST_LANDING)  # the default fleet, landing at 1.5 m/s
    gcs = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--config", str(config),
         "--listen", f"udpin:{LOOP}:0", "--speedup", f"{SPEEDUP:g}", "--duration", "5",
         "--log-dir", str(tmp_path / "run"),
         *(["--signing-key-file", str(keyfile)] if signing else []),
         "--out", f"udp:{LOOP}:{port}", "--out-commands", mode],
        text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        gcs_addr = None
        last = 0.0
        while gcs.poll() is None and time.monotonic() < deadline:
            r, _, _ = select.select([station], [], [], 0.05)
            if r:
                data, gcs_addr = station.recvfrom(65535)
                for m in parse(data):
                    if m.get_type() == "PARAM_VALUE" and m.param_id == "FOLL_DIST_MAX":
                        got["answer"] += 1
                    got["signed" if signed_with_key(m) else "unsigned"] += 1
            if gcs_addr is not None and time.monotonic() - last > 0.5:
                last = time.monotonic()
                station.sendto(ask.pack(mav), gcs_addr)
                got["asked"] += 1
        out, err = gcs.communicate(timeout=60)
    finally:
        if gcs.poll() is None:
            gcs.kill()
            gcs.communicate()
        station.close()
    assert gcs.returncode == 0, out[-3000:] + err[-2000:]
    assert got["asked"] >= 5, got
    assert (got["signed"] > 100 and got["unsigned"] == 0) if signing else got["unsigned"] > 100, got
    assert (got["answer"] > 0) is answered, got
    lines = [ln for ln in out.splitlines() if f"('127.0.0.1', {port})" in ln]
    if said is None:
        assert lines == [], lines
    else:
        assert len(lines) == 1 and said in lines[0], lines
