"""``gcs tui --connect tcp/HOST:PORT``: the TUI alone, against a ground station elsewhere.

``tui_main(argv)`` is the entry point (``python -m gcs.tui`` runs it too). The BusClient is
opened before the app runs and closed in ``finally``, so the process always exits.

No ground station: the TUI shows "no ground station answers at ENDPOINT — retrying" and zenoh
keeps retrying. Run non-interactively (stdout not a terminal) it waits ``--timeout-s`` (default
``NONINTERACTIVE_TIMEOUT_S``) for the station before starting, and without one exits with one
line on stderr and status 1; in a terminal ``--timeout-s`` makes the TUI give up the same way.

Quitting (``q``) with vehicles airborne asks first. "land and quit": the fleet-wide ``land`` is
sent over the bus and its reply awaited before exiting (status 1 if refused); "quit and leave
them flying" and an ordinary quit send nothing: quitting never commands the fleet otherwise.

Exit status: 0 quit, 1 an error (no ground station, land refused, zenoh failure), 2 bad usage.

Logging: ``--log-level`` (default WARNING) and ``--debug`` as for ``gcs``. The terminal belongs
to Textual while the app runs, so records go to ``--log-file`` if given; otherwise they are held
(the newest ``HELD_RECORDS``) and written to stderr once the terminal is restored. Level
parsing, format and the quiet libraries are ``gcs.logs``'s, shared with the station.
"""

from __future__ import annotations

import argparse
import logging
import socket
import sys
import time
import traceback
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

from gcs.bus import auth as bus_auth
from gcs.bus.node import DEFAULT_ENDPOINT, BusClient, BusConfig
from gcs.bus.schema import DEFAULT_FLEET, CommandReply, CommandRequest
from gcs.logs import FORMAT, QUIET_LIBRARIES, parse_level
from gcs.tui.watch import QUIT_LAND, QUIT_LEAVE

logger = logging.getLogger(__name__)

HELD_RECORDS = 1000
NONINTERACTIVE_TIMEOUT_S = 10.0  # stdout not a terminal: how long to wait for a ground station
LAND_REPLY_TIMEOUT_S = 15.0  # "land and quit": how long to wait for the station's reply


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="gcs tui",
        description="Terminal UI for a skein ground station reachable over zenoh (only the bus, no MAVLink).",
    )
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help=f"zenoh endpoint of the ground station or a router (repeatable; default {DEFAULT_ENDPOINT})")
    p.add_argument("--fleet", default=DEFAULT_FLEET,
                   help="fleet name, the <fleet> in skein/<fleet>/... (default %(default)s)")
    p.add_argument("--mode", choices=("peer", "client"), default="peer",
                   help="zenoh mode of this TUI (client: through a router) (default %(default)s)")
    p.add_argument("--ui-hz", type=float, default=10.0, help="screen refresh rate, at most 10 (default %(default)s)")
    p.add_argument("--takeoff-alt-m", type=float, default=10.0,
                   help="altitude for the takeoff key (default %(default)s)")
    p.add_argument("--lease-ms", type=int, default=None, help="zenoh transport lease in ms (default zenoh's 10000)")
    p.add_argument("--timeout-s", type=float, default=None, metavar="S",
                   help="give up with an error (exit status 1) when no ground station answers within S seconds "
                        f"(default: retry for ever in a terminal, {NONINTERACTIVE_TIMEOUT_S:g} s when stdout is not "
                        "a terminal)")
    bus_auth.add_arguments(p, station=False)
    g = p.add_argument_group("logging")
    g.add_argument("--log-level", type=parse_level, default=logging.WARNING, metavar="LEVEL",
                   help="log records of this level and above: DEBUG, INFO, WARNING, ERROR or CRITICAL (default "
                        "WARNING); while the TUI runs they go to --log-file, or to stderr after it has exited")
    g.add_argument("--debug", action="store_true",
                   help="--log-level DEBUG, and a fatal error prints its full traceback instead of one line")
    g.add_argument("--log-file", type=Path, metavar="FILE", help="append log records to FILE (default: stderr)")
    return p


class HeldRecords(logging.Handler):
    """Keeps the newest formatted records while the terminal is Textual's; ``write_out`` writes them to stderr."""

    def __init__(self, capacity: int = HELD_RECORDS) -> None:
        super().__init__()
        self.lines: deque[str] = deque(maxlen=capacity)
        self.seen = 0

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.lines.append(self.format(record))
            self.seen += 1
        except Exception:
            self.handleError(record)

    def write_out(self) -> None:
        if self.seen > len(self.lines):
            print(f"gcs tui: ({self.seen - len(self.lines)} earlier log records not kept)", file=sys.stderr)
        for line in self.lines:
            print(line, file=sys.stderr)
        self.lines.clear()


def _configure_logging(level: int, log_file: Path | None) -> tuple[logging.Handler, HeldRecords | None]:
    """One handler on the root logger (replacing one of an earlier call): the file, or a holder."""
    root = logging.getLogger()
    for old in [h for h in root.handlers if h.get_name() == "skein-gcs-tui"]:
        root.removeHandler(old)
        old.close()
    held = None
    handler: logging.Handler
    if log_file is not None:
        handler = logging.FileHandler(log_file, encoding="utf-8")
    else:
        handler = held = HeldRecords()
    handler.set_name("skein-gcs-tui")
    handler.setFormatter(logging.Formatter(FORMAT))
    handler.setLevel(level)
    root.addHandler(handler)
    root.setLevel(level)
    for name in QUIET_LIBRARIES:
        logging.getLogger(name).setLevel(max(level, logging.WARNING))
    return handler, held


class CommandClient(Protocol):
    def command(self, request: CommandRequest, timeout_s: float = ...) -> CommandReply: ...


def wait_for_station(client: BusClient, timeout_s: float, poll_s: float = 0.05) -> bool:
    """True once the ground station's liveliness token is seen, False after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        if client.snapshot().gcs_alive:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll_s)  # a blocking wait before any UI: nothing else runs here


def no_station_error(endpoint: str, fleet: str, timeout_s: float) -> str:
    return f"gcs tui: no ground station answers at {endpoint} (fleet '{fleet}') after {timeout_s:g} s"


def finish_quit(result: str | None, client: CommandClient, endpoint: str,
                timeout_s: float = LAND_REPLY_TIMEOUT_S) -> int:
    """After the app: "land" sends the fleet-wide land and waits for the reply; nothing else
    commands the fleet. Prints one line saying what happened; returns the exit status."""
    if result == QUIT_LAND:
        reply = client.command(CommandRequest("land"), timeout_s)
        if reply.ok:
            print(f"gcs tui: land → all: {reply.message or 'ok'}")
            return 0
        print(f"gcs tui: land → all failed: {reply.error or 'no reply'}", file=sys.stderr)
        return 1
    if result == QUIT_LEAVE:
        print(f"gcs tui: quit; the vehicles fly on under the ground station at {endpoint}")
    return 0


def tui_main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.timeout_s is not None and not args.timeout_s > 0:
        print("gcs tui: --timeout-s must be > 0", file=sys.stderr)
        return 2
    try:
        handler, held = _configure_logging(logging.DEBUG if args.debug else args.log_level, args.log_file)
    except OSError as exc:
        print(f"gcs tui: --log-file: {exc}", file=sys.stderr)
        return 2
    from gcs.tui.app import QUIT_NO_STATION, GroundStationApp  # textual import only when we really start

    try:
        connect = tuple(args.connect or [DEFAULT_ENDPOINT])
        config = BusConfig(fleet=args.fleet, mode=args.mode, listen=(), connect=connect, lease_ms=args.lease_ms,
                           auth=bus_auth.from_arguments(args))
    except ValueError as exc:
        print(f"gcs tui: {exc}", file=sys.stderr)
        return 2
    endpoint = ", ".join(connect)
    interactive = sys.stdout.isatty()
    client = BusClient(config, source=f"tui@{socket.gethostname()}")
    try:
        client.open()
        logger.debug("bus client open: %s", config)
        if not interactive:
            timeout_s = args.timeout_s if args.timeout_s is not None else NONINTERACTIVE_TIMEOUT_S
            if not wait_for_station(client, timeout_s):
                print(no_station_error(endpoint, args.fleet, timeout_s), file=sys.stderr)
                return 1
        app = GroundStationApp(client, ui_hz=args.ui_hz, takeoff_alt_m=args.takeoff_alt_m, endpoint=endpoint,
                               remote=True, station_timeout_s=args.timeout_s)
        result = app.run()
        if result == QUIT_NO_STATION:
            assert args.timeout_s is not None
            print(no_station_error(endpoint, args.fleet, args.timeout_s), file=sys.stderr)
            return 1
        return finish_quit(result, client, endpoint)
    except Exception as exc:  # zenoh refused the config, etc.
        if held is not None:
            held.write_out()
        if args.debug:
            traceback.print_exc(file=sys.stderr)
        else:
            print(f"gcs tui: {exc}", file=sys.stderr)
        return 1
    finally:
        client.close()
        if held is not None:
            held.write_out()
        handler.flush()


if __name__ == "__main__":
    sys.exit(tui_main())
