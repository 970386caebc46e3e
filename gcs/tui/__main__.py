"""``gcs tui --connect tcp/HOST:PORT``: the TUI alone, against a ground station elsewhere.

``tui_main(argv)`` is the entry point (``python -m gcs.tui`` runs it too). The BusClient is
opened before the app runs and closed in ``finally``, so the process always exits.
"""

from __future__ import annotations

import argparse
import socket
import sys
from collections.abc import Sequence

from gcs.bus.node import DEFAULT_ENDPOINT, BusClient, BusConfig
from gcs.bus.schema import DEFAULT_FLEET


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
    return p


def tui_main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
        GroundStationApp(client, ui_hz=args.ui_hz, takeoff_alt_m=args.takeoff_alt_m).run()
    except Exception as exc:  # zenoh refused the config, etc.
        print(f"gcs tui: {exc}", file=sys.stderr)
        return 1
    finally:
        client.close()
    return 0


if __name__ == "__main__":
    sys.exit(tui_main())
