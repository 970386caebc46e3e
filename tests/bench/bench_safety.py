"""The safety filter's cost and what it buys.

    python -m tests.bench.bench_safety                 # 10 and 100 vehicles, and the crossing
    python -m tests.bench.bench_safety --sizes 10 --ticks 100 --no-crossing

- cost: ``formation.safety.filter_velocities`` per control tick (wall median and p99, mean CPU;
  one ``SolverCache`` per flight, as the mission keeps it), for N vehicles line abreast 5 m
  apart (a) flying the formation (nobody closing: the passthrough), (b) reversing the line
  through itself (each flies to the mirror of its place: the worst crossing), (c) forming up to
  that line from homes 2 m apart (every neighbour pair starts at the radius: configs/line100.toml
  with its homes closer; ``-late``: a setpoint in five a tick late), flown as double
  integrators (velocity follows the filtered setpoint at 2.5 m/s² at most) at 20 Hz; with the
  ticks that solved a QP and that braked somebody, and the smallest pairwise distance flown;
- the crossing scenario offline (configs/crossing12.toml, the simulated vehicles): the smallest
  3-D distance between two vehicles' true positions with the filter, and without it and without
  the separation guard (what the fleet would have flown into), and the form-up time.

Per-tick figures are wall time (time.perf_counter: time.process_time is a system call costing
~ms on a loaded virtual machine, too dear to bracket one tick); the mean is CPU time over all
ticks. Other load moves both; the load average is printed. Nothing here asserts a timing.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from formation.safety import FleetState, SafetyParams, SolverCache, filter_velocities

REPO = Path(__file__).resolve().parents[2]
A_M_S2, V_M_S, DT_S = 2.5, 3.0, 0.05


def _line(n: int, spacing_m: float = 5.0) -> np.ndarray:
    e = (np.arange(n) - (n - 1) / 2.0) * spacing_m
    return np.stack([np.zeros(n), e, np.full(n, -6.0)], axis=1)


CASES = {
    "passthrough": "formation flight (passthrough)",
    "reversing": "line reversing through itself",
    "formup2m": "form-up from homes 2 m apart",
    "formup2m-late": "the same, setpoints late",
}


def _case(case: str, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Start poses, start velocities, goals (NED m, m/s) and the speed the law asks for (m/s). ``formup2m``:
    configs/line100.toml's geometry with every home 2 m from the next (every neighbour pair at
    the 2 m radius), each vehicle flying from its take-off altitude (6 m, give or take 4 cm:
    take-offs never end level) to its slot 5 m from the next, at the slots' altitude.
    ``formup2m-late``: the same, each setpoint reaching its vehicle a tick late one time in five
    (a loaded link or station: neighbours that set off together drift into each other)."""
    if case == "passthrough":
        p = _line(n)
        return p, np.tile([1.0, 0.0, 0.0], (n, 1)), p + np.array([1000.0, 0.0, 0.0]), 1.0
    if case == "reversing":
        p = _line(n)
        return p, np.zeros_like(p), p * np.array([1.0, -1.0, 1.0]), V_M_S * 0.99
    rng = np.random.default_rng(19)
    p = _line(n, 2.0)
    p[:, 2] += rng.uniform(-0.04, 0.04, n)
    return p, np.zeros_like(p), _line(n, 5.0), V_M_S * 0.99


def filter_cost(n: int, ticks: int, *, case: str) -> dict[str, float]:
    """Per-tick cost of the filter (ms: wall p50 and p99, CPU mean), the ticks that solved a QP
    and that braked somebody, the closest pair flown (m), the farthest any vehicle ends from its
    goal (m). The flight is flown first, its filter inputs kept; the cost is then measured on
    those inputs alone (the flight's own arithmetic outside the clock)."""
    params = SafetyParams()
    p, v, goals, speed = _case(case, n)
    states, solved, braked, closest = [], 0, 0, math.inf
    late = np.random.default_rng(20) if case.endswith("-late") else None
    flown = v.copy()  # the setpoints the vehicles follow (NED m/s)
    cache = SolverCache()  # one per flight, as the mission keeps it
    for _ in range(ticks):
        to_goal = goals - p
        dist = np.linalg.norm(to_goal, axis=1, keepdims=True)
        desired = to_goal / np.maximum(dist, 1e-9) * np.minimum(speed, dist)
        state = FleetState(p, v, desired, np.ones(n, bool), np.full(n, V_M_S), np.full(n, 1.0), np.full(n, A_M_S2))
        states.append(state)
        out = filter_velocities(state, params, cache=cache)
        solved += out.solved
        braked += bool(out.braked.any())
        on_time = np.ones(n, bool) if late is None else late.uniform(size=n) >= 0.2
        flown = np.where(on_time[:, None], out.velocity_m_s, flown)
        dv = flown - v
        norm = np.linalg.norm(dv, axis=1, keepdims=True)
        v = v + dv * np.minimum(1.0, A_M_S2 * DT_S / np.maximum(norm, 1e-12))
        p = p + v * DT_S
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2) + np.eye(n) * 1e9
        closest = min(closest, float(d.min()))
    walls = []
    cache = SolverCache()
    cpu0 = time.process_time()
    for state in states:
        t0 = time.perf_counter()
        filter_velocities(state, params, cache=cache)
        walls.append(time.perf_counter() - t0)
    cpu_ms = (time.process_time() - cpu0) / ticks * 1e3
    ms = np.array(walls) * 1e3
    missed = float(np.linalg.norm(goals - p, axis=1).max()) if case != "passthrough" else 0.0
    return {"p50_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)), "cpu_ms": cpu_ms,
            "solved": solved, "braked": braked, "ticks": ticks, "closest_m": closest, "missed_m": missed}


def crossing_separation() -> dict[str, float]:
    """configs/crossing12.toml offline: closest pair (m) with the filter, and with neither the
    filter nor the guard; form-up time with the filter (s)."""
    from formation.offline import simulate
    from formation.scenario import load_scenario
    from tests.formation.test_safety_crossing import min_separation_m

    sc = load_scenario(REPO / "configs" / "crossing12.toml")
    with_filter = simulate(sc)
    off = replace(sc, formation=replace(sc.formation, safety_filter=False, min_separation_m=0.0))
    without = simulate(off)
    assert with_filter.fly_start_s is not None
    form_up_s = with_filter.fly_start_s - with_filter.formation_start_s
    return {"with_m": min_separation_m(with_filter), "without_m": min_separation_m(without),
            "radius_m": sc.formation.safety_radius_m, "form_up_s": form_up_s,
            "interventions": float(sum(with_filter.mission.safety.interventions.values()))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[10, 100])
    ap.add_argument("--ticks", type=int, default=600, help="control ticks per case (20 Hz)")
    ap.add_argument("--cases", nargs="*", choices=list(CASES), default=list(CASES))
    ap.add_argument("--no-crossing", action="store_true", help="skip the offline crossing scenario")
    args = ap.parse_args(argv)
    print(f"safety filter on {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    for n in args.sizes:
        for case in args.cases:
            r = filter_cost(n, args.ticks, case=case)
            print(f"N={n:4d} {CASES[case]:31s} filter per tick: wall p50 {r['p50_ms']:.3f} ms  "
                  f"p99 {r['p99_ms']:.3f} ms  "
                  f"CPU mean {r['cpu_ms']:.3f} ms  QP on {r['solved']}/{r['ticks']} ticks, braking on {r['braked']}  "
                  f"closest {r['closest_m']:.2f} m  farthest from goal at the end {r['missed_m']:.2f} m")
    if not args.no_crossing:
        c = crossing_separation()
        print(f"crossing12 offline: closest pair {c['with_m']:.2f} m with the filter (radius {c['radius_m']:g} m, "
              f"form-up {c['form_up_s']:.1f} s, {c['interventions']:.0f} interventions), "
              f"{c['without_m']:.2f} m without filter or guard")
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
