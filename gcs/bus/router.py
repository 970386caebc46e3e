"""``gcs router``: a zenoh router for a fleet bus that spans several hosts.

The ground station's bus is a zenoh peer listening on loopback. When observers (TUIs, recorders)
run on other machines, run a router on a host that all of them can reach and point the ground
station and every observer at it::

    gcs router --listen tcp/0.0.0.0:7447                       # on the router host
    gcs --headless --bus --bus-connect tcp/ROUTER:7447 ...     # the ground station
    gcs tui --connect tcp/ROUTER:7447                          # an observer anywhere

This is zenoh's own router (a session in ``router`` mode: the same engine as ``zenohd``, which
is not on the package index), not a relay of ours, with multicast scouting off as everywhere in
skein. It runs until SIGINT/SIGTERM.

Listening beyond loopback, the router is the bus's gate and must authenticate (as the station
must, ``gcs.bus.auth``): ``--bus-users FILE`` or mutual TLS, and roles by user name or CN —
``--bus-station NAME`` for the ground station(s) (they publish the fleet and serve commands;
they log in with ``--bus-credentials`` or their certificate), ``--bus-commander`` and
``--bus-observer`` as on the station. zenoh's access control in the router enforces them, so a
read-only observer behind the router still cannot command, and a stranger sees nothing.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

from gcs.bus import auth as bus_auth
from gcs.bus.node import BusConfig
from gcs.bus.schema import DEFAULT_FLEET


def router_config(listen: Sequence[str], connect: Sequence[str] = (), *, fleet: str = DEFAULT_FLEET,
                  auth: bus_auth.BusAuth | None = None) -> BusConfig:
    """The router's zenoh config; a listener beyond loopback without authentication is refused
    (``BusAuthError``, one line)."""
    return BusConfig(mode="router", fleet=fleet, listen=tuple(listen), connect=tuple(connect),
                     auth=auth or bus_auth.BusAuth())


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gcs router", description=(
        "A zenoh router for a fleet bus across hosts: the ground station (--bus-connect) and the "
        "observers (gcs tui --connect) connect to it."))
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="zenoh endpoint to listen on (repeatable; default tcp/0.0.0.0:7447)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="another router to join (repeatable)")
    p.add_argument("--fleet", default=DEFAULT_FLEET, help="the fleet whose keys the access control names")
    bus_auth.add_arguments(p, station=True)
    p.add_argument("--bus-station", action="append", metavar="NAME",
                   help="a user name or certificate CN of a ground station (publishes the fleet, serves "
                        "commands), repeatable")
    return p


def auth_from_arguments(args: argparse.Namespace) -> bus_auth.BusAuth:
    from dataclasses import replace

    return replace(bus_auth.from_arguments(args), stations=tuple(args.bus_station or ()))


def router_main(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(list(argv))
    try:
        cfg = router_config(args.listen or ["tcp/0.0.0.0:7447"], args.connect, fleet=args.fleet,
                            auth=auth_from_arguments(args))
    except ValueError as exc:  # BusAuthError included
        print(f"gcs router: error: {exc}", file=sys.stderr)
        return 2
    import zenoh

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = zenoh.open(cfg.to_zenoh())
    except Exception as exc:  # zenoh's errors: a port in use, an address not on this host
        reason = str(exc).split(" at /")[0]  # zenoh appends Rust source paths
        print(f"gcs router: error: cannot start on {', '.join(cfg.listen)}: {reason}", file=sys.stderr)
        return 2
    try:
        print(f"gcs router: routing on {', '.join(cfg.listen)} (zid {session.zid()})", flush=True)
        stop.wait()
    finally:
        untyped: Any = session  # zenoh's stub leaves close() unannotated
        untyped.close()
    return 0


__all__ = ["auth_from_arguments", "build_parser", "router_config", "router_main"]
