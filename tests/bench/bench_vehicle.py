"""Benchmark one simulated vehicle: physics+autopilot steps/s and the real-time factor it sustains.

    python -m tests.bench.bench_vehicle [--seconds 60] [--speedups 400 600 1000] [--wall 5]
                                        [--rt-window 20] [--skip-process]

1. In-process, as fast as possible: the physics + autopilot alone (one step per call, and
   batched ``advance(400)``: the ceiling of any process), then a Vehicle flying GUIDED velocity +
   yaw-rate setpoints at 10 Hz with its Endpoint streaming telemetry at QGC-like rates (QGC's
   ArduPilot stream requests plus HOME_POSITION and EXTENDED_SYS_STATE at 1 Hz) to one peer.
2. The real process at ``--speedup X`` for each X of ``--speedups``, over UDP loopback, the same
   rates requested by a pymavlink client, setpoints at 20 Hz of sim time (at most 200 per wall
   second): the real-time factor it sustains (sim time from time_boot_ms / wall time) against the
   one asked, its CPU (utime + stime from /proc over the window), messages received per second,
   the command round-trip latency percentiles, and the loop's own counters (wake-ups, pacer slips).
3. The real process at real time with the gcs's stream rates and 20 Hz setpoints (bench_fleet's
   load generator with N = 1): CPU % of one core, real-time factor, telemetry gaps, ACK round trip.
In-process figures are printed for the pure-Python kernels and, where numba is installed, the
compiled ones (vehicle_sim.kernels); the process runs use what vehicle_sim picks at that speedup
(compiled from --speedup 50 on; SKEIN_JIT=0/1 forces either, here and in the vehicle process).
The in-process figures are per CPU-second of this process (process_time), and each process run
also prints its real-time factor per CPU-second of the vehicle process (RTF / CPU share): on a
machine shared with other jobs the process may not get a whole core, and that figure is what
one core would give it. Targets (issue 11): ≥ 1000× real time sustained within 5 %; ≤ 1.5 % of
a core at real time.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import select
import socket
import statistics
import subprocess
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.bench import bench_fleet  # the load generator and the /proc CPU reader, next to this file
from vehicle_sim import kernels
from vehicle_sim.endpoint import Endpoint
from vehicle_sim.modes import Mode
from vehicle_sim.vehicle import Vehicle

REPO = bench_fleet.REPO

M = mavlink2
GCS = ("127.0.0.1", 14550)
# QGC APMFirmwarePlugin::initializeStreamRates (Hz) + its two SET_MESSAGE_INTERVALs.
QGC_STREAMS = {M.MAV_DATA_STREAM_RAW_SENSORS: 2, M.MAV_DATA_STREAM_EXTENDED_STATUS: 2,
               M.MAV_DATA_STREAM_RC_CHANNELS: 2, M.MAV_DATA_STREAM_POSITION: 3, M.MAV_DATA_STREAM_EXTRA1: 10,
               M.MAV_DATA_STREAM_EXTRA2: 10, M.MAV_DATA_STREAM_EXTRA3: 3}
QGC_INTERVALS_US = {M.MAVLINK_MSG_ID_HOME_POSITION: 1_000_000, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1_000_000}


def qgc_requests(mav: mavlink2.MAVLink) -> list[mavlink2.MAVLink_message]:
    out = [mav.request_data_stream_encode(1, 1, group, hz, 1) for group, hz in QGC_STREAMS.items()]
    out += [mav.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, us, 0, 0, 0, 0, 0)
            for msg_id, us in QGC_INTERVALS_US.items()]
    return out


def pack(mav: mavlink2.MAVLink, msg) -> bytes:
    buf = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return buf


def bench_physics(seconds: float, batch: int = 1, k: kernels.Kernels = kernels.PURE) -> float:
    """Steps per second of the physics + autopilot flying a take-off, ``batch`` steps per call."""
    v = Vehicle(1, kernels=k)
    v.run(2.5)
    v.set_mode(Mode.GUIDED)
    v.arm()
    v.takeoff(10.0)
    calls = max(1, round(seconds / v.dt_s / batch))
    t0 = time.process_time()   # CPU time: on a shared machine wall time also counts the others' jobs
    for _ in range(calls):
        v.advance(batch)
    return calls * batch / (time.process_time() - t0)


def bench_in_process(seconds: float, k: kernels.Kernels = kernels.PURE) -> dict[str, float]:
    v = Vehicle(1, kernels=k)
    ep = Endpoint(v, 1, outputs=[GCS])
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    for msg in qgc_requests(gcs):
        ep.receive(pack(gcs, msg), GCS, v.time_s)
    v.run(2.5)
    for msg in (gcs.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, Mode.GUIDED, 0, 0, 0, 0, 0),
                gcs.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
                gcs.command_long_encode(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10.0)):
        ep.receive(pack(gcs, msg), GCS, v.time_s)
    v.run(10.0)
    steps = round(seconds / v.dt_s)
    setpoint_every = round(0.1 / v.dt_s)
    sent = bytes_sent = 0
    t0 = time.process_time()
    for k in range(steps):
        if k % setpoint_every == 0:
            heading = 0.5 * k * v.dt_s
            sp = gcs.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0,
                                                          2 * math.cos(heading), 2 * math.sin(heading), 0,
                                                          0, 0, 0, 0, 0.3)
            ep.receive(pack(gcs, sp), GCS, v.time_s)
        v.step()
        out = ep.tick(v.time_s)
        sent += len(out)
        bytes_sent += sum(len(b) for b, _ in out)
    wall = time.process_time() - t0
    assert ep.stats.handler_errors == 0
    return {"steps_per_s": steps / wall, "rtf": seconds / wall, "msgs_per_sim_s": sent / seconds,
            "bytes_per_sim_s": bytes_sent / seconds}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench_process(speedup: float, wall_s: float) -> dict[str, float]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    proc = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", "--port", str(_free_port()), "--gcs",
                             f"127.0.0.1:{sock.getsockname()[1]}", "--speedup", f"{speedup:g}", "--log-level", "INFO"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=REPO)
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    rx = mavlink2.MAVLink(None)
    rx.robust_parsing = True
    addr = None
    samples: list[tuple[float, int]] = []
    rtts: list[float] = []
    received = 0
    alt_m = 0.0
    try:
        deadline = time.monotonic() + 15
        while addr is None and time.monotonic() < deadline:
            if select.select([sock], [], [], 0.1)[0]:
                _, addr = sock.recvfrom(65535)
        if addr is None:
            raise RuntimeError("vehicle_sim did not start")
        for msg in qgc_requests(gcs):
            sock.sendto(pack(gcs, msg), addr)
        # Fly: once GPS has locked (sim time > 3 s), GUIDED, arm, take off; then stream setpoints.
        boot_ms = 0
        while boot_ms < 3000 and time.monotonic() < deadline:
            if select.select([sock], [], [], 0.1)[0]:
                for m in rx.parse_buffer(sock.recvfrom(65535)[0]) or []:
                    boot_ms = max(boot_ms, getattr(m, "time_boot_ms", 0))
        for msg in (gcs.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, Mode.GUIDED, 0, 0, 0, 0, 0),
                    gcs.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
                    gcs.command_long_encode(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10.0)):
            sock.sendto(pack(gcs, msg), addr)
        next_sp = time.monotonic() + 1.0
        sp_period = max(1.0 / (20.0 * speedup), 1.0 / 200.0)
        t_start = time.monotonic()
        cpu0 = bench_fleet.cpu_ticks(proc.pid)
        t_end = t_start + wall_s
        pending: float | None = None
        next_cmd = time.monotonic()
        while time.monotonic() < t_end:
            now = time.monotonic()
            if now >= next_sp:   # after the climb: circle at 2 m/s, turning
                next_sp = now + sp_period
                sock.sendto(pack(gcs, gcs.set_position_target_local_ned_encode(
                    0, 1, 1, M.MAV_FRAME_BODY_NED, 1479, 0, 0, 0, 2.0, 0, 0, 0, 0, 0, 0, 0.3)), addr)
            if pending is None and now >= next_cmd:
                pending = now
                sock.sendto(pack(gcs, gcs.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                              M.MAVLINK_MSG_ID_SYSTEM_TIME, 0, 0, 0, 0, 0, 0)), addr)
            if not select.select([sock], [], [], 0.01)[0]:
                continue
            data, _ = sock.recvfrom(65535)
            for m in rx.parse_buffer(data) or []:
                received += 1
                t = m.get_type()
                if t == "ATTITUDE":
                    samples.append((time.monotonic(), m.time_boot_ms))
                elif t == "GLOBAL_POSITION_INT":
                    alt_m = m.relative_alt / 1000
                elif t == "COMMAND_ACK" and pending is not None:
                    rtts.append(time.monotonic() - pending)
                    pending = None
                    next_cmd = time.monotonic() + 0.02
        cpu_pct = 100.0 * (bench_fleet.cpu_ticks(proc.pid) - cpu0) / bench_fleet.CLK_TCK / (time.monotonic() - t_start)
    finally:
        proc.terminate()
        err = proc.communicate(timeout=10)[1] or ""
        sock.close()
    m = re.search(r"(\d+) wake-ups, (\d+) steps .* (\d+) pacer slips", err)
    wakeups, slips = (int(m.group(1)), int(m.group(3))) if m else (-1, -1)
    (w0, s0), (w1, s1) = samples[len(samples) // 10], samples[-1]
    rtts.sort()
    q = statistics.quantiles(rtts, n=100) if len(rtts) >= 2 else [math.nan] * 99
    rtf = (s1 - s0) / 1000.0 / (w1 - w0)
    return {"rtf": rtf, "rtf_per_cpu": rtf / (cpu_pct / 100.0) if cpu_pct > 0 else math.nan,
            "msgs_per_wall_s": received / wall_s, "alt_m": alt_m,
            "cpu_pct": cpu_pct, "wakeups": wakeups, "slips": slips,
            "rtt_p50_ms": 1e3 * q[49], "rtt_p95_ms": 1e3 * q[94], "rtt_p99_ms": 1e3 * q[98], "commands": len(rtts)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="sim seconds for the in-process runs")
    ap.add_argument("--speedups", type=float, nargs="*", default=[400.0, 600.0, 1000.0],
                    help="--speedup of the process runs (default 400 600 1000; none: skip)")
    ap.add_argument("--wall", type=float, default=5.0, help="wall seconds for each process run")
    ap.add_argument("--rt-window", type=float, default=20.0, help="wall seconds of the real-time CPU run (0: skip)")
    ap.add_argument("--skip-process", action="store_true", help="in-process figures only")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs", flush=True)
    t0 = time.perf_counter()
    fast = kernels.select(True)   # SKEIN_JIT=0: the pure-Python figures only
    sets = [("pure", kernels.PURE)]
    if fast.compiled:
        sets.append(("compiled", fast))
        print(f"numba kernels ready in {time.perf_counter() - t0:.2f} s (import + JIT or cache load)", flush=True)
    for name, k in sets:
        for batch in (1, 4, 400):
            phys = bench_physics(args.seconds, batch, k)
            what = {1: "one step per call", 4: "advance(4): one control period per call"}.get(
                batch, f"advance({batch}): the ceiling of the process")
            print(f"physics+autopilot {name:<8}: {phys:9.0f} steps/CPU-s = {phys / 400:6.1f}x real time at 400 Hz, "
                  f"{4e6 / phys:5.2f} us per 10 ms control period ({what})", flush=True)
        r = bench_in_process(args.seconds, k)
        print(f"in-process + endpoint {name:<8}: {r['steps_per_s']:9.0f} steps/CPU-s = {r['rtf']:6.1f}x real time at "
              f"400 Hz ({r['msgs_per_sim_s']:.0f} msgs / {r['bytes_per_sim_s'] / 1000:.1f} kB per sim s, QGC-like "
              f"rates, endpoint ticked after every step)", flush=True)
    if args.skip_process:
        return
    for speedup in args.speedups:
        p = bench_process(speedup, args.wall)
        print(f"process --speedup {speedup:<5g}: sustained {p['rtf']:6.1f}x ({100 * p['rtf'] / speedup:5.1f} % of "
              f"asked), CPU {p['cpu_pct']:5.1f} % ({p['rtf_per_cpu']:.0f}x per CPU-second), "
              f"{p['msgs_per_wall_s']:.0f} msgs/s received; command RTT p50 "
              f"{p['rtt_p50_ms']:.2f} ms, p95 {p['rtt_p95_ms']:.2f} ms, p99 {p['rtt_p99_ms']:.2f} ms "
              f"({p['commands']} commands); {p['wakeups']} wake-ups, {p['slips']} pacer slips; "
              f"flying at {p['alt_m']:.1f} m", flush=True)
    if args.rt_window > 0:
        f = bench_fleet.run_fleet(1, args.rt_window)
        print(f"process at real time, gcs stream rates + 20 Hz setpoints: CPU {f['cpu_mean']:.2f} % of a core "
              f"({f['cpu_per_sim_s_mean']:.5f} CPU-s per sim-s), "
              f"RTF {f['rtf_min']:.4f}, GLOBAL_POSITION_INT {f['gpi_hz_mean']:.1f} Hz (p99 gap "
              f"{f['gap_p99_ms_worst']:.1f} ms), ACK RTT p50 {f['rtt_p50_ms']:.2f} ms p99 {f['rtt_p99_ms']:.2f} ms",
              flush=True)


if __name__ == "__main__":
    main()
