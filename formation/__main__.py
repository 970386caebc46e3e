"""``python -m formation CONFIG --out DIR``: fly a scenario offline and write its results.

    python -m formation configs/paper.toml --out out/paper --start common

Flies the ground station's own mission (``formation.mission``) against in-process simulated
vehicles and writes the same files as ``gcs`` (``formation.report``): DIR/metrics.json (per
follower sysid: convergence_s, rms_m, max_m, yaw_rms_rad, yaw_max_abs_rad), DIR/run.json
(outcome, times, events, extras), DIR/trajectory.csv (true state, ``t_s,sysid,n_m,e_m,d_m,yaw_rad``,
formation frame, t since formation start, at [sim].record_rate_hz ≥ 10 Hz), DIR/errors.csv (per
follower and control tick: true and measured errors, commands) and, when matplotlib is installed
(the [plot] extra), PNG figures like the paper's Figs 5–8.
The command-line options override the file's [sim] table and law switching.
A bad configuration prints one line naming the file and key and exits with status 2.
Progress goes to stderr: a progress bar updated in place when stderr is a terminal, a line every
10 s of formation flight otherwise (``--quiet``: none).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn, TextIO

from formation.config import ConfigError
from formation.offline import OfflineError, offline_report, simulate, vehicle_params
from formation.report import write_reports
from formation.scenario import load_scenario, route_warnings

LEVEL_NAMES = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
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
    p.add_argument("--delay-s", type=float, help="setpoint delay (downlink: the law's command acts this late), s")
    p.add_argument("--telemetry-delay-s", type=float,
                   help="telemetry delay (uplink: the law sees the vehicles this late), s")
    p.add_argument("--drop", type=float, help="probability of dropping each setpoint, [0, 1)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--log-level", type=_level, default=logging.WARNING, metavar="LEVEL",
                   help="log records of this level and above to stderr: DEBUG, INFO, WARNING, ERROR, CRITICAL "
                        "(default WARNING; INFO shows the mission's events)")
    p.add_argument("--debug", action="store_true",
                   help="--log-level DEBUG, and an unexpected error prints its traceback instead of one line")
    return p


def _level(text: str) -> int:
    name = text.strip().upper()
    if name not in LEVEL_NAMES:
        raise argparse.ArgumentTypeError(f"invalid log level {text!r}: one of {', '.join(LEVEL_NAMES)}")
    return int(logging.getLevelName(name))


BAR_WIDTH = 30
BAR_EVERY_S = 1.0  # formation seconds between bar updates (the plain lines: every 10 s)
LINES_EVERY_S = 10.0


def _progress(elapsed: float, total: float) -> None:
    print(f"  formation t = {elapsed:6.1f} / {total:.0f} s", file=sys.stderr, flush=True)


def bar_text(elapsed: float, total: float, width: int = BAR_WIDTH) -> str:
    """``  formation [#########.....................]  30%   75.0 / 250 s`` (plain ASCII)."""
    frac = 0.0 if not total > 0 else min(1.0, max(0.0, elapsed / total))
    filled = round(frac * width)
    return f"  formation [{'#' * filled}{'.' * (width - filled)}] {frac:4.0%} {elapsed:6.1f} / {total:.0f} s"


class ProgressBar:
    """One carriage-return-updated line on a terminal; ``done()`` ends it with a newline."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.drawn = False
        self.total = 0.0

    def __call__(self, elapsed: float, total: float) -> None:
        self.total = total
        self.stream.write("\r" + bar_text(elapsed, total))
        self.stream.flush()
        self.drawn = True

    def done(self, completed: bool) -> None:
        if not self.drawn:
            return
        if completed:
            self.stream.write("\r" + bar_text(self.total, self.total))
        self.stream.write("\n")
        self.stream.flush()
        self.drawn = False


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    level = logging.DEBUG if args.debug else args.log_level
    logging.basicConfig(level=level, stream=sys.stderr, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    for quiet in ("matplotlib", "PIL"):
        logging.getLogger(quiet).setLevel(max(level, logging.WARNING))
    try:
        return _run(args)
    except Exception as exc:  # not the user's input (that is exit 2 below): a bug or the machine
        if args.debug:
            raise
        print(f"python -m formation: error: {type(exc).__name__}: {exc} (--debug shows the traceback)",
              file=sys.stderr)
        return 1


def _run(args: argparse.Namespace) -> int:
    try:
        sc = load_scenario(args.config)
        for warning in route_warnings(sc.trajectory, sc.fleet):  # a planner file's items that are not flown
            print(f"python -m formation: warning: {warning}", file=sys.stderr)
        sim_changes: dict[str, Any] = {}
        for opt, key in (("start", "start"), ("seed", "seed"), ("pos_noise_m", "pos_noise_m"),
                         ("vel_noise_m_s", "vel_noise_m_s"), ("delay_s", "command_delay_s"),
                         ("telemetry_delay_s", "telemetry_delay_s"),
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
        if sc.fleet.autopilot != "ardupilot":
            raise ConfigError(f"{sc.source}: fleet.autopilot: the offline simulator flies the ArduPilot "
                              f"personality only, got {sc.fleet.autopilot!r} (gcs --spawn flies it)")
        for v in sc.fleet.vehicles:  # [fleet.params] and each vehicle's own against vehicle_sim's table, first
            vehicle_params(sc, v)
    except ConfigError as exc:
        print(f"python -m formation: {exc}", file=sys.stderr)
        return 2
    duration = sc.flight_duration_s() if args.duration_s is None else args.duration_s
    if not args.quiet:
        print(f"{sc.source}: {len(sc.fleet.vehicles)} vehicles, {duration:g} s of formation flight, "
              f"law {sc.formation.law.switching}, start {sc.sim.start}", file=sys.stderr, flush=True)
    wall = time.perf_counter()
    # A terminal gets a progress bar (carriage return, stderr); a pipe or file the plain lines.
    bar = ProgressBar(sys.stderr) if not args.quiet and sys.stderr.isatty() else None
    progress = None if args.quiet else bar or _progress
    try:
        result = simulate(sc, duration_s=args.duration_s, progress=progress,
                          progress_every_s=BAR_EVERY_S if bar is not None else LINES_EVERY_S)
    except OfflineError as exc:
        if bar is not None:
            bar.done(completed=False)
        print(f"python -m formation: {exc}", file=sys.stderr)
        return 1
    except BaseException:
        if bar is not None:
            bar.done(completed=False)
        raise
    if bar is not None:
        bar.done(completed=True)
    wall = time.perf_counter() - wall
    written = write_reports(offline_report(result), Path(args.out), plots=not args.no_plots)
    if not args.quiet:
        sim_s = result.sim_time_s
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
