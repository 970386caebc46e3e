"""The link emulator's process shell (gcs.shell.linkem): the command line in-process, then real
UDP through ``python -m gcs.shell.linkem`` (e2e: free ports on 127.0.0.1, every process stopped
also on failure). What arrives is checked against the seeded model itself: the proxy feeds its
``ImpairedPath`` the datagrams in the order they arrive, so which ones are lost and duplicated is
known exactly; delays are checked against their bounds."""

from __future__ import annotations

import re
import select
import signal
import socket
import struct
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.impairment import ImpairedPath, Impairment
from gcs.shell import linkem
from tests.support.procs import Child, stop
from tests.support.short_flights import FAST_LANDING, default_with
from tests.support.wait import eventually

LOOPBACK = "127.0.0.1"
READY_TIMEOUT_S = 10.0


# --- the command line, in-process ---------------------------------------------------------------

def test_help_documents_every_flag(capsys):
    with pytest.raises(SystemExit) as e:
        linkem.main(["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    parser = linkem.build_parser()
    flags = {s for a in parser._actions for s in a.option_strings if s.startswith("--")}
    assert len(flags) > 30
    for flag in flags:
        assert flag in text, flag
    for word in ("exit status", "SIGUSR1", "uniform", "--spawn"):
        assert word in text


@pytest.mark.parametrize("argv", [
    ["--loss", "1.5"], ["--loss", "x"], ["--delay-ms", "-3"], ["--blackout", "35:30"], ["--listen", "nocolon"],
    ["--to", "127.0.0.1:0"], ["--max-sources", "0"], ["--loss", "0.6", "--loss-burst", "1"], ["--bogus"],
    ["--up-jitter-ms", "nan"],
])
def test_bad_input_is_one_line_and_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        linkem.main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("linkem: error:"), err
    assert "Traceback" not in err


@pytest.mark.e2e
def test_a_port_in_use_is_one_line_and_exit_2(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOOPBACK, 0))
        port = s.getsockname()[1]
        assert linkem.main(["--listen", f"{LOOPBACK}:{port}"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"cannot listen on {LOOPBACK}:{port}" in err, err


def test_flags_make_one_impairment_per_direction():
    args = linkem.build_parser().parse_args([
        "--loss", "20%", "--delay-ms", "100", "--jitter-ms", "30", "--seed", "7", "--blackout", "30:35",
        "--down-loss", "0.05", "--up-duplicate", "0.1", "--up-blackout", "1:2", "--up-blackout", "5:6",
        "--in-order", "--no-down-in-order", "--down-seed", "42"])
    up, down = linkem.impairments(args)
    assert up == Impairment(loss=0.2, delay_s=0.1, jitter_s=0.03, duplicate=0.1, blackouts=[(1, 2), (5, 6)],
                            in_order=True, seed=7)
    assert down == Impairment(loss=0.05, delay_s=0.1, jitter_s=0.03, blackouts=[(30, 35)], seed=42)
    up, down = linkem.impairments(linkem.build_parser().parse_args(["--seed", "3"]))
    assert (up.seed, down.seed) == (3, 4) and up.transparent and down.transparent


# --- real UDP through the command ----------------------------------------------------------------

class Proxy:
    """A running ``python -m gcs.shell.linkem`` (a ``Child``): its start-up lines and its port; the
    lines it prints later are taken in order (``next_lines``)."""

    def __init__(self, child: Child) -> None:
        self.child = child
        self._taken = 0
        self.lines = self.next_lines(3)
        m = re.match(r"linkem: listening on 127\.0\.0\.1:(\d+) ", self.lines[0])
        assert m, self.lines
        self.port = int(m.group(1))

    @property
    def addr(self) -> tuple[str, int]:
        return (LOOPBACK, self.port)

    def next_lines(self, n: int, timeout_s: float = READY_TIMEOUT_S) -> list[str]:
        """The next ``n`` lines it prints (AssertionError if it exits or ``timeout_s`` passes first)."""
        want = self._taken + n

        def printed() -> bool:
            assert len(self.child.out_lines) >= want or self.child.poll() is None, (
                f"linkem exited ({self.child.returncode}): {self.child.out}")
            return len(self.child.out_lines) >= want
        eventually(printed, timeout_s, f"{n} more line(s) from linkem", detail=lambda: self.child.out)
        lines, self._taken = self.child.out_lines[self._taken:want], want
        return lines

    def stop(self, sig: int = signal.SIGTERM) -> str:
        """SIGTERM (or ``sig``); what it printed since the lines taken (it must exit 0)."""
        self.child.send_signal(sig)
        assert self.child.finish(10) == 0, self.child.out
        return "\n".join(self.child.out_lines[self._taken:])


@pytest.fixture
def start_proxy() -> Iterator:
    children: list[Child] = []

    def start(to_port: int, *flags: str) -> Proxy:
        children.append(Child([sys.executable, "-m", "gcs.shell.linkem", "--listen", f"{LOOPBACK}:0",
                               "--to", f"{LOOPBACK}:{to_port}", *flags], merge=True))
        return Proxy(children[-1])

    try:
        yield start
    finally:
        stop(children)


@pytest.fixture
def sockets() -> Iterator:
    opened: list[socket.socket] = []

    def udp() -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        opened.append(s)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        s.bind((LOOPBACK, 0))
        s.setblocking(False)
        return s

    try:
        yield udp
    finally:
        for s in opened:
            s.close()


def counters(out: str, direction: str) -> dict[str, int]:
    line = next(x for x in reversed(out.splitlines()) if x.startswith(f"linkem {direction} ("))
    return {k.replace(" ", "_"): int(v) for v, k in
            [(m.group(2), m.group(1)) for m in re.finditer(r"([a-z][a-z ]*?) (\d+)", line.split(": ", 1)[1])]}


def drain(sock: socket.socket) -> Iterator[tuple[bytes, tuple[str, int]]]:
    while True:
        try:
            yield sock.recvfrom(65535)
        except BlockingIOError:
            return


N = 2000
SEND_EVERY_S = 0.0005
UP = Impairment(loss=0.2, delay_s=0.05, jitter_s=0.01, duplicate=0.05, seed=1)
DOWN = Impairment(loss=0.1, delay_s=0.02, seed=2)
SLACK_S = 0.05  # how late the proxy's timers and this loop may be on a loaded machine


@pytest.mark.e2e
def test_numbered_datagrams_show_the_configured_loss_delay_and_duplication(start_proxy, sockets):
    gcs, vehicle = sockets(), sockets()
    proxy = start_proxy(gcs.getsockname()[1], "--loss", "0.2", "--delay-ms", "50", "--jitter-ms", "10",
                        "--up-duplicate", "0.05", "--down-delay-ms", "20", "--down-jitter-ms", "0",
                        "--down-loss", "0.1", "--seed", "1")
    assert proxy.lines[1].strip() == f"linkem up (vehicles -> gcs): {UP.describe()}"
    assert proxy.lines[2].strip() == f"linkem down (gcs -> vehicles): {DOWN.describe()}"
    # What the model says will happen: the up path sees our datagrams in sending order; the down
    # path sees the gcs's echoes in the order the gcs got them.
    up_model = ImpairedPath(UP)
    expected_up = Counter({i: len(up_model.feed(b"x", 0.0)) for i in range(N)})
    expected_up = +expected_up

    up_lat: list[float] = []
    got_up: Counter[int] = Counter()
    echoed: list[int] = []
    down_lat: list[float] = []
    got_down: Counter[int] = Counter()
    gcs_peers: set[tuple[str, int]] = set()
    down_model = ImpairedPath(DOWN)
    expected_down: Counter[int] = Counter()

    sent = 0
    start = time.monotonic()
    deadline = start + 20.0
    while (sum(got_up.values()) < sum(expected_up.values()) or sum(got_down.values()) < sum(expected_down.values())
           or sent < N):
        now = time.monotonic()
        assert now < deadline, (sent, sum(got_up.values()), sum(expected_up.values()), sum(got_down.values()))
        while sent < N and now >= start + sent * SEND_EVERY_S:
            vehicle.sendto(struct.pack("<Id", sent, time.monotonic()), proxy.addr)
            sent += 1
        select.select([gcs, vehicle], [], [], SEND_EVERY_S)
        for data, addr in drain(gcs):
            t = time.monotonic()
            i, t_sent = struct.unpack("<Id", data)
            up_lat.append(t - t_sent)
            got_up[i] += 1
            gcs_peers.add(addr)
            gcs.sendto(struct.pack("<Id", i, t), addr)  # echo, stamped with our receive time
            echoed.append(i)
            expected_down[i] += len(down_model.feed(b"x", 0.0))
        for data, _ in drain(vehicle):
            i, t_echo = struct.unpack("<Id", data)
            down_lat.append(time.monotonic() - t_echo)
            got_down[i] += 1

    out = proxy.stop()
    assert got_up == expected_up
    assert got_down == expected_down
    assert len(gcs_peers) == 1 and proxy.addr not in gcs_peers  # the vehicle's own upstream socket
    assert 0.05 * N < N - len(got_up) < 0.35 * N and sum(got_up.values()) - len(got_up) > 0.01 * N
    assert min(up_lat) >= 0.04 and max(up_lat) <= 0.06 + SLACK_S
    assert 0.045 <= sorted(up_lat)[len(up_lat) // 2] <= 0.055 + SLACK_S / 2
    assert min(down_lat) >= 0.02 and max(down_lat) <= 0.02 + SLACK_S

    up, down = counters(out, "up"), counters(out, "down")
    assert up["received"] == N and up["delivered"] == sum(got_up.values())
    assert up["dropped"] == N - len(got_up) and up["duplicated"] == up_model.counters.duplicated
    assert down["received"] == len(echoed) and down["delivered"] == sum(got_down.values())
    assert up["pending"] == down["pending"] == up["send_errors"] == 0


@pytest.mark.e2e
def test_each_vehicle_gets_its_own_upstream_and_the_oldest_is_evicted(start_proxy, sockets):
    gcs = sockets()
    vehicles = [sockets() for _ in range(3)]
    proxy = start_proxy(gcs.getsockname()[1], "--max-sources", "2")
    peer_of: dict[int, tuple[str, int]] = {}

    def exchange(k: int) -> tuple[str, int]:
        """Vehicle k says hello; the gcs answers whoever it came from; vehicle k (only) hears it."""
        vehicles[k].sendto(b"hello %d" % k, proxy.addr)
        assert select.select([gcs], [], [], 5.0)[0]
        data, addr = gcs.recvfrom(100)
        assert data == b"hello %d" % k
        gcs.sendto(b"reply %d" % k, addr)
        assert select.select([vehicles[k]], [], [], 5.0)[0]
        assert vehicles[k].recvfrom(100) == (b"reply %d" % k, proxy.addr)
        return addr

    for k in range(2):
        peer_of[k] = exchange(k)
    assert exchange(0) == peer_of[0]           # the same vehicle keeps its upstream
    assert peer_of[0] != peer_of[1]            # distinct peers for the gcs
    peer_of[2] = exchange(2)                   # a third: vehicle 1 (least recently heard) is evicted
    assert len(set(peer_of.values())) == 3
    assert exchange(0) == peer_of[0]
    assert exchange(1) not in peer_of.values()  # it comes back on a new upstream
    assert not any(list(drain(v)) for v in vehicles)  # nobody heard anybody else's reply
    out = proxy.stop(signal.SIGINT)
    assert "linkem sources: 2 active, 4 seen, 2 evicted (max 2)" in out, out


@pytest.mark.e2e
def test_a_blackout_drops_everything_and_sigusr1_prints_the_counters(start_proxy, sockets):
    gcs, vehicle = sockets(), sockets()
    proxy = start_proxy(gcs.getsockname()[1], "--blackout", "0:3600")
    for i in range(100):
        vehicle.sendto(b"%d" % i, proxy.addr)
    # No sleep for correctness: ask for the counters until the proxy has seen all 100.
    up: dict[str, int] = {}

    def seen_all() -> bool:
        proxy.child.send_signal(signal.SIGUSR1)
        up.update(counters("\n".join(proxy.next_lines(3)), "up"))
        return up["received"] == 100
    eventually(seen_all, 10.0, "the proxy's counters showing all 100 received", detail=lambda: up)
    assert up["dropped"] == up["blackout"] == 100 and up["delivered"] == 0
    assert not select.select([gcs], [], [], 0.0)[0]
    out = proxy.stop()
    assert counters(out, "up")["blackout"] == 100


# --- a vehicle_sim through the proxy ----------------------------------------------------------

@pytest.mark.e2e
def test_vehicle_sim_through_20_percent_loss_still_heartbeats_and_arms(start_proxy, sockets):
    gcs = sockets()
    proxy = start_proxy(gcs.getsockname()[1], "--loss", "0.2", "--delay-ms", "20", "--jitter-ms", "5",
                        "--seed", "5")
    # --speedup 4: the vehicle refuses to arm until its GPS fix, ~5 sim seconds after boot
    vsim = Child([sys.executable, "-m", "vehicle_sim.cli", "--sysid", "1", "--port", "0", "--bind", LOOPBACK,
                  "--gcs", f"{LOOPBACK}:{proxy.port}", "--speedup", "4"], stdout=subprocess.DEVNULL,
                 stderr=subprocess.DEVNULL)
    try:
        mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=mavlink2.MAV_COMP_ID_MISSIONPLANNER)
        parser = mavlink2.MAVLink(None)
        heartbeats = 0
        acks: list[int] = []
        attempts = 0
        peer = None
        next_send = 0.0
        deadline = time.monotonic() + 15.0
        while mavlink2.MAV_RESULT_ACCEPTED not in acks:
            now = time.monotonic()
            assert now < deadline, (heartbeats, attempts, acks)
            if peer is not None and now >= next_send:  # GCS heartbeat + arm, every 0.5 s until accepted
                gcs.sendto(mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                                mavlink2.MAV_STATE_ACTIVE).pack(mav), peer)
                gcs.sendto(mav.command_long_encode(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, attempts,
                                                   1, 0, 0, 0, 0, 0, 0).pack(mav), peer)
                attempts += 1
                next_send = now + 0.5
            select.select([gcs], [], [], 0.05)
            for data, addr in drain(gcs):
                for msg in parser.parse_buffer(data) or []:
                    if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 1:
                        heartbeats += 1
                        peer = addr
                    elif msg.get_type() == "COMMAND_ACK" and msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
                        acks.append(msg.result)
        assert heartbeats >= 1 and peer != proxy.addr
    finally:
        vsim.stop()
    out = proxy.stop()
    up, down = counters(out, "up"), counters(out, "down")
    assert up["dropped"] > 0 and up["delivered"] > 0 and down["received"] >= attempts
    assert "1 active, 1 seen" in out


@pytest.mark.e2e
def test_spawn_puts_the_emulator_between_its_vehicles_and_the_gcs(tmp_path):
    """``gcs --spawn --link-emulator FLAGS``: the spawned vehicles reach the gcs only through the
    emulator (it dropped some of their datagrams), the mission flies through 10 % loss, and the
    emulator's counters end up in vehicles.log."""
    config = default_with(tmp_path / "config", FAST_LANDING)  # the default fleet, landing at 1.5 m/s
    r = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--config", str(config), "--speedup", "5",
         "--duration", "15", "--log-dir", str(tmp_path), "--listen", "udpin:127.0.0.1:0",
         "--link-emulator", "--loss 0.1 --delay-ms 10 --jitter-ms 3 --seed 2"],
        capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr
    assert "[gcs] link emulator between the vehicles and the gcs: UDP 127.0.0.1:" in r.stdout
    log = (tmp_path / "vehicles.log").read_text()
    up = re.search(r"linkem up \(vehicles -> gcs\): received (\d+), delivered (\d+), dropped (\d+)", log)
    assert up is not None, log[-2000:]
    received, delivered, dropped = map(int, up.groups())
    assert received > 1000 and dropped > 0.05 * received and delivered + dropped == received, up.group(0)
    assert log.count("stopped at sim time") == 3


def test_link_emulator_flags_are_checked_before_anything_starts(capsys):
    from gcs.cli import main

    assert main(["--headless", "--spawn", "--link-emulator", "--loss 1.5"]) == 2
    assert "--link-emulator: argument --loss" in capsys.readouterr().err
    assert main(["--headless", "--link-emulator", "--loss 0.1"]) == 2
    assert "--link-emulator needs --spawn" in capsys.readouterr().err
    assert main(["--headless", "--spawn", "--link-emulator", "--to 127.0.0.1:1"]) == 2
    assert "--listen and --to are the gcs's to choose" in capsys.readouterr().err
