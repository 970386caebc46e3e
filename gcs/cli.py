"""``gcs``: the skein ground station.

    gcs --spawn                          # a terminal: the ground station with its TUI, one process
    gcs tui --connect tcp/HOST:7447      # only the TUI, for a ground station elsewhere
    gcs --headless --config configs/paper.toml --spawn --speedup 5 [--bus]
    gcs                                  # no terminal: headless on the embedded default config
    gcs rebuild logs/default/latest      # a killed run's reports, rebuilt from its flight.tlog
    gcs router --listen tcp/0.0.0.0:7447 # a zenoh router for a bus across hosts (README: several hosts)

With the TUI the mission is operator-driven (keys: arm, take off, formation, hold, land, RTL);
headless it runs every phase by itself. The TUI talks to the station only over the zenoh fleet
bus (``--bus-listen``, default tcp/127.0.0.1:7447), so an in-process and a remote TUI are the
same code; ``--bus`` opens the bus in headless mode too, for observers on other machines.

Exit status (``EXIT_CODES``, also in ``--help``): 0 the mission was flown and the fleet landed,
or the TUI quit; 1 the mission failed (the reason is printed; the fleet was told to hold), or an
unexpected error; 2 bad input: command line, configuration, or the station cannot start (a port
in use, a host that does not resolve, a log directory in use; one line, no traceback); 130
interrupted (Ctrl-C / SIGTERM: the fleet was told to land first).

Log directory: ``--log-dir DIR`` is used as given (and refused while another gcs holds
``DIR/gcs.lock``); without it each run gets ``<gcs.log_dir>/<UTC time>-<pid>/`` and
``<gcs.log_dir>/latest`` points to it (``gcs.shell.rundir``).

Logging (``gcs.logs``) is configured once, right after the command line is parsed:
records of ``--log-level`` (default WARNING) and above go to stderr, or to ``gcs.log`` in the
log directory while the TUI owns the terminal. ``--debug`` is ``--log-level DEBUG`` and makes a
fatal error print its full traceback instead of the one ``gcs: error: ...`` line (the exit
status is the same).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import textwrap
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from formation.scenario import route_warnings
from gcs.bus import auth as bus_auth
from gcs.bus.node import DEFAULT_ENDPOINT, BusConfig
from gcs.bus.schema import DEFAULT_FLEET
from gcs.config import ENDPOINT_KINDS, ConfigError, GcsConfig, load_config, parse_endpoint
from gcs.logs import add_logging_arguments, configure_logging, level_of
from mavwire import CMDLINE_WARNING, ENV_VAR, key_from_passphrase, loose_permissions, read_passphrase_file

if TYPE_CHECKING:
    from gcs.shell.station import RunOptions

logger = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    pass


EXIT_CODES = (
    (EXIT_OK, "the mission was flown and the fleet landed (or the TUI quit)"),
    (EXIT_FAILED, "the mission failed (the reason is printed; the fleet was told to hold), or an unexpected error"),
    (EXIT_USAGE, "bad input: command line, configuration, or the station cannot start (a port in use, a host "
                 "that does not resolve, a log directory another gcs holds)"),
    (EXIT_INTERRUPTED, "interrupted (Ctrl-C, SIGTERM): the fleet was told to land first"),
)

DESCRIPTION = """\
skein ground station: flies a leader-follower quadrotor formation over MAVLink (vehicle_sim
processes, ArduPilot or PX4). In a terminal it opens the TUI (operator-driven mission: a arm,
t take off, f formation, h hold, l land, r RTL, ? help, q quit); without a terminal, or with
--headless, it flies the whole mission by itself. 'gcs tui --connect tcp/HOST:PORT' starts only
the TUI, against a ground station elsewhere (see 'gcs tui --help')."""

EPILOG = """\
log directory:
  Each run writes flight.tlog (all MAVLink traffic), metrics.json, run.json, trajectory.csv,
  errors.csv, with --spawn vehicles.log, with the TUI gcs.log and, with matplotlib, PNG figures
  (not with SKEIN_NO_PLOTS=1 in the environment).
  --log-dir DIR: exactly DIR (a later run replaces the files; refused while another gcs holds
  DIR/gcs.lock). Without --log-dir: a new directory per run, <gcs.log_dir>/<UTC time>-<pid>/
  (gcs.log_dir is e.g. logs/default), and <gcs.log_dir>/latest links to the newest run.
  start.json, config.toml and requests.jsonl (written as the run goes) let 'gcs rebuild DIR'
  write the reports again from flight.tlog, e.g. after the gcs was killed with SIGKILL.

quitting:
  Ctrl-C (or SIGTERM) lands the fleet and exits once it is down; a second Ctrl-C exits at once.
  The TUI's q asks first when vehicles are airborne: land and quit, or quit and leave them flying.
  A spawned vehicle_sim is never killed in the air: it is left running, and gcs prints its pid
  and UDP port and how to take it over.

exit status:
""" + "\n".join(textwrap.fill(text, 94, initial_indent=f"  {code:<5}", subsequent_indent=" " * 7)
                for code, text in EXIT_CODES)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, no usage dump
        raise UsageError(message)


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the hand-wrapped description and epilog; the options are wrapped as usual."""


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="gcs", description=DESCRIPTION, epilog=EPILOG, formatter_class=_Formatter)
    p.add_argument("--headless", action="store_true",
                   help="run without a UI, printing progress: every phase runs automatically (the default "
                        "when stdin/stdout is not a terminal)")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="scenario TOML (default: the embedded default, a small 3-vehicle V)")
    p.add_argument("--spawn", action="store_true",
                   help="start one vehicle_sim process per configured vehicle; stop them all at exit")
    p.add_argument("--link-emulator", metavar="FLAGS",
                   help="with --spawn: put the link emulator between the spawned vehicles and the gcs, with these "
                        "'python -m gcs.shell.linkem' flags, e.g. '--loss 0.2 --delay-ms 100 --jitter-ms 30 --seed 1' "
                        "(its delays are wall-clock)")
    p.add_argument("--speedup", type=float, metavar="X", help="sim time / wall time (default: the config's)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="formation flight time in sim seconds from formation start, then land")
    p.add_argument("--log-dir", type=Path, metavar="DIR",
                   help="write this run's files to DIR exactly (refused while another gcs uses it); default: a "
                        "new <gcs.log_dir>/<UTC time>-<pid>/ per run, with <gcs.log_dir>/latest pointing to it")
    p.add_argument("--listen", metavar="udpin:HOST:PORT",
                   help="the vehicle listener (default: the config's link.listen, udpin:0.0.0.0:14550)")
    p.add_argument("--endpoint", action="append", default=[], metavar="udpout:HOST:PORT",
                   help="another vehicle link, repeatable: udpout:HOST:PORT, tcp:HOST:PORT (client, e.g. "
                        "ArduPilot SITL's 5760) or serial:DEVICE:BAUD")
    p.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                   help="forward all vehicle traffic to another ground station (QGC, MAVProxy), repeatable")
    p.add_argument("--out-commands", choices=("signed", "none", "any"),
                   help="what --out stations may send the vehicles: 'signed' (the default: with signing on, only "
                        "what they signed with the key; the rest is dropped and reported), 'none' (nothing: "
                        "watch-only outputs), 'any' (unsigned too, signed by gcs on the way: trusts their address); "
                        "default: the config's link.out_commands")
    p.add_argument("--signing-key-file", metavar="FILE",
                   help="MAVLink 2 signing with key SHA-256(passphrase) (MAVProxy's 'signing setup'), the "
                        "passphrase on FILE's first line: sign everything sent (and forwarded to --out), drop "
                        "unsigned, badly signed and replayed packets from vehicles and --out stations. Without "
                        f"it: --signing-key, then ${ENV_VAR}, then the config's gcs.signing_key_file, then "
                        "gcs.signing_passphrase_env")
    p.add_argument("--signing-key", metavar="PASSPHRASE",
                   help="as --signing-key-file, with the passphrase itself (visible in ps: warns)")
    b = p.add_argument_group("fleet bus (zenoh; always on with the TUI)")
    b.add_argument("--bus", action="store_true",
                   help="headless: open the fleet bus too, so TUIs and observers elsewhere can watch and command")
    b.add_argument("--bus-listen", action="append", metavar="ENDPOINT",
                   help=f"zenoh endpoint to listen on, repeatable (default {DEFAULT_ENDPOINT}; "
                        "e.g. tcp/0.0.0.0:7447 for other machines)")
    b.add_argument("--bus-connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to (a router or another peer), repeatable")
    b.add_argument("--fleet", default=DEFAULT_FLEET, help="fleet name: the <fleet> in skein/<fleet>/... "
                                                          "(default %(default)s)")
    bus_auth.add_arguments(p, station=True)
    add_logging_arguments(p)
    # The usage line names the subcommand too (argparse cannot: `tui` has its own parser).
    own = p.format_usage().removeprefix("usage: ").rstrip()
    p.usage = (own + "\n       gcs tui [--connect ENDPOINT] [--fleet NAME] [...]   (see 'gcs tui --help')"
               "\n       gcs router [--listen ENDPOINT] [...]              (see 'gcs router --help')"
               "\n       gcs rebuild RUN_DIR [--out DIR]                   (see 'gcs rebuild --help')")
    return p


def _wants_tui(args: argparse.Namespace) -> bool:
    return not args.headless and sys.stdin.isatty() and sys.stdout.isatty()


def _fatal(line: str, debug: bool) -> None:
    """The one-line error, or with ``--debug`` the full traceback of the exception being handled."""
    if debug:
        traceback.print_exc(file=sys.stderr)
    else:
        print(line, file=sys.stderr)


def _secret_file(path: str) -> str:
    passphrase = read_passphrase_file(path)
    loose = loose_permissions(path)
    if loose is not None:
        print(f"gcs: warning: {loose}", file=sys.stderr)
    return passphrase


def signing_passphrase(args: argparse.Namespace, cfg: GcsConfig) -> str | None:
    """The MAVLink signing passphrase, from the first source given: --signing-key-file,
    --signing-key (warns: ps shows it), $SKEIN_SIGNING_KEY, the config's gcs.signing_key_file
    (relative to the config file), the variable the config's gcs.signing_passphrase_env names."""
    if args.signing_key_file is not None and args.signing_key is not None:
        raise UsageError("--signing-key and --signing-key-file: give one")
    try:
        if args.signing_key_file is not None:
            return _secret_file(args.signing_key_file)
    except ValueError as exc:
        raise UsageError(f"--signing-key-file: {exc}") from None
    if args.signing_key is not None:
        if not args.signing_key:
            raise UsageError("--signing-key needs a non-empty passphrase")
        print(f"gcs: warning: {CMDLINE_WARNING}", file=sys.stderr)
        return str(args.signing_key)
    if os.environ.get(ENV_VAR):
        return os.environ[ENV_VAR]
    g = cfg.gcs
    if g.signing_key_file is not None:
        path = Path(g.signing_key_file)
        if not path.is_absolute() and args.config is not None:
            path = Path(args.config).parent / path
        try:
            return _secret_file(str(path))
        except ValueError as exc:
            raise UsageError(f"gcs.signing_key_file: {exc}") from None
    if g.signing_passphrase_env is not None:
        passphrase = os.environ.get(g.signing_passphrase_env)
        if not passphrase:
            raise UsageError(f"gcs.signing_passphrase_env: environment variable "
                             f"{g.signing_passphrase_env} is not set or empty")
        return passphrase
    return None


def _link_emulator_flags(args: argparse.Namespace) -> tuple[str, ...] | None:
    """``--link-emulator FLAGS`` checked by the emulator's own parser (one line on an error)."""
    if args.link_emulator is None:
        return None
    if not args.spawn:
        raise UsageError("--link-emulator needs --spawn (else put 'python -m gcs.shell.linkem' before the vehicles)")
    import shlex

    from gcs.shell.linkem import build_parser as linkem_parser
    from gcs.shell.linkem import impairments

    try:
        flags = tuple(shlex.split(args.link_emulator))
    except ValueError as exc:
        raise UsageError(f"--link-emulator: {exc}") from None
    if any(f.split("=", 1)[0] in ("--listen", "--to") for f in flags):
        raise UsageError("--link-emulator: --listen and --to are the gcs's to choose")
    parser = linkem_parser()

    def fail(message: str) -> NoReturn:
        raise UsageError(f"--link-emulator: {message}")

    parser.error = fail  # type: ignore[method-assign]  # one line, no usage dump
    try:
        impairments(parser.parse_args(list(flags)))
    except ValueError as exc:
        raise UsageError(f"--link-emulator: {exc}") from None
    return flags


def parse_options(argv: Sequence[str]) -> tuple[GcsConfig, RunOptions, bool]:
    """The command line and the config, checked: (config, run options, with the TUI?).

    Raises ``UsageError``/``ConfigError`` (exit status 2); runs nothing, opens nothing for
    writing (the README's examples are checked through this)."""
    from gcs.shell.station import RunOptions

    args = build_parser().parse_args(list(argv))
    configure_logging(level_of(args))
    tui = _wants_tui(args)
    cfg = load_config(args.config)
    for warning in route_warnings(cfg.trajectory, cfg.fleet):  # a planner file's items that are not flown
        print(f"gcs: warning: {warning}", file=sys.stderr)
    speedup = cfg.gcs.speedup if args.speedup is None else args.speedup
    if not speedup > 0 or speedup > 1000:
        raise UsageError(f"--speedup must be in (0, 1000], got {speedup:g}")
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration must be > 0, got {args.duration:g}")
    listen = args.listen or cfg.link.listen
    passphrase = signing_passphrase(args, cfg)
    try:
        parse_endpoint(listen, allowed=("udpin",))
        for e in args.endpoint:
            parse_endpoint(e, allowed=ENDPOINT_KINDS)
        for o in args.out:
            parse_endpoint(o, allowed=("udp", "udpout"))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    bus = None
    if tui or args.bus or args.bus_listen or args.bus_connect:
        try:
            base_dir = None if args.config is None else Path(args.config).parent
            bus = BusConfig(fleet=args.fleet, listen=tuple(args.bus_listen or [DEFAULT_ENDPOINT]),
                            connect=tuple(args.bus_connect), auth=bus_auth.from_arguments(args, cfg.bus, base_dir))
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    opts = RunOptions(
        speedup=speedup,
        log_dir=args.log_dir or Path(cfg.gcs.log_dir),
        per_run_dir=args.log_dir is None,
        listen=listen,
        endpoints=tuple(cfg.link.endpoints) + tuple(args.endpoint),
        out=tuple(cfg.link.out) + tuple(args.out),
        out_commands=args.out_commands or cfg.link.out_commands,
        spawn=args.spawn,
        link_emulator=_link_emulator_flags(args),
        duration_s=args.duration,
        bus=bus,
        operator=tui,
        signing_key=None if passphrase is None else key_from_passphrase(passphrase),
        signing_passphrase=passphrase,
        log_level=level_of(args),
    )
    return cfg, opts, tui


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["tui"]:
        from gcs.tui.__main__ import tui_main

        return tui_main(argv[1:])
    if argv[:1] == ["router"]:
        from gcs.bus.router import router_main

        return router_main(argv[1:])
    if argv[:1] == ["rebuild"]:
        from gcs.shell.rebuild import rebuild_main

        return rebuild_main(argv[1:])
    from formation.mission.text import result_text
    from gcs.shell.station import StartupError, run
    from gcs.shell.with_app import run_with_tui

    debug = "--debug" in argv
    try:
        cfg, opts, tui = parse_options(argv)
    except (UsageError, ConfigError) as exc:  # the user's input: one line, even with --debug
        print(f"gcs: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    logger.debug("run options: %s", opts)
    try:
        # With the TUI the terminal is the TUI's: progress and log records go to gcs.log in the run
        # directory (claimed once the station has started) and the bus's events.
        result = run_with_tui(cfg, opts) if tui else run(cfg, opts, printer=lambda s: print(s, flush=True))
    except StartupError as exc:  # cannot run (port in use, unresolvable host, log dir in use): nothing written
        _fatal(f"gcs: error: {exc}", debug)
        return EXIT_USAGE
    except OSError as exc:
        _fatal(f"gcs: error: {exc}", debug)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except Exception as exc:  # zenoh refused the bus config, etc.
        _fatal(f"gcs: error: {type(exc).__name__}: {exc}", debug)
        return EXIT_FAILED
    if result.ok:
        print(f"[gcs] OK: {result_text(result)}", flush=True)
        return EXIT_OK
    print(f"gcs: {'interrupted' if result.interrupted else 'mission failed'}: {result_text(result)}", file=sys.stderr)
    return EXIT_INTERRUPTED if result.interrupted else EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
