"""Benchmark the real thing: ``gcs --headless --spawn`` flying N vehicle_sim processes at real time.

    python -m tests.bench.bench_station [--sizes 10 25 50 100] [--duration 60] [--bus] [--speedup 1]

For each N the first N vehicles of ``configs/line100.toml`` (line abreast, 5 m slots, starting
4 m apart; settle_s scaled to N) are flown by the gcs as a user would start it, with
``--spawn`` (each vehicle its own OS process). From outside, every second, the CPU (utime +
stime from /proc) of the gcs and of each of its vehicle_sim children; the gcs's progress lines
mark the FLY phase (``phase fly`` .. the end of the formation flight), the measurement window.
After the run, from the run's own files:

- per-vehicle real-time factor: sim time (GLOBAL_POSITION_INT.time_boot_ms) / wall time over
  the window, from the flight.tlog (the gcs stamps every message it logs with its wall clock);
- setpoints: the rate per vehicle and the worst vehicle's p99 (and max) gap between two
  SET_POSITION_TARGET_LOCAL_NED sent to it;
- latency: each setpoint's send time minus the receipt of the leader's newest GLOBAL_POSITION_INT
  (the sample that triggers the control tick), p50/p99;
- formation: the worst follower's RMS and max error after settling (metrics.json).

``--busy F`` runs another process beside them for the whole run, at nice 0, taking the fraction F
of one core (a duty-cycled busy loop: a user's browser or video call), issue 21's "busy machine".
``--bus`` opens the zenoh fleet bus as well (its 10 Hz publisher is part of the gcs's CPU).
``--py-spy FILE`` records the gcs with py-spy (``--format raw``: collapsed stacks) if installed.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from mavwire.header import HEADER_LEN_V2, MAGIC_V2, frame_length, message_id, source_system
from tests.bench.bench_fleet import cpu_ticks, free_udp_ports, percentile

REPO = Path(__file__).resolve().parents[2]
LINE100 = REPO / "configs" / "line100.toml"
CLK_TCK = os.sysconf("SC_CLK_TCK")
GCS_SYSID = 255
ID_GPI = 33  # GLOBAL_POSITION_INT
ID_SETPOINT = 84  # SET_POSITION_TARGET_LOCAL_NED
TLOG_STAMP = struct.Struct(">Q")


def config_text(n: int, duration_s: float, spawn_nice: int | None = None, window_s: float = 15.0) -> str:
    """configs/line100.toml cut to its first ``n`` vehicles, settle and form-up times scaled to n,
    flown for ``duration_s`` but at least ``window_s`` after settling (the RMS's window)."""
    text = LINE100.read_text()
    head, *blocks = text.split("[[fleet.vehicles]]")
    last = blocks[-1]
    cut = last.index("[fleet.params]")
    blocks[-1], tail = last[:cut], last[cut:]
    if not 2 <= n <= len(blocks):
        raise SystemExit(f"--sizes: 2..{len(blocks)} vehicles")
    settle_s = 8.0 + 0.32 * n  # the outermost slot is ~n/2 m from where it starts (3 m/s, then settling)
    tail = re.sub(r"(?m)^settle_s = .*$", f"settle_s = {settle_s:.0f}", tail)
    head = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {max(duration_s, settle_s + window_s):.0f}", head)
    head = re.sub(r'(?m)^log_dir = .*$', 'log_dir = "logs/bench_station"', head)
    if spawn_nice is not None:
        head = re.sub(r"(?m)^spawn_nice = .*\n", "", head)
        head = head.replace("[fleet]\n", f"[fleet]\nspawn_nice = {spawn_nice}\n", 1)
    return head + "[[fleet.vehicles]]".join(["", *blocks[:n]]) + tail


def gcs_command() -> list[str]:
    exe = Path(sys.executable).with_name("gcs")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "gcs.cli"]


def children(pid: int) -> list[int]:
    out = []
    with contextlib.suppress(OSError):
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out += [int(p) for p in f.read().split()]
    return out


class Sampler(threading.Thread):
    """CPU ticks of the gcs and its children, once a second, with the wall time; and the gcs's
    time spent runnable but waiting for a CPU (``/proc/PID/schedstat``, ns), which is what delays
    its reads and ticks when the vehicles fill the machine."""

    def __init__(self, pid: int, every_s: float = 1.0) -> None:
        super().__init__(daemon=True)
        self.pid, self.every_s = pid, every_s
        self.samples: list[tuple[float, dict[int, int]]] = []
        self.waits: list[tuple[float, int]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            t = time.time()
            ticks = {self.pid: cpu_ticks(self.pid)}
            for c in children(self.pid):
                ticks[c] = cpu_ticks(c)
            self.samples.append((t, ticks))
            with contextlib.suppress(OSError, IndexError, ValueError), open(f"/proc/{self.pid}/schedstat") as f:
                self.waits.append((t, int(f.read().split()[1])))
            self.stop.wait(self.every_s)

    def cpu(self, t0: float, t1: float) -> tuple[float, list[float]]:
        """Mean CPU (fraction of a core) of the gcs and of each child over [t0, t1]."""
        inside = [s for s in self.samples if t0 <= s[0] <= t1]
        if len(inside) < 2:
            return math.nan, []
        (ta, a), (tb, b) = inside[0], inside[-1]
        wall = tb - ta
        gcs = (b[self.pid] - a[self.pid]) / CLK_TCK / wall
        kids = [(b[p] - a[p]) / CLK_TCK / wall for p in b if p != self.pid and p in a and b[p] > 0]
        return gcs, kids

    def wait(self, t0: float, t1: float) -> float:
        """The gcs's run-queue wait over [t0, t1], a fraction of the wall time (nan without schedstat)."""
        inside = [s for s in self.waits if t0 <= s[0] <= t1]
        if len(inside) < 2:
            return math.nan
        (ta, a), (tb, b) = inside[0], inside[-1]
        return (b - a) / 1e9 / (tb - ta)


def read_tlog(path: Path) -> tuple[dict[int, list[tuple[float, int]]], dict[int, list[float]]]:
    """GLOBAL_POSITION_INT (wall s, time_boot_ms) per vehicle and setpoint send times per target."""
    data = path.read_bytes()
    gpi: dict[int, list[tuple[float, int]]] = {}
    sps: dict[int, list[float]] = {}
    i, n = 0, len(data)
    while i + 8 + 12 <= n:
        t = TLOG_STAMP.unpack_from(data, i)[0] / 1e6
        j = i + 8
        size = frame_length(data, j)
        if data[j] == MAGIC_V2:
            length, sysid, msgid = data[j + 1], source_system(data, j), message_id(data, j)
            payload = data[j + HEADER_LEN_V2:j + HEADER_LEN_V2 + length]
            if msgid == ID_GPI and sysid != GCS_SYSID:
                gpi.setdefault(sysid, []).append((t, int.from_bytes(payload[:4].ljust(4, b"\0"), "little")))
            elif msgid == ID_SETPOINT and sysid == GCS_SYSID and length > 50:
                sps.setdefault(payload[50], []).append(t)
        elif not size:
            break  # not a packet: the log is cut here
        i = j + size
    return gpi, sps


def analyse(tlog: Path, t0: float, t1: float, leader: int) -> dict[str, float]:
    gpi, sps = read_tlog(tlog)
    rtfs = []
    for rows in gpi.values():
        w = [r for r in rows if t0 <= r[0] <= t1]
        if len(w) >= 2 and w[-1][0] > w[0][0]:
            rtfs.append((w[-1][1] - w[0][1]) / 1000.0 / (w[-1][0] - w[0][0]))
    rates, gaps_p99, gaps_max, lat = [], [], [], []
    lead = [t for t, _ in gpi.get(leader, []) if t0 - 1.0 <= t <= t1]
    for times in sps.values():
        w = [t for t in times if t0 <= t <= t1]
        if len(w) < 2:
            continue
        rates.append((len(w) - 1) / (w[-1] - w[0]))
        g = [b - a for a, b in itertools.pairwise(w)]
        gaps_p99.append(percentile(g, 99))
        gaps_max.append(max(g))
        k = 0
        for t in w:
            while k + 1 < len(lead) and lead[k + 1] <= t:
                k += 1
            if lead and lead[k] <= t:
                lat.append(t - lead[k])
    return {
        "rtf_min": min(rtfs, default=math.nan), "rtf_mean": sum(rtfs) / len(rtfs) if rtfs else math.nan,
        "sp_rate_min_hz": min(rates, default=math.nan), "gap_p99_worst_ms": max(gaps_p99, default=math.nan) * 1e3,
        "gap_max_ms": max(gaps_max, default=math.nan) * 1e3,
        "lat_p50_ms": percentile(lat, 50) * 1e3, "lat_p99_ms": percentile(lat, 99) * 1e3,
    }


BUSY_PERIOD_S = 0.01


def busy_loop(fraction: float) -> subprocess.Popen[bytes]:
    """Another process at nice 0 taking ``fraction`` of one core: spin for that part of every 10 ms."""
    code = (f"import time\nf, p = {fraction!r}, {BUSY_PERIOD_S!r}\nwhile True:\n    t = time.monotonic()\n"
            "    while time.monotonic() - t < f * p: pass\n    time.sleep(max(0.0, p - (time.monotonic() - t)))\n")
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def run_station(n: int, duration_s: float, *, bus: bool = False, speedup: float = 1.0,
                py_spy: str | None = None, keep: Path | None = None, quiet: bool = True,
                spawn_nice: int | None = None, window_s: float = 15.0, busy: float = 0.0) -> dict[str, float]:
    busy_proc = busy_loop(busy) if busy > 0.0 else None
    try:
        return _run_station(n, duration_s, bus=bus, speedup=speedup, py_spy=py_spy, keep=keep, quiet=quiet,
                            spawn_nice=spawn_nice, window_s=window_s, busy=busy, busy_pid=busy_proc and busy_proc.pid)
    finally:
        if busy_proc is not None:
            busy_proc.kill()
            busy_proc.wait()


def _run_station(n: int, duration_s: float, *, bus: bool, speedup: float, py_spy: str | None, keep: Path | None,
                 quiet: bool, spawn_nice: int | None, window_s: float, busy: float,
                 busy_pid: int | None) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="bench_station") as tmpd:
        tmp = Path(tmpd)
        cfg = tmp / f"line{n}.toml"
        cfg.write_text(config_text(n, duration_s, spawn_nice, window_s))
        log_dir = (keep or tmp) / f"run{n}"
        port = free_udp_ports(1)[0]
        cmd = [*gcs_command(), "--headless", "--spawn", "--config", str(cfg), "--log-dir", str(log_dir),
               "--listen", f"udpin:127.0.0.1:{port}", "--speedup", f"{speedup:g}"]
        if bus:
            bport = free_udp_ports(1)[0]  # a free number; zenoh listens on TCP
            cmd += ["--bus", "--bus-listen", f"tcp/127.0.0.1:{bport}", "--fleet", f"bench{os.getpid()}"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp,
                                start_new_session=True)
        spy = None
        if py_spy:
            exe = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
            spy = subprocess.Popen([exe, "record", "--pid", str(proc.pid), "--format", "raw", "--rate", "100",
                                    "--nonblocking", "-o", py_spy], stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        sampler = Sampler(proc.pid)
        sampler.start()
        fly_t = end_t = None
        lines = []
        assert proc.stdout is not None
        try:
            for line in proc.stdout:
                now = time.time()
                lines.append(line.rstrip())
                if not quiet:
                    print(f"  {line.rstrip()}", flush=True)
                if fly_t is None and re.search(r"\bphase fly\b", line):
                    fly_t = now
                elif fly_t is not None and end_t is None and re.search(r"formation flight of .* complete|"
                                                                          r"\bphase (land|hold|failed)\b", line):
                    end_t = now
            rc = proc.wait(timeout=600)
        finally:
            if proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=60)
            sampler.stop.set()
            sampler.join()
            if spy is not None:
                spy.wait(timeout=60)
        if fly_t is None or end_t is None:
            tail = "\n".join(lines[-15:])
            raise RuntimeError(f"{n} vehicles: no FLY phase seen (gcs exit {rc}):\n{tail}")
        gcs_cpu, kids = sampler.cpu(fly_t, end_t)
        metrics = json.loads((log_dir / "metrics.json").read_text())
        rms = [m["rms_m"] for m in metrics.values() if m.get("rms_m") is not None]
        mx = [m["max_m"] for m in metrics.values() if m.get("max_m") is not None]
        busy_cpu = math.nan
        if busy_pid is not None:
            with contextlib.suppress(OSError):
                busy_cpu = cpu_ticks(busy_pid) / CLK_TCK / max(1e-9, time.time() - fly_t)  # a lower bound
        tlog_rms = _tlog_rms(cfg, log_dir / "flight.tlog", speedup)
        row = {"n": n, "bus": bus, "rc": rc, "window_s": end_t - fly_t, "gcs_cpu": gcs_cpu, "busy": busy,
               "busy_cpu": busy_cpu, "tlog_rms_worst_m": tlog_rms,
               "gcs_wait": sampler.wait(fly_t, end_t),
               "veh_cpu_mean": sum(kids) / len(kids) if kids else math.nan, "veh_cpu_max": max(kids, default=math.nan),
               "processes": len(kids), "rms_worst_m": max(rms, default=math.nan),
               "max_worst_m": max(mx, default=math.nan)}
        row.update(analyse(log_dir / "flight.tlog", fly_t, end_t, leader=1))
        return row


def _tlog_rms(cfg: Path, tlog: Path, speedup: float) -> float:
    """The worst follower's RMS after settling as an outsider measures it (tests.bench.tlog_rms)."""
    from formation.scenario import load_scenario
    from tests.bench.tlog_rms import follower_errors

    try:
        errors, _, _ = follower_errors(str(cfg), tlog, settle_s=load_scenario(cfg).formation.settle_s,
                                       speedup=speedup)
    except (SystemExit, ValueError, KeyError):
        return math.nan
    return max((e.rms_m for e in errors), default=math.nan)


HEADER = (f"{'vehicles':>8} {'bus':>4} {'busy':>5} {'window':>7} {'RTF min':>8} {'veh CPU':>8} {'veh max':>8} "
          f"{'gcs CPU':>8} "
          f"{'gcs wait':>8} {'sp rate':>8} {'gap p99':>8} "
          f"{'gap max':>8} {'lat p50':>8} {'lat p99':>8} {'RMS':>7} {'max':>7} {'tlog RMS':>8}")
UNITS = (f"{'':>8} {'':>4} {'core':>5} {'s':>7} {'':>8} {'% core':>8} {'% core':>8} {'% core':>8} {'% wall':>8} "
         f"{'min Hz':>8} "
         f"{'worst ms':>8} {'ms':>8} {'ms':>8} {'ms':>8} {'worst m':>7} {'worst m':>7} {'worst m':>8}")


def format_row(r: dict[str, float]) -> str:
    return (f"{r['n']:>8} {'on' if r['bus'] else 'off':>4} {r['busy']:>5.2f} {r['window_s']:>7.1f} "
            f"{r['rtf_min']:>8.3f} "
            f"{100 * r['veh_cpu_mean']:>8.2f} {100 * r['veh_cpu_max']:>8.2f} {100 * r['gcs_cpu']:>8.1f} "
            f"{100 * r['gcs_wait']:>8.1f} {r['sp_rate_min_hz']:>8.2f} {r['gap_p99_worst_ms']:>8.1f} "
            f"{r['gap_max_ms']:>8.1f} "
            f"{r['lat_p50_ms']:>8.2f} {r['lat_p99_ms']:>8.2f} {r['rms_worst_m']:>7.3f} {r['max_worst_m']:>7.3f} "
            f"{r['tlog_rms_worst_m']:>8.3f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 25, 50, 100])
    ap.add_argument("--duration", type=float, default=60.0, help="formation flight, sim s (at least settle + 15 s)")
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--bus", action="store_true", help="open the zenoh fleet bus too")
    ap.add_argument("--py-spy", metavar="FILE", help="record the gcs with py-spy (raw collapsed stacks) to FILE")
    ap.add_argument("--keep", type=Path, help="keep the runs' directories under this directory")
    ap.add_argument("--spawn-nice", type=int, help="[fleet] spawn_nice for the run (default: the config's)")
    ap.add_argument("--busy", type=float, nargs="+", default=[0.0], metavar="F",
                    help="another process at nice 0 taking F of a core meanwhile; several: one run each (0: none)")
    ap.add_argument("-v", "--verbose", action="store_true", help="show the gcs's lines")
    args = ap.parse_args(argv)
    print(f"gcs --headless --spawn, line abreast (configs/line100.toml cut to N), speedup {args.speedup:g}, "
          f"CPU over the FLY phase; load: {os.getloadavg()[0]:.2f}")
    print(HEADER)
    print(UNITS)
    for n, busy in itertools.product(args.sizes, args.busy):
        spy = f"{args.py_spy}.{n}" if args.py_spy and len(args.sizes) > 1 else args.py_spy
        try:
            r = run_station(n, args.duration, bus=args.bus, speedup=args.speedup, py_spy=spy, keep=args.keep,
                            quiet=not args.verbose, spawn_nice=args.spawn_nice, busy=busy)
        except RuntimeError as exc:
            print(f"{n:>8} busy {busy:g}: FAILED: {exc}", flush=True)
            continue
        print(format_row(r), flush=True)
    print("RTF = sim time / wall time per vehicle (worst); CPU from /proc over the FLY phase; gcs wait = the "
          "gcs runnable but waiting for a CPU (schedstat); sp = setpoints "
          "per vehicle (worst rate, worst vehicle's p99 gap, largest gap); lat = setpoint sent − the leader's "
          "newest GLOBAL_POSITION_INT received (gcs wall clock, from the tlog); RMS/max after settling "
          "(metrics.json, worst follower); tlog RMS: the same measured from the tlog (tests.bench.tlog_rms); busy: "
          "another process at nice 0 taking that share of a core.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
