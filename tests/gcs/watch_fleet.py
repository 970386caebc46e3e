"""Watch a skein fleet with plain zenoh (the README's snippet; tested by test_gcs_tui_e2e.py).

usage: python watch_fleet.py [ENDPOINT] [SECONDS]
"""

import json
import sys
import time

import zenoh

endpoint = sys.argv[1] if len(sys.argv) > 1 else "tcp/127.0.0.1:7447"
seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0

conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))


def show(sample: zenoh.Sample) -> None:
    s = json.loads(sample.payload.to_string())
    print(f"{sample.key_expr}  {s['mode']:<7} armed={s['armed']!s:<5} alt={-(s['d_m'] or 0):5.1f} m", flush=True)


with zenoh.open(conf) as session:  # closing the session on exit: the process never hangs
    session.declare_subscriber("skein/*/vehicle/*/state", show)
    time.sleep(seconds)
