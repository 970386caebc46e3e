"""``gcs``: the skein ground station.

    gcs --headless --config configs/paper.toml --spawn --speedup 5
    gcs                      # no terminal: headless on the embedded default config

Exit status: 0 the mission was flown and the fleet landed; 1 the mission failed (the reason
is printed; the fleet was told to hold); 2 bad command line or configuration (one line, no
traceback); 130 interrupted (Ctrl-C / SIGTERM: the fleet was told to land).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from gcs.config import ENDPOINT_KINDS, ConfigError, load_config, parse_endpoint

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="gcs",
        description="skein ground station: flies a leader-follower quadrotor formation over MAVLink "
                    "(vehicle_sim processes, ArduPilot or PX4).",
        epilog="Every run writes flight.tlog (all MAVLink traffic), metrics.json, run.json, trajectory.csv and, "
               "with matplotlib, PNG figures to its log directory.")  # fmt: skip
    p.add_argument("--headless", action="store_true",
                   help="run without a UI, printing progress (the TUI is not built yet: this is the only mode)")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="scenario TOML (default: the embedded default, a small 3-vehicle V)")
    p.add_argument("--spawn", action="store_true",
                   help="start one vehicle_sim process per configured vehicle; stop them all at exit")
    p.add_argument("--speedup", type=float, metavar="X", help="sim time / wall time (default: the config's)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="formation flight time in sim seconds from formation start, then land")
    p.add_argument("--log-dir", type=Path, metavar="DIR", help="where logs go (default: the config's gcs.log_dir)")
    p.add_argument("--listen", metavar="udpin:HOST:PORT",
                   help="the vehicle listener (default: the config's link.listen, udpin:0.0.0.0:14550)")
    p.add_argument("--endpoint", action="append", default=[], metavar="udpout:HOST:PORT",
                   help="another vehicle link, repeatable: udpout:HOST:PORT, tcp:HOST:PORT (client, e.g. "
                        "ArduPilot SITL's 5760) or serial:DEVICE:BAUD")
    p.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                   help="forward all vehicle traffic to another ground station (QGC, MAVProxy), repeatable")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from gcs.runner import RunOptions, run

    try:
        args = build_parser().parse_args(argv)
        cfg = load_config(args.config)
        speedup = cfg.gcs.speedup if args.speedup is None else args.speedup
        if not speedup > 0 or speedup > 1000:
            raise UsageError(f"--speedup must be in (0, 1000], got {speedup:g}")
        if args.duration is not None and not args.duration > 0:
            raise UsageError(f"--duration must be > 0, got {args.duration:g}")
        listen = args.listen or cfg.link.listen
        try:
            parse_endpoint(listen, allowed=("udpin",))
            for e in args.endpoint:
                parse_endpoint(e, allowed=ENDPOINT_KINDS)
            for o in args.out:
                parse_endpoint(o, allowed=("udp", "udpout"))
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        opts = RunOptions(
            speedup=speedup,
            log_dir=args.log_dir or Path(cfg.gcs.log_dir),
            listen=listen,
            endpoints=tuple(cfg.link.endpoints) + tuple(args.endpoint),
            out=tuple(cfg.link.out) + tuple(args.out),
            spawn=args.spawn,
            duration_s=args.duration,
        )
    except (UsageError, ConfigError) as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if not args.headless:
        print("[gcs] note: the TUI is not available yet; running headless", file=sys.stderr)
    try:
        result = run(cfg, opts, printer=lambda s: print(s, flush=True))
    except OSError as exc:  # e.g. the listener's port is in use
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    if result.ok:
        print(f"[gcs] OK: {result.reason}", flush=True)
        return EXIT_OK
    print(f"gcs: {'interrupted' if result.interrupted else 'mission failed'}: {result.reason}", file=sys.stderr)
    return EXIT_INTERRUPTED if result.interrupted else EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
