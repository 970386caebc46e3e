"""``gcs router``: a zenoh router for a fleet bus that spans several hosts.

The ground station's bus is a zenoh peer listening on loopback. When observers (TUIs, recorders)
run on other machines, run a router on a host that all of them can reach and point the ground
station and every observer at it::

    gcs router --listen tcp/0.0.0.0:7447                       # on the router host
    gcs --headless --bus --bus-connect tcp/ROUTER:7447 ...     # the ground station
    gcs tui --connect tcp/ROUTER:7447                          # an observer anywhere

This is zenoh's own router (a session in ``router`` mode: the same engine as ``zenohd``, which
is not on the package index), not a relay of ours: it routes every key expression, with
multicast scouting off as everywhere in skein. It runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from gcs.bus.node import BusConfig


def router_config(listen: Sequence[str], connect: Sequence[str] = ()) -> BusConfig:
    return BusConfig(mode="router", listen=tuple(listen), connect=tuple(connect))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gcs router", description=(
        "A zenoh router for a fleet bus across hosts: the ground station (--bus-connect) and the "
        "observers (gcs tui --connect) connect to it."))
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="zenoh endpoint to listen on (repeatable; default tcp/0.0.0.0:7447)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="another router to join (repeatable)")
    return p


def router_main(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(list(argv))
    try:
        cfg = router_config(args.listen or ["tcp/0.0.0.0:7447"], args.connect)
    except ValueError as exc:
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
        session.close()
    return 0


__all__ = ["build_parser", "router_config", "router_main"]
