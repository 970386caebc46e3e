"""Run as a separate process by test_gcs_tui_e2e.py: a remote observer/commander over zenoh TCP.

usage: python bus_remote_commander.py ENDPOINT FLEET N_VEHICLES MIN_ALT_M VERB
Waits (bounded) until it sees N vehicles above MIN_ALT_M and the gcs token, sends VERB fleet-wide,
prints one JSON line with what it saw and the reply, and exits (closing its session).
"""

from __future__ import annotations

import json
import sys

from gcs.bus.node import BusClient, BusConfig
from gcs.bus.schema import CommandRequest


def main() -> int:
    endpoint, fleet, n, min_alt, verb = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
    with BusClient(BusConfig.client(endpoint, fleet=fleet), source="remote-test") as client:
        seen = client.wait_until(lambda s: s.gcs_alive and len(s.vehicles) >= n
                                 and all(v.alt_m > min_alt for v in s.vehicles.values()), timeout_s=30.0)
        snap = client.snapshot()
        reply = client.command(CommandRequest(verb), timeout_s=10.0) if seen else None
        print(json.dumps({
            "seen": seen,
            "sysids": sorted(snap.vehicles),
            "alts": {str(k): v.alt_m for k, v in snap.vehicles.items()},
            "phase": snap.formation.phase if snap.formation else None,
            "alive": sorted(snap.alive_vehicles),
            "reply": reply.to_dict() if reply else None,
        }), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
