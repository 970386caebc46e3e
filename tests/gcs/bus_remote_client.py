"""Run as a separate process by test_gcs_bus.py: a remote observer over zenoh TCP.

usage: python bus_remote_client.py ENDPOINT FLEET N_VEHICLES
Waits until it sees N vehicles and the gcs token, sends ``land`` to vehicle 2, prints one JSON
line with what it saw and the reply, and exits (closing its session).
"""

from __future__ import annotations

import json
import sys

from gcs.bus.node import BusClient, BusConfig
from gcs.bus.schema import CommandRequest


def main() -> int:
    endpoint, fleet, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    with BusClient(BusConfig.client(endpoint, fleet=fleet), source="remote-test") as client:
        seen = client.wait_until(lambda s: len(s.vehicles) >= n and s.gcs_alive, timeout_s=10.0)
        snap = client.snapshot()
        reply = client.command(CommandRequest("land", sysid=2), timeout_s=5.0)
        print(json.dumps({
            "seen": seen,
            "sysids": sorted(snap.vehicles),
            "modes": {str(k): v.mode for k, v in snap.vehicles.items()},
            "alive": sorted(snap.alive_vehicles),
            "reply": reply.to_dict(),
        }), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
