"""Run as a separate process by test_gcs_hosts_e2e.py: an observer on another host.

usage: python watch_airborne.py ENDPOINT N TIMEOUT_S [--mode client] [--bus-credentials FILE ...]
Waits until N vehicles are armed and above 2 m, then asks the fleet to hold (an observer's
command must be refused) and prints one JSON line: the airborne sysids, the reply.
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
    p.add_argument("n", type=int)
    p.add_argument("timeout_s", type=float)
    p.add_argument("--mode", default="client")
    bus_auth.add_arguments(p, station=False)
    args = p.parse_args()
    config = BusConfig.client(args.endpoint, mode=args.mode, auth=bus_auth.from_arguments(args))

    def airborne(snap) -> list[int]:  # type: ignore[no-untyped-def]
        return sorted(s for s, v in snap.vehicles.items() if v.armed and -v.d_m > 2.0)

    with BusClient(config, source="hosts-test") as client:
        ok = client.wait_until(lambda s: len(airborne(s)) >= args.n, timeout_s=args.timeout_s, poll_s=0.05)
        reply = client.command(CommandRequest("hold"), timeout_s=3.0)
        print(json.dumps({"ok": ok, "airborne": airborne(client.snapshot()), "reply": reply.to_dict()}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
