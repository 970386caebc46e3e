"""Benchmark: real-time factor of the offline simulator on the paper's scenario (one core).

    /work/.venv/bin/python -m tests.bench.bench_offline [--duration-s 250] [--config configs/paper.toml]

Prints the cost of one bare vehicle physics step (400 Hz, vehicle_sim), the loop's overhead
on top of it, and the real-time factor of the whole run (boot, preflight, take-off, formation
flight and landing: every simulated second over the wall time of ``simulate``). The physics
rate is not reduced: every vehicle runs its full 400 Hz dynamics + autopilot, so the ceiling
is 1 / (N · step cost). Also printed per CPU-second of the process (what one whole core would
give on a machine shared with other jobs). The vehicles' kernels are compiled by numba where it is
installed (vehicle_sim.kernels; SKEIN_JIT=0 forces pure Python). Targets (issue 11): paper (3
vehicles) >= 300x, line100 >= 10x.
"""

from __future__ import annotations

import argparse
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.offline import simulate
from formation.scenario import load_scenario
from vehicle_sim import kernels
from vehicle_sim.modes import Mode
from vehicle_sim.setpoint import decode_local_ned
from vehicle_sim.vehicle import Vehicle


def bare_step_us(k: kernels.Kernels, seconds: float = 5.0) -> float:
    """Mean CPU time per physics step of a vehicle flying a GUIDED velocity setpoint, advanced
    one control period (SIM_RATE_HZ / SCHED_LOOP_RATE steps) per call as the offline loop does,
    microseconds."""
    v = Vehicle(1, kernels=k)
    v.run(2.5)
    v.set_mode(Mode.GUIDED)
    v.arm()
    v.takeoff(5.0)
    v.run(8.0)
    v.guided_setpoint(decode_local_ned(mavlink2.MAV_FRAME_LOCAL_NED, 1479, (0.0, 0.0, 0.0), (2.0, 1.0, 0.0),
                                       (0.0, 0.0, 0.0), 0.0, 0.3, (0.0, 0.0, 0.0), 0.0))
    every = v.control_every
    n = round(seconds / v.dt_s / every)
    t = time.process_time()
    for _ in range(n):
        v.advance(every)
    return (time.process_time() - t) / (n * every) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--duration-s", type=float, default=None, help="formation flight time (default: scenario's)")
    args = ap.parse_args()
    sc = load_scenario(args.config).with_sim(start="common")
    n = len(sc.fleet.vehicles)
    t0 = time.perf_counter()
    k = kernels.select(True)   # what simulate uses (SKEIN_JIT=0: pure Python); loaded here, outside the timing
    print(f"kernels: {'compiled by numba' if k.compiled else 'pure Python'} (ready in "
          f"{time.perf_counter() - t0:.2f} s)")
    step_us = bare_step_us(k)
    print(f"vehicle step (400 Hz physics + 100 Hz autopilot, one control period per call): {step_us:.2f} us "
          f"-> ceiling {1e6 / (400.0 * n * step_us):.1f}x real time for {n} vehicles")
    wall, cpu = time.perf_counter(), time.process_time()
    r = simulate(sc, duration_s=args.duration_s)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    steps = round(r.sim_time_s * 400.0) * n
    target = 300.0 if n <= 3 else 10.0
    print(f"offline run: {r.sim_time_s:.1f} s simulated ({r.end_s - r.formation_start_s:.1f} s formation, "
          f"landed at {r.sim_time_s:.1f} s) in {wall:.2f} s wall")
    print(f"  {steps / wall:,.0f} vehicle-steps/s, {cpu / steps * 1e6:.2f} us CPU per vehicle-step: the vehicles "
          f"~{step_us / (cpu / steps * 1e6):.0%}, the rest (mission, observation, setpoints, record) "
          f"{cpu / steps * 1e6 - step_us:+.2f} us")
    print(f"  real-time factor: {r.sim_time_s / wall:.1f}x boot to landed (target >= {target:g}x for "
          f"{n} vehicles); per CPU-second of this process {r.sim_time_s / cpu:.1f}x "
          f"({cpu / wall:.0%} of a core was ours: the machine's other jobs)")


if __name__ == "__main__":
    main()
