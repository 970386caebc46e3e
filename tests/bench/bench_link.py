"""The bad-link table of issue 12, measured: the gcs and three vehicle_sim processes at real time
with the link emulator (``python -m gcs.shell.linkem``) between them.

    python -m tests.bench.bench_link [--config configs/paper.toml] [--duration S] [--rows NAME ...]
                                     [--seeds N ...] [--parallel K] [--speedup X] [--out DIR]

``--seeds 1 2 ... 10 --parallel 5`` runs each row once per seed, K runs at a time (each run is a gcs,
three vehicles and a linkem: about 15 % of a core at real time), and adds a per-row summary:
completed runs out of all, and the worst RMS among them.

Rows (each impairment both ways, seeded):

- ``baseline``: the proxy, transparent;
- ``dup+reorder``: 5 % duplication + 5 % reordering (+50 ms);
- ``delay``: 100 ± 30 ms delay (uniform jitter; like netem, a jitter larger than the gap
  between two datagrams reorders them);
- ``loss+delay``: 20 % loss + 100 ± 30 ms delay.

Per row: ``gcs --headless --config ... --listen udpin:127.0.0.1:G --log-dir DIR/<row>``, a linkem
listening on a free port ``P`` with ``--to 127.0.0.1:G`` (started as ``gcs --link-emulator`` starts
it: ``gcs.shell.spawn.SpawnedEmulator``), and one ``vehicle_sim`` per configured
vehicle started by hand from ``gcs.shell.spawn.vehicle_command`` with ``--gcs 127.0.0.1:P`` (``gcs
--spawn`` points its vehicles at the gcs itself, so it cannot be used through a proxy). Printed per
row: completed? (run.json's ``ok``), the reason if not, the formation RMS after settling and the
max (the worst follower's ``rms_m`` / ``max_m`` from metrics.json), the gcs's exit status, the
wall time and the proxy's counters.

Some rows are EXPECTED TO FAIL today (issue 12: commands do not survive 20 % loss, the law as
tuned oscillates with 100 ms of delay): the point of this script is the measurement, not a
pass/fail. It exits 0 when every row ran (whatever its outcome), 1 if the harness itself broke.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.config import load_config
from gcs.shell.spawn import SpawnedEmulator, free_udp_port, vehicle_command

REPO = Path(__file__).resolve().parents[2]

ROWS: dict[str, list[str]] = {
    "baseline": [],
    "dup+reorder": ["--duplicate", "0.05", "--reorder", "0.05", "--reorder-ms", "50"],
    "delay": ["--delay-ms", "100", "--jitter-ms", "30"],
    "loss+delay": ["--loss", "0.2", "--delay-ms", "100", "--jitter-ms", "30"],
}
DESCRIBE = {
    "baseline": "baseline (proxy, no impairment)",
    "dup+reorder": "5 % duplication + reordering",
    "delay": "100 ± 30 ms delay, no loss",
    "loss+delay": "20 % loss + 100 ± 30 ms delay",
}
MARGIN_S = 180.0  # connect, preflight, take-off, form-up, landing, on top of the flight


@dataclass
class Result:
    row: str
    seed: int
    completed: bool | None
    reason: str
    rms_m: float | None
    max_m: float | None
    gcs_rc: int | None
    wall_s: float
    proxy: str


def stop(procs: list[subprocess.Popen[bytes]], sig: int = signal.SIGTERM) -> None:
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(sig)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run_row(row: str, seed: int, args: argparse.Namespace) -> Result:
    cfg = load_config(args.config)
    out = args.out / f"{row.replace('+', '_')}-seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    flight_s = args.duration if args.duration is not None else cfg.trajectory.duration_s
    gcs_port = free_udp_port()
    procs: list[subprocess.Popen[Any]] = []
    t0 = time.monotonic()
    gcs_rc: int | None = None
    proxy_text = ""
    with open(out / "gcs.out", "wb") as gcs_log, open(out / "vehicles.out", "wb") as vlog:
        try:
            cmd = [sys.executable, "-m", "gcs.cli", "--headless", "--config", str(args.config),
                   "--speedup", f"{args.speedup:g}", "--log-dir", str(out / "logs"),
                   "--listen", f"udpin:127.0.0.1:{gcs_port}"]
            if args.duration is not None:
                cmd += ["--duration", f"{args.duration:g}"]
            gcs = subprocess.Popen(cmd, stdout=gcs_log, stderr=subprocess.STDOUT, cwd=REPO)
            procs.append(gcs)
            proxy = SpawnedEmulator.start(["--seed", str(seed), *ROWS[row]], gcs_port)  # as gcs --link-emulator
            procs.append(proxy.process)
            for v in cfg.fleet.vehicles:
                cmd = vehicle_command(cfg, v.sysid, "127.0.0.1", proxy.port, free_udp_port(), args.speedup)
                procs.append(subprocess.Popen(cmd, stdout=vlog, stderr=subprocess.STDOUT, cwd=REPO))
            try:
                gcs_rc = gcs.wait(timeout=flight_s / args.speedup + MARGIN_S)
            except subprocess.TimeoutExpired:
                gcs.send_signal(signal.SIGINT)  # lands the fleet, writes the report
                try:
                    gcs_rc = gcs.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    gcs.kill()
            proxy_text = proxy.stop()  # its counters
            (out / "linkem.out").write_text(proxy_text)
        finally:
            stop(procs)
    wall_s = time.monotonic() - t0

    completed: bool | None = None
    reason = "no run.json"
    with contextlib.suppress(OSError, ValueError):
        run = json.loads((out / "logs" / "run.json").read_text())
        completed = bool(run.get("ok"))
        reason = str(run.get("reason", ""))
    rms = mx = None
    with contextlib.suppress(OSError, ValueError):
        metrics = json.loads((out / "logs" / "metrics.json").read_text())
        rmss = [m["rms_m"] for m in metrics.values() if m.get("rms_m") is not None]
        maxs = [m["max_m"] for m in metrics.values() if m.get("max_m") is not None]
        rms = max(rmss) if rmss else None
        mx = max(maxs) if maxs else None
    counters = " | ".join(line.split(": ", 1)[1] for line in proxy_text.splitlines()
                          if line.startswith(("linkem up (", "linkem down (")))
    return Result(row, seed, completed, reason, rms, mx, gcs_rc, wall_s, counters)


def fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", type=Path, default=REPO / "configs" / "paper.toml",
                   help="scenario (default configs/paper.toml, 250 s of flight)")
    p.add_argument("--duration", type=float, default=None,
                   help="formation flight time in sim seconds (gcs --duration; default the whole trajectory)")
    p.add_argument("--rows", nargs="+", choices=list(ROWS), default=list(ROWS), help="rows to run (default all)")
    p.add_argument("--seed", type=int, default=None, help="linkem --seed (default 1); same as --seeds N")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="run each row once per seed")
    p.add_argument("--parallel", type=int, default=1, help="runs at a time (default 1)")
    p.add_argument("--speedup", type=float, default=1.0, help="gcs and vehicle --speedup (default 1: real time)")
    p.add_argument("--out", type=Path, default=Path("/tmp/skein-bench-link"),
                   help="one directory per row and seed: the gcs log dir and outputs (default /tmp/skein-bench-link)")
    args = p.parse_args()
    seeds = args.seeds or [args.seed if args.seed is not None else 1]
    jobs = [(row, seed) for row in args.rows for seed in seeds]

    def one(job: tuple[str, int]) -> Result:
        row, seed = job
        print(f"running {row} seed {seed}: {DESCRIBE[row]} ...", flush=True)
        r = run_row(row, seed, args)
        print(f"  {row} seed {seed}: completed={r.completed} rms={fmt(r.rms_m)} max={fmt(r.max_m)} rc={r.gcs_rc} "
              f"wall={r.wall_s:.0f}s reason={r.reason!r}\n  linkem: {r.proxy}", flush=True)
        return r

    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=max(1, args.parallel)) as pool:
        results = list(pool.map(one, jobs))
    print()
    print(f"scenario {args.config.name}, duration {args.duration or 'full'}, speedup {args.speedup:g}, "
          f"{args.parallel} at a time; RMS/max: worst follower, after settling (metrics.json)")
    print("| row | seed | completed? | reason if not | RMS after settling (m) | max (m) | gcs exit |")
    print("|---|---|---|---|---|---|---|")
    for r in results:
        done = {True: "yes", False: "**no**", None: "no report"}[r.completed]
        print(f"| {DESCRIBE[r.row]} | {r.seed} | {done} | {'' if r.completed else r.reason} | {fmt(r.rms_m)} | "
              f"{fmt(r.max_m)} | {r.gcs_rc} |")
    if len(seeds) > 1:
        print()
        print("| row | completed | worst RMS of the completed (m) | worst max (m) |")
        print("|---|---|---|---|")
        for row in args.rows:
            rs = [r for r in results if r.row == row]
            ok = [r for r in rs if r.completed]
            worst = max((r.rms_m for r in ok if r.rms_m is not None), default=None)
            worst_max = max((r.max_m for r in ok if r.max_m is not None), default=None)
            print(f"| {DESCRIBE[row]} | {len(ok)}/{len(rs)} | {fmt(worst)} | {fmt(worst_max)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
