"""The formation on the real autopilots: real PX4 SITL (SIH) or ArduCopter SITL, three vehicles,
a scenario flown by ``gcs --headless`` from a cold start, the error measured as an outsider.

    python -m tests.bench.bench_real_sitl --autopilot px4 [--runs 3] [--config configs/paper.toml]
    python -m tests.bench.bench_real_sitl --autopilot ardupilot --speedup 10 [--duration 60]
    python -m tests.bench.bench_real_sitl --autopilot ardupilot --config configs/crossing12.toml --vehicles 3

Needs the prebuilt SITL of ``../shared/sitl`` (``--sitl DIR``: a directory with ``run-px4`` /
``run-ardupilot``, e.g. a copy whose PX4 module links were restored); nothing here is part of CI.
Each run: the fleet started (its homes from the config), ``gcs --headless --config ... --listen
udpin:127.0.0.1:PORT --duration D --speedup S``, the fleet stopped; then ``tests.bench.tlog_rms``
on the run's flight.tlog (follower RMS/max from 10 s after all are at altitude to the landing)
beside the gcs's own metrics.json, and the least 3-D distance between two airborne vehicles
(``gcs.shell.tlog_separation``, also from the tlog). Prints one row per follower per run and the
machine's load. ``--vehicles N`` flies the config's first N vehicles (e.g. the crossing with three).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from formation.scenario import load_scenario
from gcs.shell.tlog_separation import separation_from_tlog
from tests.bench.bench_fleet import free_udp_ports
from tests.bench.bench_station import gcs_command
from tests.bench.tlog_rms import follower_errors, published_corrections
from tests.support.short_flights import first_vehicles

REPO = Path(__file__).resolve().parents[2]
SHARED_SITL = REPO.parent / "shared" / "sitl"
PX4_READY_S = 10.0  # PX4 SIH: pre-arm healthy ~7 s after start (the gcs waits for it anyway)


def start_fleet(sitl: Path, autopilot: str, port: int, homes: list[str], speedup: float, log: Path,
                params: dict[str, str]) -> subprocess.Popen[bytes]:
    script = sitl / ("run-px4" if autopilot == "px4" else "run-ardupilot")
    env = dict(os.environ)
    if autopilot == "ardupilot":
        env["SPEEDUP"] = f"{speedup:g}"
    cmd = [str(script), str(port), *homes]  # (run-ardupilot's default homes are the paper's)
    env.update({f"PX4_PARAM_{k}": v for k, v in params.items()})
    return subprocess.Popen(["nice", "-n", "10", *cmd], stdout=log.open("wb"), stderr=subprocess.STDOUT,
                            env=env, start_new_session=True)


def stop_fleet(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)  # the script stops every vehicle it started
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


def one_run(args: argparse.Namespace, run_dir: Path) -> dict[str, object]:
    run_dir.mkdir(parents=True, exist_ok=True)
    config = args.config
    if args.vehicles:
        config = run_dir / args.config.name
        config.write_text(first_vehicles(args.config.read_text(), args.vehicles))
    sc = load_scenario(config)
    vehicles = sorted(sc.fleet.vehicles, key=lambda v: v.sysid)  # run-px4 / run-ardupilot number them 1, 2, ...
    homes = [f"{v.home_ne_m[0]:g},{v.home_ne_m[1]:g}" for v in vehicles]
    port = free_udp_ports(1)[0]
    fleet = start_fleet(args.sitl, args.autopilot, port, homes, args.speedup, run_dir / "sitl.log",
                        dict(p.split("=", 1) for p in args.param))
    try:
        cmd = [*gcs_command(), "--headless", "--config", str(config), "--listen", f"udpin:127.0.0.1:{port}",
               "--duration", f"{args.duration:g}", "--speedup", f"{args.speedup:g}", "--log-dir", str(run_dir / "gcs")]
        t0 = time.time()
        with (run_dir / "gcs.log").open("w") as out:
            rc = subprocess.run(["nice", "-n", "10", *cmd], stdout=out, stderr=subprocess.STDOUT, cwd=REPO,
                                timeout=args.timeout).returncode
        wall = time.time() - t0
    finally:
        stop_fleet(fleet)
    row: dict[str, object] = {"rc": rc, "wall_s": wall, "followers": []}
    tlog = run_dir / "gcs" / "flight.tlog"
    if tlog.exists():
        row["separation_m"] = separation_from_tlog(tlog, sc.formation.safety_radius_m).min_m
    metrics_path = run_dir / "gcs" / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    try:
        errors, w0, w1 = follower_errors(str(config), tlog, speedup=args.speedup)
    except SystemExit as exc:
        row["error"] = str(exc)
        return row
    row["window_s"] = w1 - w0
    run_json = run_dir / "gcs" / "run.json"
    corr = published_corrections(run_json) if run_json.exists() else {}
    aligned = {e.sysid: e for e in follower_errors(str(config), tlog,
                                                   corrections=corr, speedup=args.speedup)[0]} if corr else {}
    row["followers"] = [{"sysid": e.sysid, "rms_m": e.rms_m, "max_m": e.max_m, "rms_alt_m": e.rms_alt_m,
                         "aligned_rms_m": aligned[e.sysid].rms_m if e.sysid in aligned else e.rms_m,
                         "gcs_rms_m": (metrics.get(str(e.sysid)) or {}).get("rms_m")} for e in errors]
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "paper.toml")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=40.0, help="formation flight, s (gcs --duration)")
    ap.add_argument("--speedup", type=float, default=1.0, help="ArduCopter only (PX4 SIH runs at real time)")
    ap.add_argument("--sitl", type=Path, default=SHARED_SITL, help="directory with run-px4 / run-ardupilot")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="PX4 parameter (repeatable)")
    ap.add_argument("--keep", type=Path, help="keep the runs' directories under this directory")
    ap.add_argument("--timeout", type=float, default=900.0, help="wall s per gcs run")
    ap.add_argument("--vehicles", type=int, default=0, help="fly only the config's first N vehicles")
    args = ap.parse_args(argv)
    if args.autopilot == "px4" and args.speedup != 1.0:
        ap.error("--speedup: PX4 SIH runs at real time")
    if not (args.sitl / ("run-px4" if args.autopilot == "px4" else "run-ardupilot")).exists():
        ap.error(f"--sitl {args.sitl}: no SITL scripts there")
    print(f"real {args.autopilot} SITL, {args.config.name}, --duration {args.duration:g} --speedup {args.speedup:g}, "
          f"{args.runs} run(s); load {os.getloadavg()[0]:.2f}", flush=True)
    print(f"{'run':>3} {'rc':>3} {'sysid':>5} {'RMS m':>7} {'max m':>7} {'alt RMS':>7} {'aligned':>7} "
          f"{'gcs RMS':>7} {'sep m':>6}  load")
    with tempfile.TemporaryDirectory(prefix="bench_real_sitl") as tmp:
        base = args.keep or Path(tmp)
        for k in range(args.runs):
            row = one_run(args, base / f"run{k}")
            load = os.getloadavg()[0]
            if "error" in row or not row["followers"]:
                print(f"{k:>3} {row['rc']:>3}  {row.get('error', 'no followers measured')}  {load:.2f}", flush=True)
                continue
            for f in row["followers"]:  # type: ignore[attr-defined]
                g = f["gcs_rms_m"]
                print(f"{k:>3} {row['rc']:>3} {f['sysid']:>5} {f['rms_m']:>7.3f} {f['max_m']:>7.3f} "
                      f"{f['rms_alt_m']:>7.3f} {f['aligned_rms_m']:>7.3f} {g if g is None else f'{g:.3f}':>7} "
                      f"{row.get('separation_m', float('nan')):>6.2f}  {load:.2f}", flush=True)
    print("RMS/max: horizontal distance from the slot (tlog, as an outsider: tests.bench.tlog_rms, the positions the "
          "vehicles reported); alt RMS: vertical; aligned: RMS with the gcs's published frame corrections removed "
          "(run.json: the frame it flew); gcs RMS: its own metrics.json (the law's errors after settle_s); sep: the "
          "least 3-D distance between two airborne vehicles over the run (tlog); load: 1-min load average.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
