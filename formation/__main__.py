"""``python -m formation CONFIG --out DIR``: fly a scenario offline and write its results.

    python -m formation configs/paper.toml --out runs/paper --start common

Writes DIR/metrics.json (per follower sysid: convergence_s, rms_m, max_m, yaw_rms_rad,
yaw_max_abs_rad; plus an "extras" block), DIR/trajectory.csv (true state,
``t_s,sysid,n_m,e_m,d_m,yaw_rad``, common NED frame, at [sim].record_rate_hz ≥ 10 Hz),
DIR/errors.csv (per follower and control tick: true and measured errors, commands) and,
when matplotlib is installed (the [plot] extra), PNG figures like the paper's Figs 5–8.
The command-line options override the file's [sim] table and law switching.
A bad configuration prints one line naming the file and key and exits with status 2.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from formation.config import ConfigError
from formation.metrics import PAPER_YAW_BAND_RAD
from formation.offline import OfflineError, OfflineResult, simulate, vehicle_params
from formation.scenario import load_scenario


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m formation", description="Fly a formation scenario offline (in-process "
                "simulated vehicles, deterministic) and write metrics.json, trajectory.csv and figures.")
    p.add_argument("config", help="scenario TOML (the gcs format, e.g. configs/paper.toml; optional [sim] table)")
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument("--duration-s", type=float, help="formation flight time, s (default: the scenario's)")
    p.add_argument("--start", choices=("homes", "common"),
                   help="'common': every vehicle starts at the leader's home, as in the paper (they overlap)")
    p.add_argument("--switching", choices=("sign", "sat", "tanh"), help="override formation.law.switching")
    p.add_argument("--seed", type=int, help="override sim.seed")
    p.add_argument("--pos-noise-m", type=float, help="GPS-like position noise σ, m")
    p.add_argument("--vel-noise-m-s", type=float, help="velocity noise σ, m/s")
    p.add_argument("--delay-s", type=float, help="command delay, s")
    p.add_argument("--drop", type=float, help="probability of dropping each setpoint, [0, 1)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def _progress(elapsed: float, total: float) -> None:
    print(f"  formation t = {elapsed:6.1f} / {total:.0f} s", file=sys.stderr, flush=True)


def write_outputs(result: OfflineResult, out: Path, *, plots: bool = True) -> list[Path]:
    """metrics.json, trajectory.csv, errors.csv and (if matplotlib is present) the figures."""
    out.mkdir(parents=True, exist_ok=True)
    metrics = result.metrics()
    doc: dict[str, Any] = {str(s): m.to_json_dict() for s, m in metrics.items()}
    doc_extras = {str(s): m.extras_json_dict() for s, m in metrics.items()}
    written = [out / "metrics.json", out / "trajectory.csv", out / "errors.csv"]
    with (out / "metrics.json").open("w") as f:
        json.dump({**doc, "extras": {"followers": doc_extras, "formation_start_s": result.formation_start_s,
                                     "fly_start_s": result.fly_start_s, "end_s": result.end_s,
                                     "setpoints_sent": result.setpoints_sent,
                                     "setpoints_dropped": result.setpoints_dropped,
                                     "settle_s": result.scenario.formation.settle_s}}, f, indent=2)
    with (out / "trajectory.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "sysid", "n_m", "e_m", "d_m", "yaw_rad"])
        series = result.vehicles
        n = min(len(s.t_s) for s in series.values())
        for i in range(n):
            for sysid, s in series.items():
                w.writerow([f"{s.t_s[i]:.4f}", sysid, f"{s.n_m[i]:.4f}", f"{s.e_m[i]:.4f}", f"{s.d_m[i]:.4f}",
                            f"{s.yaw_rad[i]:.5f}"])
    with (out / "errors.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "sysid", "ex_m", "ey_m", "epsi_rad", "ex_meas_m", "ey_meas_m", "epsi_meas_rad",
                    "vx_cmd_m_s", "vy_cmd_m_s", "wz_cmd_rad_s", "vz_cmd_m_s"])
        for sysid, s in result.followers.items():
            cols = (s.ex_m, s.ey_m, s.epsi_rad, s.ex_meas_m, s.ey_meas_m, s.epsi_meas_rad, s.vx_cmd_m_s,
                    s.vy_cmd_m_s, s.wz_cmd_rad_s, s.vz_cmd_m_s)
            for i in range(len(s.t_s)):
                w.writerow([f"{s.t_s[i]:.4f}", sysid, *(f"{c[i]:.5f}" for c in cols)])
    if plots and importlib.util.find_spec("matplotlib") is not None:
        written += write_figures(result, out)
    return written


def write_figures(result: OfflineResult, out: Path) -> list[Path]:
    """The paper's Figs 5–8 for one run (plus the commanded velocity)."""
    from formation import plots

    sc = result.scenario
    lid = sc.fleet.leader.sysid
    t0 = result.formation_start_s
    label = {v.sysid: f"{'leader' if v.sysid == lid else 'follower'} {v.sysid}" for v in sc.fleet.vehicles}
    tracks = {label[s]: (v.n_m, v.e_m, v.d_m) for s, v in result.vehicles.items()}
    errs = {label[s]: (f.t_s - t0, f.ex_m, f.ey_m) for s, f in result.followers.items()}
    yaws = {label[s]: (f.t_s - t0, f.epsi_rad) for s, f in result.followers.items()}
    cmds = {label[s]: (f.t_s - t0, f.vx_cmd_m_s) for s, f in result.followers.items()}
    law = sc.formation.law.switching
    return [
        plots.trajectories_3d(tracks, out / "fig5_trajectories_3d.png"),
        plots.trajectories_xy(tracks, out / "fig6_trajectories_xy.png"),
        plots.formation_errors(errs, out / "fig7_errors_xy.png", window_s=10.0),
        plots.yaw_errors(yaws, out / "fig8_yaw_error.png", band_rad=PAPER_YAW_BAND_RAD, detail_s=10.0,
                         title=f"Yaw error $e_\\psi$ (dashed: the paper's first-5-s band), law {law}"),
        plots.command_traces(cmds, out / "commands_vx.png",
                             title=f"Follower forward-velocity command, switching = {law}"),
    ]


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        sc = load_scenario(args.config)
        sim_changes: dict[str, Any] = {}
        for opt, key in (("start", "start"), ("seed", "seed"), ("pos_noise_m", "pos_noise_m"),
                         ("vel_noise_m_s", "vel_noise_m_s"), ("delay_s", "command_delay_s"),
                         ("drop", "drop_probability")):
            if getattr(args, opt) is not None:
                sim_changes[key] = getattr(args, opt)
        try:
            if sim_changes:
                sc = sc.with_sim(**sim_changes)
            if args.switching is not None:
                sc = sc.with_law(switching=args.switching)
        except ValueError as exc:
            raise ConfigError(f"command line: {exc}") from None
        if args.duration_s is not None and not args.duration_s > 0.0:
            raise ConfigError("command line: --duration-s must be > 0")
        vehicle_params(sc)  # [fleet.params] against vehicle_sim's table, before anything runs
    except ConfigError as exc:
        print(f"python -m formation: {exc}", file=sys.stderr)
        return 2
    duration = sc.flight_duration_s() if args.duration_s is None else args.duration_s
    if not args.quiet:
        print(f"{sc.source}: {len(sc.fleet.vehicles)} vehicles, {duration:g} s of formation flight, "
              f"law {sc.formation.law.switching}, start {sc.sim.start}", file=sys.stderr, flush=True)
    wall = time.perf_counter()
    try:
        result = simulate(sc, duration_s=args.duration_s, progress=None if args.quiet else _progress)
    except OfflineError as exc:
        print(f"python -m formation: {exc}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - wall
    written = write_outputs(result, Path(args.out), plots=not args.no_plots)
    if not args.quiet:
        sim_s = result.end_s
        print(f"simulated {sim_s:.1f} s in {wall:.1f} s ({sim_s / wall:.0f}x real time)", file=sys.stderr)
        for sysid, m in result.metrics().items():
            d = m.to_json_dict()
            print(f"  follower {sysid}: " + ", ".join(
                f"{k} {v:.4g}" if v is not None else f"{k} -" for k, v in d.items()), file=sys.stderr)
        for p in written:
            print(f"  wrote {p}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
