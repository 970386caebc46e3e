"""Every benchmark of issue 11 in one run, one table.

    python -m tests.bench.run_all                      # the full set (~15 min on 2 cores)
    python -m tests.bench.run_all --smoke              # a tiny size of each (CI's smoke test, ~40 s)
    python -m tests.bench.run_all --fleet 10 25 --flight-s 40 --skip tui

Rows (each is one of the benchmark scripts next to this file, called as a function):
- ``vehicle``: one vehicle_sim process at ``--speedup X`` (bench_vehicle.bench_process): the
  real-time factor it sustains against the one asked, its CPU;
- ``fleet``: ``gcs --headless --spawn`` flying N vehicle_sim processes at real time
  (bench_station.run_station): the worst vehicle's RTF, CPU per vehicle process, the gcs's CPU,
  setpoints (worst rate, worst p99 gap), telemetry -> setpoint latency, formation RMS after
  settling (worst follower);
- ``gcs core``: the gcs's MAVLink core against N scripted vehicles in one process
  (bench_gcs.bench): latency, setpoint gaps, the receive path's messages per CPU second;
- ``offline``: the offline simulator (formation.offline.simulate): sim s per wall s, for the
  paper's 3 vehicles and configs/line100.toml cut to N;
- ``safety``: the safety filter per control tick (bench_safety.filter_cost): CPU, N vehicles
  flying the formation (no QP), reversing their line through itself (a QP each tick) and forming
  up from homes 2 m apart (every neighbour pair at the radius);
- ``tui``: the Textual TUI rendering N moving vehicles at 10 Hz (bench_tui.measure): CPU;
- ``route``: a route's sample(t) CPU cost and configs/route_square.toml flown offline on its .plan
  and .waypoints (bench_route.measure): the followers' RMS;
- ``real px4`` and ``follow`` (only with ``--real-sitl DIR``): the paper scenario on real PX4 SITL
  (bench_real_sitl.one_run); ArduCopter's FOLLOW mode and skein's followers around a leader flying
  its own AUTO square on real ArduCopter SITL (bench_follow.run): the worst follower's RMS on the
  straight legs;
- ``separation``: a line whose followers start on the mirror side of their slots, flown offline
  with optimal and with fixed slot assignment (bench_separation.measure): the minimum pairwise
  separation, the pairs inside 2 m; the station's per-tick separation measure at 10 and 100 vehicles.

Figures are wall-clock measurements on whatever machine runs this: other load changes them
(the load average is printed). Nothing here asserts a timing.
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]

SECTIONS = ("vehicle", "fleet", "gcs", "offline", "safety", "tui", "route", "separation", "real", "follow")


@dataclass
class Row:
    bench: str
    n: int
    rtf: float = math.nan
    veh_cpu_pct: float = math.nan
    cpu_pct: float = math.nan  # the gcs's (fleet, gcs core: n/a) or the TUI's
    sp_hz: float = math.nan
    gap_p99_ms: float = math.nan
    lat_p50_ms: float = math.nan
    lat_p99_ms: float = math.nan
    rms_m: float = math.nan
    notes: str = ""
    extra: dict[str, float] = field(default_factory=dict)


COLUMNS = (("benchmark", 9, "bench", "s"), ("N", 4, "n", "d"), ("RTF", 8, "rtf", ".3f"),
           ("CPU/veh %", 9, "veh_cpu_pct", ".2f"), ("gcs/TUI %", 9, "cpu_pct", ".1f"),
           ("sp Hz", 6, "sp_hz", ".2f"), ("gap p99", 8, "gap_p99_ms", ".1f"), ("lat p50", 8, "lat_p50_ms", ".2f"),
           ("lat p99", 8, "lat_p99_ms", ".2f"), ("RMS m", 7, "rms_m", ".3f"))


def format_table(rows: list[Row]) -> str:
    def cell(r: Row, attr: str, fmt: str, width: int) -> str:
        v = getattr(r, attr)
        if isinstance(v, float) and math.isnan(v):
            return f"{'-':>{width}}"
        return f"{v:>{width}{fmt}}" if fmt != "s" else f"{v:<{width}}"

    head = " ".join(f"{name:<{w}}" if fmt == "s" else f"{name:>{w}}" for name, w, _, fmt in COLUMNS) + "  notes"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(" ".join(cell(r, a, fmt, w) for _, w, a, fmt in COLUMNS) + f"  {r.notes}")
    lines.append("RTF: sim/wall (vehicle: sustained at the speedup asked; fleet: worst vehicle; offline: whole run). "
                 "CPU in % of one core. sp Hz: worst vehicle's setpoint rate; gap p99: worst vehicle's p99 gap "
                 "between setpoints (ms); lat: setpoint sent − the leader's telemetry that triggered it (ms); "
                 "RMS: worst follower after settling.")
    return "\n".join(lines)


def vehicle_rows(speedups: list[float], wall_s: float) -> list[Row]:
    from tests.bench import bench_vehicle

    rows = []
    for x in speedups:
        r = bench_vehicle.bench_process(x, wall_s)
        rows.append(Row("vehicle", 1, rtf=r["rtf"], veh_cpu_pct=r["cpu_pct"],
                        notes=f"--speedup {x:g}: {r['rtf'] / x:.1%} of asked; command RTT p99 "
                              f"{r['rtt_p99_ms']:.1f} ms"))
    return rows


def fleet_rows(sizes: list[int], flight_s: float, bus: bool, speedup: float = 1.0,
               window_s: float = 15.0, busy: tuple[float, ...] = (0.0,)) -> list[Row]:
    from tests.bench import bench_station

    rows = []
    for n, load in itertools.product(sizes, busy):
        try:
            r = bench_station.run_station(n, flight_s, bus=bus, speedup=speedup, window_s=window_s, busy=load)
        except RuntimeError as exc:  # the mission failed: say so in the table, go on with the others
            rows.append(Row("fleet", n, notes=f"FAILED: {str(exc).splitlines()[-1][:100]}"))
            continue
        rows.append(Row("fleet", n, rtf=r["rtf_min"], veh_cpu_pct=100 * r["veh_cpu_mean"], cpu_pct=100 * r["gcs_cpu"],
                        sp_hz=r["sp_rate_min_hz"], gap_p99_ms=r["gap_p99_worst_ms"], lat_p50_ms=r["lat_p50_ms"],
                        lat_p99_ms=r["lat_p99_ms"], rms_m=r["rms_worst_m"],
                        notes=(f"busy loop {load:g} core, " if load else "")
                        + f"{r['processes']} processes, vehicle CPU max {100 * r['veh_cpu_max']:.2f} %, "
                              f"tlog RMS worst {r['tlog_rms_worst_m']:.3f} m, "
                              f"gcs waiting for a CPU {100 * r['gcs_wait']:.0f} % of the time, "
                              f"{r['window_s']:.0f} s of FLY" + (", bus on" if bus else "")
                              + (f", at --speedup {speedup:g}" if speedup != 1.0 else "")))
    return rows


def gcs_rows(sizes: list[int], fly_s: float) -> list[Row]:
    from tests.bench import bench_gcs

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            r = bench_gcs.bench(n, fly_s, Path(tmp))
            rows.append(Row("gcs core", n, sp_hz=r["sp_rate_hz"], gap_p99_ms=r["worst_gap_p99_ms"],
                            lat_p50_ms=r["lat_p50_ms"], lat_p99_ms=r["lat_p99_ms"],
                            notes=f"receive path {r['capacity_msgs_per_cpu_s'] / 1e3:.1f}k msgs/CPU-s, "
                                  f"step p50 {r['step_p50_ms']:.2f} ms p99 {r['step_p99_ms']:.2f} ms"))
    return rows


def offline_rows(sizes: list[int], duration_s: float | None) -> list[Row]:
    from formation.offline import simulate
    from formation.scenario import load_scenario
    from tests.bench import bench_station
    from vehicle_sim import kernels

    k = kernels.select(True)   # what simulate uses; loaded (or compiled) here, outside the timing
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            if n == 3:
                path, what = REPO / "configs" / "paper.toml", "paper.toml"
            else:
                path, what = Path(tmp) / f"line{n}.toml", f"line100.toml cut to {n}"
                path.write_text(bench_station.config_text(n, duration_s or 60.0))
            sc = load_scenario(path)
            t0 = time.perf_counter()
            res = simulate(sc, duration_s=duration_s)
            wall = time.perf_counter() - t0
            rows.append(Row("offline", n, rtf=res.sim_time_s / wall,
                            notes=f"{what}: {res.sim_time_s:.0f} sim s in {wall:.1f} s, "
                                  f"{'compiled' if k.compiled else 'pure-Python'} kernels"))
    return rows


def safety_rows(sizes: list[int], ticks: int) -> list[Row]:
    from tests.bench import bench_safety

    rows = []
    for n in sizes:
        calm = bench_safety.filter_cost(n, ticks, case="passthrough")
        cross = bench_safety.filter_cost(n, ticks, case="reversing")
        tight = bench_safety.filter_cost(n, ticks, case="formup2m")
        rows.append(Row("safety", n, notes=f"filter CPU/tick: formation {calm['cpu_ms']:.2f} ms (no QP), line "
                                          f"reversing {cross['cpu_ms']:.2f} ms (QP on {cross['solved']}/{ticks}), "
                                          f"closest {cross['closest_m']:.2f} m; form-up from homes 2 m apart "
                                          f"{tight['cpu_ms']:.2f} ms (p99 {tight['p99_ms']:.2f} ms, braking on "
                                          f"{tight['braked']}/{ticks})"))
    return rows


def tui_rows(sizes: list[int], seconds: float) -> list[Row]:
    from tests.bench import bench_tui

    rows = []
    for n in sizes:
        r = asyncio.run(bench_tui.measure(n, seconds))
        rows.append(Row("tui", n, cpu_pct=r["cpu_pct"],
                        notes=f"{r['fps']:.1f} frames/s, {r['ms_per_frame']:.1f} ms CPU per frame (140x45)"))
    return rows


def route_rows(with_offline: bool) -> list[Row]:
    from tests.bench import bench_route

    r = bench_route.measure(with_offline)
    notes = f"sample(t) {r['route_sample_us']:.1f} µs CPU (S-curve {r['s_curve_sample_us']:.1f})"
    if not with_offline:
        return [Row("route", 3, notes=notes)]
    return [Row("route", 3, rms_m=r[f"{m}:rms_m"], notes=f"{m} offline, leader off route max "
                f"{r[f'{m}:leader_max_m']:.2f} m; {notes}") for m in bench_route.MISSIONS]


def real_rows(sitl: Path, runs: int) -> list[Row]:
    from tests.bench import bench_real_sitl

    rows = []
    for k in range(runs):
        a = argparse.Namespace(sitl=sitl, autopilot="px4", config=REPO / "configs" / "paper.toml", duration=40.0,
                               speedup=1.0, param=[], timeout=900.0)
        with tempfile.TemporaryDirectory() as tmp:
            r = bench_real_sitl.one_run(a, Path(tmp))
        fol = r["followers"]
        assert isinstance(fol, list)
        if not fol:
            rows.append(Row("real px4", 3, notes=f"run {k}: FAILED (gcs exit {r['rc']}) {r.get('error', '')}"))
            continue
        worst = max(fol, key=lambda f: f["rms_m"])
        rows.append(Row("real px4", 3, rms_m=worst["rms_m"],
                        notes=f"run {k}: paper.toml on PX4 SITL SIH, cold start, gcs exit {r['rc']}, worst follower "
                              f"{worst['sysid']} max {worst['max_m']:.2f} m (tlog, outsider), "
                              f"load {os.getloadavg()[0]:.1f}"))
    return rows


def follow_rows(sitl: Path) -> list[Row]:
    from tests.bench import bench_follow

    rows = []
    for r in bench_follow.run(bench_follow.parser().parse_args(["--sitl", str(sitl)])):
        if not isinstance(r, bench_follow.Result):
            rows.append(Row("follow", 3, notes=f"{r[0]}: {r[1]}"))
            continue
        if not r.errors:
            rows.append(Row("follow", 3, notes=f"{r.method}: no samples on the straight legs ({r.note})"))
            continue
        worst = max(r.errors, key=lambda e: e.rms_m)
        rows.append(Row("follow", 3, rms_m=worst.rms_m, notes=(
            f"{r.method} ({r.note}): square mission on real ArduCopter SITL, straight legs, worst follower "
            f"{worst.sysid} max {worst.max_m:.2f} m (tlog, outsider), leader {r.rate_hz:.0f} Hz, "
            f"load {os.getloadavg()[0]:.1f}")))
    return rows


def separation_rows(n: int, duration_s: float) -> list[Row]:
    from tests.bench import bench_separation

    r = bench_separation.measure(n, duration_s)
    return [Row("separation", n, notes=(
        f"min {r['optimal:min_m']:.2f} m optimal, {r['fixed:min_m']:.2f} m fixed "
        f"({r['fixed:pairs_inside']:.0f} pairs inside 2 m); measure {r['monitor_100_us']:.0f} µs/tick at 100"))]


def run(args: argparse.Namespace, out: Callable[[str], None] = print) -> list[Row]:
    plan: list[tuple[str, Callable[[], list[Row]]]] = [
        ("vehicle", lambda: vehicle_rows(args.speedups, args.vehicle_wall_s)),
        ("fleet", lambda: fleet_rows(args.fleet, args.flight_s, args.bus, args.fleet_speedup, args.fleet_window_s,
                                     tuple(args.fleet_busy))),
        ("gcs", lambda: gcs_rows(args.gcs, args.gcs_fly_s)),
        ("offline", lambda: offline_rows(args.offline, args.offline_s)),
        ("safety", lambda: safety_rows(args.safety, args.safety_ticks)),
        ("tui", lambda: tui_rows(args.tui, args.tui_s)),
        ("route", lambda: route_rows(args.route_offline)),
        ("separation", lambda: separation_rows(args.separation, args.separation_s)),
    ]
    if args.real_sitl is not None:
        plan.append(("real", lambda: real_rows(args.real_sitl, args.real_runs)))
        plan.append(("follow", lambda: follow_rows(args.real_sitl)))
    rows: list[Row] = []
    for name, make in plan:
        if name in args.skip:
            continue
        t0 = time.monotonic()
        out(f"[bench] {name} ...")
        got = make()
        out(f"[bench] {name}: {len(got)} row(s) in {time.monotonic() - t0:.0f} s")
        rows += got
    return rows


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="a tiny size of each (what CI runs): no figure means much")
    ap.add_argument("--speedups", type=float, nargs="*", default=[1000.0], help="single vehicle: speedups asked")
    ap.add_argument("--vehicle-wall-s", type=float, default=5.0, help="single vehicle: wall seconds per speedup")
    ap.add_argument("--fleet", type=int, nargs="*", default=[10, 25, 50, 100], help="fleet sizes (real processes)")
    ap.add_argument("--flight-s", type=float, default=60.0, help="fleet: formation flight, sim s")
    ap.add_argument("--fleet-window-s", type=float, default=15.0,
                    help="fleet: fly at least this long after settling (sim s; the RMS's window)")
    ap.add_argument("--bus", action="store_true", help="fleet: open the zenoh fleet bus too")
    ap.add_argument("--fleet-busy", type=float, nargs="+", default=[0.0, 0.5], metavar="F",
                    help="fleet: each size once per F, with another process at nice 0 taking F of a core "
                         "(issue 21: 0 and 0.5)")
    ap.add_argument("--fleet-speedup", type=float, default=1.0,
                    help="fleet: --speedup of the gcs and its vehicles (default 1: the real-time figures)")
    ap.add_argument("--gcs", type=int, nargs="*", default=[3, 20, 100], help="gcs core: sizes")
    ap.add_argument("--gcs-fly-s", type=float, default=10.0, help="gcs core: wall seconds of FLY per size")
    ap.add_argument("--offline", type=int, nargs="*", default=[3, 100], help="offline simulator: sizes (3 = paper)")
    ap.add_argument("--offline-s", type=float, default=None, help="offline: formation flight, sim s (default: config)")
    ap.add_argument("--safety", type=int, nargs="*", default=[10, 100], help="safety filter: vehicles")
    ap.add_argument("--safety-ticks", type=int, default=600, help="safety filter: control ticks per case")
    ap.add_argument("--tui", type=int, nargs="*", default=[3, 100], help="TUI: vehicles")
    ap.add_argument("--tui-s", type=float, default=5.0, help="TUI: wall seconds per size")
    ap.add_argument("--no-route-offline", dest="route_offline", action="store_false",
                    help="route: only the sample cost, not the offline flights")
    ap.add_argument("--real-sitl", type=Path, default=None, metavar="DIR",
                    help="real, follow: the directory with run-px4 and run-ardupilot (e.g. ../shared/sitl); "
                         "without it no real rows")
    ap.add_argument("--real-runs", type=int, default=3, help="real: cold-start runs")
    ap.add_argument("--separation", type=int, default=7, help="separation: vehicles of the mirrored line (2..7)")
    ap.add_argument("--separation-s", type=float, default=20.0, help="separation: formation flight, sim s")
    ap.add_argument("--skip", nargs="*", default=[], choices=SECTIONS, help="sections to leave out")
    return ap


SMOKE = {"speedups": [50.0], "vehicle_wall_s": 2.0, "fleet": [2], "flight_s": 12.0, "fleet_speedup": 4.0,
         "fleet_busy": [0.5],   # one run, through the busy loop too
         "fleet_window_s": 3.0,
         "gcs": [3], "gcs_fly_s": 2.0,
         "offline": [3, 4], "offline_s": 3.0, "safety": [10], "safety_ticks": 40, "tui": [3], "tui_s": 1.0,
         "route_offline": False, "separation": 3, "separation_s": 2.0}


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.smoke:
        for k, v in SMOKE.items():
            setattr(args, k, v)
    print(f"skein benchmarks on {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}"
          + (" (smoke sizes)" if args.smoke else ""), flush=True)
    rows = run(args, out=lambda s: print(s, flush=True))
    print()
    print(format_table(rows))
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
