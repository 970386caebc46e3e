"""``gcs tui --connect tcp/HOST:PORT``: the TUI alone, against a ground station elsewhere.

``tui_main(argv)`` is the entry point (``python -m gcs.tui`` runs it too). The BusClient is
opened before the app runs and closed in ``finally``, so the process always exits.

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
import traceback
from collections import deque
from collections.abc import Sequence
from pathlib import Path

from gcs.bus.node import DEFAULT_ENDPOINT, BusClient, BusConfig
from gcs.bus.schema import DEFAULT_FLEET
from gcs.logs import FORMAT, QUIET_LIBRARIES, parse_level

logger = logging.getLogger(__name__)

HELD_RECORDS = 1000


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


def tui_main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        handler, held = _configure_logging(logging.DEBUG if args.debug else args.log_level, args.log_file)
    except OSError as exc:
        print(f"gcs tui: --log-file: {exc}", file=sys.stderr)
        return 2
    from gcs.tui.app import GroundStationApp  # textual import only when we really start

    try:
        connect = tuple(args.connect or [DEFAULT_ENDPOINT])
        config = BusConfig(fleet=args.fleet, mode=args.mode, listen=(), connect=connect, lease_ms=args.lease_ms)
    except ValueError as exc:
        print(f"gcs tui: {exc}", file=sys.stderr)
        return 2
    client = BusClient(config, source=f"tui@{socket.gethostname()}")
    try:
        client.open()
        logger.debug("bus client open: %s", config)
        GroundStationApp(client, ui_hz=args.ui_hz, takeoff_alt_m=args.takeoff_alt_m).run()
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
    return 0


if __name__ == "__main__":
    sys.exit(tui_main())
