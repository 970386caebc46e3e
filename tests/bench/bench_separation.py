"""Separation: how close the vehicles come under slot assignment, and what measuring it costs.

    python -m tests.bench.bench_separation [--vehicles 7] [--duration-s 20]
    python -m tests.bench.bench_separation --tlog logs/line100/RUN/flight.tlog [--radius 2]

- configs/line7.toml (its first ``--vehicles``) with every follower's home on the mirror side of
  the leader from its slot, flown offline (true states) with ``assign_slots = "optimal"`` and with
  ``"fixed"`` (safety filter and separation guard off, so the crossing is flown and measured):
  the run's minimum pairwise 3-D separation, the closest pair, the pairs inside 2 m and their time;
- the station's per-tick measure (``formation.separation.SeparationMonitor.update``) at 10 and
  100 airborne vehicles: CPU µs per control tick;
- ``--tlog``: the figures of a recorded run from its tlog alone (``gcs.shell.tlog_separation``).
"""

from __future__ import annotations

import argparse
import math
import os
import random
import time
import tomllib
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
RADIUS_M = 2.0


def mirrored(n: int, assign_slots: str) -> Any:
    """configs/line7.toml cut to ``n`` vehicles, homes mirrored about the leader (see the module)."""
    from formation.scenario import scenario_from_mapping

    data = tomllib.loads((REPO / "configs" / "line7.toml").read_text())
    data["fleet"]["vehicles"] = data["fleet"]["vehicles"][:n]
    for v in data["fleet"]["vehicles"]:
        v["home_ne_m"] = [v["home_ne_m"][0], -v["home_ne_m"][1]]
    extra: dict[str, Any] = {"assign_slots": assign_slots}
    if assign_slots == "fixed":
        extra.update(safety_filter=False, min_separation_m=0.0)  # fly the crossing, to measure it
    data["formation"].update(extra)
    return scenario_from_mapping(data, f"<line7 cut to {n}, homes mirrored, {assign_slots}>")


def offline(n: int, assign_slots: str, duration_s: float) -> dict[str, float]:
    from formation.offline import simulate
    from formation.separation import separation_of

    r = simulate(mirrored(n, assign_slots), duration_s=duration_s, land=False)
    sep = separation_of(r.vehicles[1].t_s, {s: (v.n_m, v.e_m, v.d_m) for s, v in r.vehicles.items()}, RADIUS_M)
    c = sep.closest
    return {"min_m": sep.min_m, "a": c.a if c else math.nan, "b": c.b if c else math.nan,
            "pairs_inside": float(len(sep.inside)), "inside_s": sum(p.inside_s for p in sep.inside)}


def monitor_cost_us(n: int, ticks: int = 2000) -> float:
    """CPU µs per SeparationMonitor.update with ``n`` vehicles 5 m apart, jittering."""
    from formation.separation import SeparationMonitor

    rng = random.Random(0)
    mon = SeparationMonitor(RADIUS_M)
    ids = list(range(1, n + 1))
    base = [(0.0, 5.0 * k, -6.0) for k in range(n)]
    snaps = [[(x + rng.uniform(-2, 2), y + rng.uniform(-2, 2), z) for x, y, z in base] for _ in range(50)]
    t0 = time.thread_time()
    for k in range(ticks):
        mon.update(k * 0.05, ids, snaps[k % 50])
    return (time.thread_time() - t0) / ticks * 1e6


def measure(n: int = 7, duration_s: float = 20.0) -> dict[str, float]:
    out: dict[str, float] = {}
    for how in ("optimal", "fixed"):
        for k, v in offline(n, how, duration_s).items():
            out[f"{how}:{k}"] = v
    for size in (10, 100):
        out[f"monitor_{size}_us"] = monitor_cost_us(size)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=7, help="mirrored line: vehicles (2..7)")
    ap.add_argument("--duration-s", type=float, default=20.0, help="mirrored line: formation flight, sim s")
    ap.add_argument("--tlog", type=Path, help="instead: a recorded run's figures from its tlog")
    ap.add_argument("--radius", type=float, default=RADIUS_M, help="--tlog: the radius to count time inside (m)")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f}", flush=True)
    if args.tlog is not None:
        from gcs.shell.tlog_separation import separation_from_tlog

        t0 = time.process_time()
        rep = separation_from_tlog(args.tlog, args.radius)
        c = rep.closest
        print(f"{args.tlog}: min separation {rep.min_m:.2f} m"
              + (f" (vehicles {c.a} and {c.b})" if c else "") + f", {len(rep.inside)} pairs inside {args.radius:g} m"
              + "".join(f"\n  {p.a}-{p.b}: {p.inside_s:.1f} s inside, min {p.min_m:.2f} m" for p in rep.inside[:10])
              + f"\n(read in {time.process_time() - t0:.1f} s CPU)")
        return 0
    r = measure(args.vehicles, args.duration_s)
    for how in ("optimal", "fixed"):
        print(f"mirrored line of {args.vehicles}, {how:7s}: min separation {r[f'{how}:min_m']:.2f} m "
              f"(vehicles {r[f'{how}:a']:.0f} and {r[f'{how}:b']:.0f}), {r[f'{how}:pairs_inside']:.0f} pairs inside "
              f"{RADIUS_M:g} m for {r[f'{how}:inside_s']:.1f} s in all")
    print(f"separation monitor: {r['monitor_10_us']:.0f} µs CPU per tick at 10 vehicles, "
          f"{r['monitor_100_us']:.0f} µs at 100")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
