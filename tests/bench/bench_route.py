"""Routes (kind "waypoints"): what a route costs the control tick, and how well it is flown offline.

    python -m tests.bench.bench_route [--no-offline]

- the route's `sample(t)` (what the mission calls once per control tick for the leader's reference)
  in thread CPU time per call, over the whole of configs/route_square.toml's route, and the same for
  the paper's S-curve as the yardstick;
- configs/route_square.toml flown by the offline simulator on each planner fixture
  (configs/missions/square.plan and .waypoints): the followers' RMS / max after settling (true
  states), the leader's distance from the route (RMS, max) from the fly start on.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

from formation.scenario import load_scenario
from formation.trajectory import make_trajectory

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "configs" / "route_square.toml"
MISSIONS = ("square.plan", "square.waypoints")


def sample_cost_us(traj: object, duration_s: float, calls: int = 20000) -> float:
    """CPU µs per sample(t), t spread over the trajectory."""
    times = [duration_s * i / calls for i in range(calls)]
    t0 = time.thread_time()
    for t in times:
        traj.sample(t)  # type: ignore[attr-defined]
    return (time.thread_time() - t0) / calls * 1e6


def offline(mission: str) -> dict[str, float]:
    from formation.offline import simulate

    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "route.toml"
        path = REPO / "configs" / "missions" / mission
        cfg.write_text(CONFIG.read_text().replace('"missions/square.plan"', f'"{path}"'))
        sc = load_scenario(cfg)
    route = sc.trajectory.route
    r = simulate(sc)
    m = r.metrics()
    lead = r.vehicles[sc.fleet.leader.sysid]
    errs = [math.dist(route.sample(t - r.fly_start_s).pos_ned_m, (n, e, d))
            for t, n, e, d in zip(lead.t_s, lead.n_m, lead.e_m, lead.d_m, strict=True)
            if r.fly_start_s + 5.0 <= t <= r.end_s]
    return {"rms_m": max(x.rms_m for x in m.values()), "max_m": max(x.max_m for x in m.values()),
            "leader_rms_m": math.sqrt(sum(x * x for x in errs) / len(errs)), "leader_max_m": max(errs),
            "route_s": route.duration_s}


def measure(with_offline: bool = True) -> dict[str, float]:
    sc = load_scenario(CONFIG)
    route = make_trajectory(sc.trajectory)
    paper = make_trajectory(load_scenario(REPO / "configs" / "paper.toml").trajectory)
    out = {"route_sample_us": sample_cost_us(route, route.duration_s),
           "s_curve_sample_us": sample_cost_us(paper, 250.0)}
    if with_offline:
        for mission in MISSIONS:
            for k, v in offline(mission).items():
                out[f"{mission}:{k}"] = v
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-offline", action="store_true", help="only the sample cost")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    r = measure(not args.no_offline)
    print(f"sample(t): route {r['route_sample_us']:.1f} µs CPU, paper S-curve {r['s_curve_sample_us']:.1f} µs CPU")
    for mission in MISSIONS if not args.no_offline else ():
        print(f"{mission}: {r[mission + ':route_s']:.1f} s of route; followers RMS {r[mission + ':rms_m']:.3f} m, "
              f"max {r[mission + ':max_m']:.3f} m; leader off the route RMS {r[mission + ':leader_rms_m']:.3f} m, "
              f"max {r[mission + ':leader_max_m']:.3f} m")


if __name__ == "__main__":
    main()
