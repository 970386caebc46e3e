"""Run as a separate process by test_gcs_bus_auth.py: one bus peer with (or without) credentials.

usage: python bus_auth_client.py ENDPOINT FLEET WAIT_S [--mode client] [--bus-credentials FILE] [--bus-tls-ca FILE ...]
Watches for up to WAIT_S seconds (until it has seen a vehicle and the gcs token), then sends
``land`` to vehicle 1 and prints one JSON line: what it saw and the reply. A session that zenoh
refuses to open is reported as ``open_error`` (exit 0: the test decides).
"""

from __future__ import annotations

import argparse
import json
import sys

from gcs.bus import auth as bus_auth
from gcs.bus.node import BusClient, BusConfig
from gcs.bus.schema import CommandRequest


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("endpoint")
    p.add_argument("fleet")
    p.add_argument("wait_s", type=float)
    p.add_argument("--mode", default="peer", help="zenoh mode (client: through a router)")
    bus_auth.add_arguments(p, station=False)
    args = p.parse_args()
    config = BusConfig.client(args.endpoint, fleet=args.fleet, mode=args.mode, auth=bus_auth.from_arguments(args))
    try:
        client = BusClient(config, source="auth-test").open()
    except Exception as exc:
        print(json.dumps({"open_error": str(exc)}), flush=True)
        return 0
    with client:
        seen = client.wait_until(lambda s: bool(s.vehicles) and s.gcs_alive, timeout_s=args.wait_s)
        snap = client.snapshot()
        reply = client.command(CommandRequest("land", sysid=1), timeout_s=3.0)
        print(json.dumps({"seen": seen, "sysids": sorted(snap.vehicles), "gcs_alive": snap.gcs_alive,
                          "reply": reply.to_dict()}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
