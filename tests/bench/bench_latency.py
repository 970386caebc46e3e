"""Delay margin of the formation law, offline: the paper scenario flown with the link's latency.

Each row flies configs/paper.toml (ideal vehicles, `start = "homes"` as the gcs spawns them) for
`--duration-s` of formation flight with the telemetry seen `up` ms late and the setpoints acting
`down` ms late (``[sim] telemetry_delay_s`` / ``command_delay_s``), with and without the latency
compensation (``[formation] latency_compensation``: each pose predicted by the round trip), and
prints the worst follower's RMS and max formation error after `--settle-s`. "Compensation" here
is both of the law's defences: the prediction and the slow-link gain schedule
(``[formation] slow_link_rtt_s`` / ``slow_link_boundary_phi``); off is neither. A limit cycle shows
as an RMS of tens of centimetres or more.

    .venv/bin/python -m tests.bench.bench_latency [--duration-s 60] [--settle-s 20]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from formation.offline import simulate
from formation.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper.toml"
DELAYS_MS = ((0, 0), (50, 50), (100, 100), (130, 130), (150, 150), (200, 200), (0, 200))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--settle-s", type=float, default=20.0)
    args = ap.parse_args()
    sc = load_scenario(PAPER).with_sim(start="homes")
    print(f"paper scenario, {args.duration_s:g} s of formation, errors after {args.settle_s:g} s (worst follower)")
    print(f"{'up ms':>6} {'down ms':>8} {'compensation':>13} {'RMS m':>8} {'max m':>8}")
    for up, down in DELAYS_MS:
        for comp in (False, True):
            s = sc.with_sim(telemetry_delay_s=up / 1000.0, command_delay_s=down / 1000.0)
            # off: no prediction and no slow-link gain schedule (the law as the paper tunes it)
            s = replace(s, formation=replace(s.formation, latency_compensation=comp,
                                             slow_link_rtt_s=s.formation.slow_link_rtt_s if comp else 0.0))
            m = simulate(s, duration_s=args.duration_s, land=False).metrics(settle_s=args.settle_s).values()
            rms = max(x.rms_m or 0.0 for x in m)
            worst = max(x.max_m or 0.0 for x in m)
            print(f"{up:>6} {down:>8} {'on' if comp else 'off':>13} {rms:>8.3f} {worst:>8.3f}")


if __name__ == "__main__":
    main()
