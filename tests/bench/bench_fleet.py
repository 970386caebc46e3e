"""Benchmark N vehicle_sim processes at real time, driven like the gcs drives them.

    python -m tests.bench.bench_fleet [--sizes 10 25 50 100] [--window 20] [--speedup 1] [--trees A B]

For each N: N ``vehicle_sim`` OS processes (``--speedup`` 1 unless told), all sending to one UDP
socket of this script — a lightweight load generator standing in for the gcs. Per vehicle it
asks for the gcs's streams (SET_MESSAGE_INTERVAL, from gcs.mavlink.streams: GLOBAL_POSITION_INT
and ATTITUDE at 20 Hz, SYS_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE, HOME_POSITION and
EKF_STATUS_REPORT at 1 Hz, and off the channel-0 SR0_* defaults nothing in the gcs reads, as
``gcs --spawn`` does without an --out station), sends a GCS HEARTBEAT at 1 Hz, puts the vehicle
in GUIDED, arms, takes off to 10 m and then streams SET_POSITION_TARGET_LOCAL_NED velocity +
yaw-rate setpoints (type_mask 1479, 1 m/s north) at 20 Hz, plus one COMMAND_LONG probe per vehicle
every 2 s (its ACK round trip shows how soon a datagram is handled). Incoming packets are read
from the MAVLink 2 header by hand (no CRC, no pymavlink decode): cheap enough for 100 vehicles.

Figures, over a measurement window of ``--window`` wall seconds after every vehicle has climbed:
- CPU per vehicle process: its threads' run time from /proc/<pid>/task/*/schedstat (ns; the clock
  ticks of /proc/<pid>/stat where that is missing), from outside, over the window (mean, max), and
  the load generator's own CPU;
- real-time factor per vehicle: sim time (time_boot_ms of GLOBAL_POSITION_INT) / wall time;
- GLOBAL_POSITION_INT rate per vehicle and the worst p99 gap between two of them (wall ms);
- setpoint → telemetry: how well the vehicles fly the setpoints (north speed in telemetry vs the
  1 m/s asked, worst vehicle), and the command ACK round trip p50/p99/max (ms) over the fleet;
- CPU-seconds per sim-second per vehicle (CPU over the window / sim time it advanced): what a
  vehicle costs, less dependent on the machine's load than a percentage of wall time.

``--trees A B``: the vehicles alternate between source trees A and B (e.g. a worktree of main and
this one), and the CPU per sim-second is printed for each: a before/after comparison under one
and the same load.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import select
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.streams import DEFAULT_STREAMS, UNUSED_STREAMS
from mavwire.header import MAGIC_V2, MIN_FRAME_V2, message_id

M = mavlink2
CLK_TCK = os.sysconf("SC_CLK_TCK")
GUIDED = 4
# What the gcs asks of an ArduPilot vehicle (gcs.mavlink.streams: its streams, and the channel-0
# SR0_* defaults it reads nothing of turned off, as with no --out station).
STREAMS_US = {s.msg_id: s.interval_us for s in DEFAULT_STREAMS + UNUSED_STREAMS
              if s.wanted_from(M.MAV_AUTOPILOT_ARDUPILOTMEGA)}
SETPOINT_HZ = 20.0
PROBE_EVERY_S = 2.0
CRUISE_N_M_S = 1.0
ID_HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
ID_GPI = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
ID_ACK = M.MAVLINK_MSG_ID_COMMAND_ACK
GPI = struct.Struct("<IiiiihhhH")   # time_boot_ms lat lon alt relative_alt vx vy vz hdg
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def cpu_ticks(pid: int) -> int:
    """utime + stime of ``pid`` in clock ticks (0 if it is gone)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return 0
    fields = stat[stat.rindex(b")") + 2:].split()
    return int(fields[11]) + int(fields[12])


def cpu_s(pid: int) -> float:
    """CPU seconds of every thread of ``pid`` so far, to the ns (sum_exec_runtime from
    /proc/<pid>/task/*/schedstat); from the clock ticks of /proc/<pid>/stat where that is missing."""
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
        total = 0
        for tid in tasks:
            with open(f"/proc/{pid}/task/{tid}/schedstat", "rb") as f:
                total += int(f.read().split()[0])
        return total / 1e9
    except (OSError, ValueError, IndexError):
        return cpu_ticks(pid) / CLK_TCK


def free_udp_ports(n: int) -> list[int]:
    socks = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def percentile(xs: list[float], q: float) -> float:
    if not xs:
        return math.nan
    xs = sorted(xs)
    return xs[min(len(xs) - 1, max(0, round(q / 100.0 * (len(xs) - 1))))]


@dataclass
class Peer:
    """One vehicle as the load generator sees it."""

    sysid: int
    port: int
    proc: subprocess.Popen[bytes]
    mav: mavlink2.MAVLink
    addr: tuple[str, int] | None = None
    boot_ms: int = 0
    alt_mm: int = 0
    stage: int = 0            # 0 new, 1 streams asked, 2 GUIDED/arm/takeoff sent, 3 flying
    stage_s: float = 0.0
    setpoint: bytes = b""
    probe: bytes = b""
    probe_sent_s: float | None = None
    rtts_s: list[float] = field(default_factory=list)
    gpi: list[tuple[float, int, int]] = field(default_factory=list)   # (wall, boot_ms, vx_cm_s) in the window
    acks: dict[int, int] = field(default_factory=dict)               # command -> last result
    cpu0: float = 0.0     # CPU seconds (cpu_s) at the window's start and end
    cpu1: float = 0.0
    retries: int = 0
    log: IO[bytes] | None = None

    def pack(self, msg: mavlink2.MAVLink_message) -> bytes:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        return buf


class LoadGen:
    def __init__(self, n: int, speedup: float = 1.0, base_sysid: int = 1, quiet: bool = False,
                 trees: tuple[str, ...] = (REPO,)) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 23)
        self.sock.setblocking(False)
        self.speedup = speedup
        self.quiet = quiet
        self.peers: dict[int, Peer] = {}
        self.measuring = False
        self.rx_packets = 0
        self.max_late_s = 0.0
        gcs_port = self.sock.getsockname()[1]
        ports = free_udp_ports(n)
        self.trees = trees
        for i in range(n):
            sysid = base_sysid + i
            tree = trees[i % len(trees)]  # an A/B run: the vehicles alternate between source trees
            env = dict(os.environ, PYTHONPATH=tree + os.pathsep + os.environ.get("PYTHONPATH", ""))
            cmd = [sys.executable, "-m", "vehicle_sim.cli", "--sysid", str(sysid), "--port", str(ports[i]),
                   "--bind", "127.0.0.1", "--gcs", f"127.0.0.1:{gcs_port}", "--speedup", f"{speedup:g}",
                   "--seed", str(sysid)]
            log = tempfile.TemporaryFile()  # noqa: SIM115  (closed in close(); shown if the vehicle does not fly)
            proc = subprocess.Popen([*cmd, "--log-level", "INFO"], stdout=subprocess.DEVNULL, stderr=log, env=env,
                                    cwd=tree)
            mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
            self.peers[sysid] = Peer(sysid, ports[i], proc, mav, log=log)
        hb = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.heartbeat = bytes(hb.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                   M.MAV_STATE_ACTIVE).pack(hb))

    # --- receive ---------------------------------------------------------------------------
    def drain(self, now: float) -> None:
        sock = self.sock
        while True:
            try:
                data, addr = sock.recvfrom(2048)
            except BlockingIOError:
                return
            self.rx_packets += 1
            if len(data) < MIN_FRAME_V2 or data[0] != MAGIC_V2:
                continue
            peer = self.peers.get(data[5])
            if peer is None:
                continue
            msgid = message_id(data)
            if peer.addr is None:
                peer.addr = addr
            if msgid == ID_GPI:
                payload = data[10:10 + data[1]].ljust(GPI.size, b"\0")   # MAVLink 2 trims trailing zeros
                boot_ms, _lat, _lon, _alt, rel_alt, vx, _vy, _vz, _hdg = GPI.unpack_from(payload)
                peer.boot_ms, peer.alt_mm = boot_ms, rel_alt
                if self.measuring:
                    peer.gpi.append((now, boot_ms, vx))
            elif msgid == ID_ACK:
                payload = data[10:10 + data[1]].ljust(3, b"\0")
                command, result = struct.unpack_from("<HB", payload)
                peer.acks[command] = result
                if command == M.MAV_CMD_REQUEST_MESSAGE and peer.probe_sent_s is not None:
                    if self.measuring:
                        peer.rtts_s.append(now - peer.probe_sent_s)
                    peer.probe_sent_s = None

    def send(self, peer: Peer, data: bytes) -> None:
        if peer.addr is not None:
            with contextlib.suppress(OSError):   # a vehicle that is gone: its figures will show it
                self.sock.sendto(data, peer.addr)

    # --- the per-vehicle script --------------------------------------------------------------
    def advance_script(self, peer: Peer, now: float) -> None:
        if peer.addr is None:
            return
        if peer.stage == 0:
            for msg_id, us in STREAMS_US.items():
                self.send(peer, peer.pack(peer.mav.command_long_encode(
                    peer.sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, us, 0, 0, 0, 0, 0)))
            peer.stage, peer.stage_s = 1, now
        elif peer.stage == 1 and peer.boot_ms > 3000:
            peer.acks.clear()
            self._takeoff(peer)
            peer.stage, peer.stage_s = 2, now
        elif peer.stage == 2:
            if peer.alt_mm > 9000:
                peer.setpoint = peer.pack(peer.mav.set_position_target_local_ned_encode(
                    0, peer.sysid, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0, CRUISE_N_M_S, 0, 0, 0, 0, 0, 0, 0))
                peer.probe = peer.pack(peer.mav.command_long_encode(
                    peer.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_SYSTEM_TIME, 0, 0, 0, 0, 0, 0))
                peer.stage, peer.stage_s = 3, now
            elif ((now - peer.stage_s > 3.0 and peer.acks.get(M.MAV_CMD_NAV_TAKEOFF) != M.MAV_RESULT_ACCEPTED)
                  or now - peer.stage_s > 20.0):
                self._takeoff(peer)   # retry: a command was lost or refused (e.g. not yet locked)
                peer.stage_s = now
                peer.retries += 1

    def _takeoff(self, peer: Peer) -> None:
        for cmd, p1, p2, p7 in ((M.MAV_CMD_DO_SET_MODE, 1, GUIDED, 0), (M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0),
                                (M.MAV_CMD_NAV_TAKEOFF, 0, 0, 10.0)):
            self.send(peer, peer.pack(peer.mav.command_long_encode(peer.sysid, 1, cmd, 0, p1, p2, 0, 0, 0, 0, p7)))

    # --- the loop --------------------------------------------------------------------------
    def run_until(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        t_end = time.monotonic() + timeout_s
        sp_period = 1.0 / (SETPOINT_HZ * self.speedup) if self.speedup < 50 else 1.0 / SETPOINT_HZ
        next_sp = next_hb = next_script = time.monotonic()
        next_probe = time.monotonic() + 0.5
        probe_i = 0
        peers = list(self.peers.values())
        while not done():
            now = time.monotonic()
            if now > t_end:
                stuck = [p for p in peers if p.stage < 3]
                raise RuntimeError(f"timed out waiting for {what}: " + ", ".join(
                    f"{p.sysid}:stage{p.stage}" for p in stuck)[:400] + "".join(
                    f"\n--- vehicle {p.sysid} (stage {p.stage}, boot {p.boot_ms} ms, alt {p.alt_mm} mm, "
                    f"acks {p.acks}, {p.retries} retries):\n{self.log_tail(p)}" for p in stuck[:3]))
            if now >= next_script:
                next_script = now + 0.1
                for p in peers:
                    self.advance_script(p, now)
            if now >= next_hb:
                next_hb += 1.0 / min(self.speedup, 50.0)
                for p in peers:
                    self.send(p, self.heartbeat)
            if now >= next_sp:
                next_sp += sp_period
                if next_sp < now:
                    next_sp = now + sp_period
                for p in peers:
                    if p.setpoint:
                        self.send(p, p.setpoint)
            if now >= next_probe:
                next_probe += PROBE_EVERY_S / len(peers)    # probes spread over the fleet
                probe_i = (probe_i + 1) % len(peers)     # round robin
                p = peers[probe_i]
                if p.probe and p.probe_sent_s is None and self.measuring:
                    p.probe_sent_s = time.monotonic()
                    self.send(p, p.probe)
            timeout = max(0.0, min(next_sp, next_hb, next_script, next_probe) - time.monotonic())
            t_sel = time.monotonic()
            select.select([self.sock], [], [], timeout)
            t_woke = time.monotonic()
            if self.measuring:   # the load generator's own lateness: it is one process among the vehicles
                self.max_late_s = max(self.max_late_s, t_woke - t_sel - timeout)
            self.drain(t_woke)

    def measure(self, window_s: float) -> dict[str, float]:
        for p in self.peers.values():
            p.cpu0 = cpu_s(p.proc.pid)
        me0 = os.times()
        t0 = time.monotonic()
        self.measuring = True
        self.run_until(lambda: time.monotonic() - t0 >= window_s, window_s + 60, "the window")
        self.measuring = False
        wall = time.monotonic() - t0
        me1 = os.times()
        for p in self.peers.values():
            p.cpu1 = cpu_s(p.proc.pid)
        cpus = [100.0 * (p.cpu1 - p.cpu0) / wall for p in self.peers.values()]
        by_tree: dict[str, list[float]] = {}
        rtfs, rates, gaps, speeds, per_sim = [], [], [], [], []
        for p in self.peers.values():
            if len(p.gpi) < 3:
                per_sim.append(math.inf)
                rtfs.append(0.0)
                rates.append(0.0)
                gaps.append(math.inf)
                speeds.append(0.0)
                continue
            (w0, b0, _), (w1, b1, _) = p.gpi[0], p.gpi[-1]
            rtfs.append((b1 - b0) / 1000.0 / (w1 - w0))
            # CPU-seconds per sim-second: what a vehicle costs whatever the machine's load (a starved
            # vehicle runs less sim time on less CPU); sim time over the GLOBAL_POSITION_INTs of the window.
            per_sim.append((p.cpu1 - p.cpu0) / max((b1 - b0) / 1000.0, 1e-9))
            by_tree.setdefault(self.trees[(p.sysid - min(self.peers)) % len(self.trees)], []).append(per_sim[-1])
            rates.append((len(p.gpi) - 1) / (w1 - w0))
            gaps.append(percentile([b[0] - a[0] for a, b in zip(p.gpi, p.gpi[1:], strict=False)], 99) * 1e3)
            speeds.append(statistics.fmean(vx for _, _, vx in p.gpi[len(p.gpi) // 4:]) / 100.0)
        rtts = [r * 1e3 for p in self.peers.values() for r in p.rtts_s]
        return {"n": len(self.peers), "wall_s": wall,
                "cpu_mean": statistics.fmean(cpus), "cpu_max": max(cpus), "cpu_sum": sum(cpus),
                "cpu_per_sim_s_mean": statistics.fmean(per_sim), "cpu_per_sim_s_max": max(per_sim),
                **({f"cpu_per_sim_s {t}": statistics.fmean(v) for t, v in by_tree.items()} if len(by_tree) > 1 else {}),
                "loadgen_cpu": 100.0 * ((me1.user - me0.user) + (me1.system - me0.system)) / wall,
                "rtf_min": min(rtfs), "rtf_mean": statistics.fmean(rtfs),
                "gpi_hz_min": min(rates), "gpi_hz_mean": statistics.fmean(rates), "gap_p99_ms_worst": max(gaps),
                "speed_worst_err": max(abs(s - CRUISE_N_M_S) for s in speeds),
                "rtt_p50_ms": percentile(rtts, 50), "rtt_p99_ms": percentile(rtts, 99),
                "rtt_max_ms": max(rtts, default=math.nan), "probes": len(rtts),
                "rx_per_s": self.rx_packets / wall, "retries": sum(p.retries for p in self.peers.values()),
                "loadgen_late_ms": 1e3 * self.max_late_s}

    @staticmethod
    def log_tail(p: Peer, n: int = 1500) -> str:
        if p.log is None:
            return ""
        p.log.seek(0)
        return p.log.read().decode(errors="replace")[-n:]

    def close(self) -> None:
        for p in self.peers.values():
            if p.proc.poll() is None:
                p.proc.terminate()
        for p in self.peers.values():
            try:
                p.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.proc.kill()
                p.proc.wait()
            if p.log is not None:
                p.log.close()
        self.sock.close()


def run_fleet(n: int, window_s: float, speedup: float = 1.0, settle_s: float = 3.0,
              startup_timeout_s: float = 180.0, trees: tuple[str, ...] = (REPO,)) -> dict[str, float]:
    """Start ``n`` vehicles (alternating between the source ``trees``), fly them, measure for
    ``window_s`` wall seconds; the figures."""
    gen = LoadGen(n, speedup, trees=trees)
    try:
        gen.run_until(lambda: all(p.stage == 3 for p in gen.peers.values()), startup_timeout_s, "take-off")
        t = time.monotonic()
        gen.run_until(lambda: time.monotonic() - t >= settle_s, settle_s + 30, "settling")
        gen.rx_packets = 0
        return gen.measure(window_s)
    finally:
        gen.close()


def print_row(r: dict[str, float]) -> None:
    print(f"N={r['n']:4.0f}  CPU/vehicle mean {r['cpu_mean']:5.2f} % max {r['cpu_max']:5.2f} % "
          f"(all {r['cpu_sum']:5.1f} %, load generator {r['loadgen_cpu']:4.1f} %)  "
          f"CPU-s per sim-s mean {r['cpu_per_sim_s_mean']:.5f} max {r['cpu_per_sim_s_max']:.5f}  "
          f"RTF min {r['rtf_min']:.4f} mean {r['rtf_mean']:.4f}  "
          f"GPI {r['gpi_hz_min']:4.1f}-{r['gpi_hz_mean']:4.1f} Hz, worst p99 gap {r['gap_p99_ms_worst']:5.1f} ms  "
          f"speed err {r['speed_worst_err']:.3f} m/s  "
          f"ACK RTT p50 {r['rtt_p50_ms']:.2f} p99 {r['rtt_p99_ms']:.2f} max {r['rtt_max_ms']:.2f} ms "
          f"({r['probes']:.0f}); {r['retries']:.0f} take-off retries; load generator woke up to "
          f"{r['loadgen_late_ms']:.0f} ms late", flush=True)
    for key, v in r.items():
        if key.startswith("cpu_per_sim_s "):
            print(f"        vehicles of {key.removeprefix('cpu_per_sim_s ')}: CPU-s per sim-s mean {v:.5f}", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 25, 50, 100],
                    help="fleet sizes (default 10 25 50 100)")
    ap.add_argument("--window", type=float, default=20.0, help="measurement window, wall seconds (default 20)")
    ap.add_argument("--settle", type=float, default=3.0, help="wall seconds after take-off before measuring")
    ap.add_argument("--speedup", type=float, default=1.0, help="--speedup of every vehicle (default 1)")
    ap.add_argument("--trees", nargs="+", default=[REPO], metavar="DIR",
                    help="source trees the vehicles alternate between (an A/B comparison under one load: "
                         "e.g. a worktree of main and this one); default: this repository")
    args = ap.parse_args(argv)
    print(f"vehicle_sim fleet at {args.speedup:g}x on {os.cpu_count()} CPUs; gcs-like streams and 20 Hz setpoints; "
          f"{args.window:g} s window", flush=True)
    for n in args.sizes:
        if n > 250:
            raise SystemExit("at most 250 vehicles (MAVLink system ids)")
        print_row(run_fleet(n, args.window, args.speedup, args.settle, trees=tuple(args.trees)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
