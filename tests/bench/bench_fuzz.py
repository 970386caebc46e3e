"""Strangers on the link (issue 12): fuzzed datagrams and spoofed sysids/addresses at a flying fleet.

    python -m tests.bench.bench_fuzz [--datagrams 1000000] [--addresses 10000] [--speedup 1] [--rate HZ]

``gcs --headless --spawn`` flies the default 3-vehicle formation; meanwhile attacker sockets on
many loopback addresses (127.a.b.c, each its own source) send, to the gcs's port and to vehicle
1's port:

- random bytes, truncated and bit-flipped copies of real MAVLink 2 frames, frames with bad CRCs,
  and (at the gcs only) valid frames from random sysids, the fleet's own among them;
- valid HEARTBEATs (GCS and autopilot types) claiming random sysids, the fleet's own among them
  (1..3: a stranger claiming a live vehicle's sysid from another address), one per address.

Measured and printed: the datagrams sent, whether the gcs and the vehicle are still alive and the
mission still completes (exit 0, formation flown), their resident memory before and after (the
gcs keeps bounded state for unknown peers), and how many datagrams came back to the attacker
addresses from the gcs (the target is 0: strangers get nothing) and from the vehicle (an
autopilot answers a GCS that talks to it unsigned, as ArduPilot does; bounded by what it heard).
Nothing here asserts: ``tests/gcs/test_gcs_fuzz_e2e.py`` runs a small size with tolerances.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import re
import select
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.procs import GCS_LISTENING

REPO = Path(__file__).resolve().parents[2]


@dataclass
class FuzzResult:
    datagrams: int
    addresses: int
    gcs_alive_after: bool
    vehicle_alive_after: bool
    gcs_rc: int | None
    gcs_ok: bool
    gcs_rss_kb: tuple[int, int]
    vehicle_rss_kb: tuple[int, int]
    back_from_gcs: int
    back_from_vehicle: int
    wall_s: float
    tail: str


def rss_kb(pid: int) -> int:
    with contextlib.suppress(OSError):
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def _frames(rng: random.Random) -> list[bytes]:
    """A few real MAVLink 2 frames to mutate (what a vehicle and a GCS send)."""
    mav = mavlink2.MAVLink(None, srcSystem=rng.randint(1, 255), srcComponent=1)
    msgs = [
        mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3),
        mav.global_position_int_encode(1000, 0, 0, 0, 0, 0, 0, 0, 0),
        mav.command_long_encode(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0),
        mav.set_position_target_local_ned_encode(0, 1, 1, 9, 1479, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0.5),
        mav.param_set_encode(1, 1, b"FS_GCS_ENABLE", 0, 9),
        mav.statustext_encode(6, b"hello"),
    ]
    return [bytes(m.pack(mav)) for m in msgs]


def junk(rng: random.Random, frames: list[bytes], *, valid: bool = True) -> bytes:
    """One fuzzed datagram; ``valid``: valid frames (from any sysid) among them too."""
    kind = rng.randrange(5 if valid else 4)
    if kind == 0:
        return rng.randbytes(rng.randint(1, 300))
    f = bytearray(rng.choice(frames))
    if kind == 1:  # truncated
        return bytes(f[:rng.randint(1, len(f) - 1)])
    if kind == 2:  # bit flips
        for _ in range(rng.randint(1, 4)):
            i = rng.randrange(len(f))
            f[i] ^= 1 << rng.randrange(8)
        return bytes(f)
    if kind == 3:  # a bad CRC on an otherwise valid frame
        f[-1] ^= 0xFF
        return bytes(f)
    return bytes(f) * rng.randint(2, 5) + rng.randbytes(rng.randint(0, 20))  # several frames and trailing junk


def spoofed_heartbeat(rng: random.Random, sysid: int) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=rng.choice((1, 190)))
    if rng.random() < 0.5:
        msg = mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                   mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)
    else:
        msg = mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return bytes(msg.pack(mav))


def _address(i: int) -> str:
    return f"127.{10 + (i >> 16) % 200}.{(i >> 8) & 255}.{1 + (i & 255) % 254}"


def fuzz(datagrams: int, addresses: int, *, speedup: float = 5.0, seed: int = 1, log_dir: Path,
         batch: int = 500, duration_s: float = 60.0, rate_hz: float | None = None,
         config: Path | None = None) -> FuzzResult:
    rng = random.Random(seed)
    frames = _frames(rng)
    log_dir.mkdir(parents=True, exist_ok=True)
    out_path = log_dir.parent / f"{log_dir.name}-gcs.out"  # a file, not a pipe: a pipe nobody reads blocks the gcs
    out_file = out_path.open("w")
    gcs = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--speedup", f"{speedup:g}",
         "--duration", f"{duration_s:g}", "--log-dir", str(log_dir), "--listen", "udpin:127.0.0.1:0",
         *(["--config", str(config)] if config is not None else [])],
        stdout=out_file, stderr=subprocess.STDOUT, text=True, cwd=REPO)
    t0 = time.monotonic()
    back_gcs = back_vehicle = 0
    vpid = 0
    gcs_rss = vehicle_rss = (0, 0)
    sent = 0
    try:
        deadline = time.monotonic() + 120
        while "phase fly" not in out_path.read_text():  # fuzz a fleet that flies
            if gcs.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("gcs did not fly the formation: " + out_path.read_text()[-2000:])
            time.sleep(0.1)
        listening = re.search(GCS_LISTENING, out_path.read_text())  # the port it bound (no bind race)
        assert listening is not None, "the gcs's port not in its output"
        gcs_port = int(listening["port"])
        m = re.search(r"sysid 1 \(\w+\) on udp 127\.0\.0\.1:(\d+) ", (log_dir / "vehicles.log").read_text())
        assert m is not None, "vehicle 1's port not in vehicles.log"
        vport = int(m.group(1))
        vpid = next(int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit() and _is_vehicle1(p, vport))
        gcs_rss0, vehicle_rss0 = rss_kb(gcs.pid), rss_kb(vpid)
        targets = {("127.0.0.1", gcs_port): "gcs", ("127.0.0.1", vport): "vehicle"}
        per_address = max(1, datagrams // max(1, addresses))
        i = 0
        flood_t0 = time.monotonic()
        while sent < datagrams or i < addresses:
            socks = []
            for _ in range(batch):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.bind((_address(i), 0))
                s.setblocking(False)
                socks.append(s)
                target = ("127.0.0.1", gcs_port) if i % 2 == 0 else ("127.0.0.1", vport)
                with contextlib.suppress(OSError):
                    if i < addresses:  # one spoofed HEARTBEAT per address, a fleet sysid among them
                        s.sendto(spoofed_heartbeat(rng, rng.choice((1, 2, 3, rng.randint(1, 255)))), target)
                        sent += 1
                    for _ in range(per_address if sent < datagrams else 0):
                        # Valid frames only at the gcs: an unsigned autopilot obeys a valid command from
                        # anyone (as ArduPilot does); that attack is the signing tests' business.
                        s.sendto(junk(rng, frames, valid=target[1] == gcs_port), target)
                        sent += 1
                i += 1
            deadline = time.monotonic() + 0.2  # replies come within milliseconds on loopback
            while time.monotonic() < deadline:
                ready, _, _ = select.select(socks, [], [], 0.05)
                for s in ready:
                    with contextlib.suppress(OSError):
                        while True:
                            _, src = s.recvfrom(65536)
                            if targets.get(src) == "gcs":
                                back_gcs += 1
                            elif targets.get(src) == "vehicle":
                                back_vehicle += 1
            for s in socks:
                s.close()
            if gcs.poll() is not None:
                break
            if rate_hz is not None:  # throttled: at most rate_hz datagrams per second on average
                lag = sent / rate_hz - (time.monotonic() - flood_t0)
                if lag > 0:
                    time.sleep(lag)
        gcs_rss, vehicle_rss = (gcs_rss0, rss_kb(gcs.pid)), (vehicle_rss0, rss_kb(vpid))
        alive_gcs = gcs.poll() is None
        alive_vehicle = Path(f"/proc/{vpid}").exists()
        gcs.wait(timeout=300)
    finally:
        if gcs.poll() is None:
            gcs.kill()
            gcs.wait()
        out_file.close()
    text = out_path.read_text()
    _stop_vehicles(gcs_port)  # those the gcs left flying (a failed run)
    return FuzzResult(sent, min(addresses, i), alive_gcs, alive_vehicle, gcs.returncode,
                      "[gcs] OK: formation flown" in text, gcs_rss, vehicle_rss, back_gcs, back_vehicle,
                      time.monotonic() - t0, text[-1500:])


def _stop_vehicles(gcs_port: int) -> None:
    needle = f"127.0.0.1:{gcs_port}".encode()
    for proc in Path("/proc").iterdir():
        with contextlib.suppress(OSError, ValueError):
            argv = (proc / "cmdline").read_bytes().split(b"\0")
            if b"vehicle_sim.cli" in argv and needle in argv:
                os.kill(int(proc.name), signal.SIGTERM)


def _is_vehicle1(proc: Path, port: int) -> bool:
    with contextlib.suppress(OSError):
        argv = (proc / "cmdline").read_bytes().split(b"\0")
        return b"vehicle_sim.cli" in argv and str(port).encode() in argv
    return False


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--datagrams", type=int, default=1_000_000)
    p.add_argument("--addresses", type=int, default=10_000)
    p.add_argument("--speedup", type=float, default=1.0, help="default 1: the vehicles' GCS failsafe "
                   "(FS_GCS_TIMEOUT, sim time) is then what it is on a real link")
    p.add_argument("--rate", type=float, default=None, help="datagrams per second at most (default: as fast as "
                   "this process can send)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration", type=float, default=120.0, help="formation flight in sim s (the flood must fit)")
    p.add_argument("--log-dir", type=Path, default=Path("/tmp/skein-bench-fuzz"))
    args = p.parse_args()
    r = fuzz(args.datagrams, args.addresses, speedup=args.speedup, seed=args.seed, log_dir=args.log_dir,
             duration_s=args.duration, rate_hz=args.rate)
    print(f"sent {r.datagrams} datagrams from {r.addresses} addresses; run {r.wall_s:.0f} s wall, speedup "
          f"{args.speedup:g} "
          f"(half at the gcs, half at vehicle 1)")
    print("| | alive after | resident memory before → after (MB) | datagrams back to the attackers |")
    print("|---|---|---|---|")
    print(f"| gcs | {r.gcs_alive_after} | {r.gcs_rss_kb[0] / 1024:.1f} → {r.gcs_rss_kb[1] / 1024:.1f} | "
          f"{r.back_from_gcs} |")
    print(f"| vehicle 1 | {r.vehicle_alive_after} | {r.vehicle_rss_kb[0] / 1024:.1f} → "
          f"{r.vehicle_rss_kb[1] / 1024:.1f} | {r.back_from_vehicle} |")
    print(f"mission: gcs exit {r.gcs_rc}, {'formation flown' if r.gcs_ok else 'NOT flown'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
