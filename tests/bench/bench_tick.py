"""The gcs control tick's own cost, deterministic: N scripted copters on a fake clock.

    python -m tests.bench.bench_tick [--vehicles 100] [--ticks 200]
    valgrind --tool=callgrind --instr-atstart=no python -m tests.bench.bench_tick --ticks 20 --callgrind

``tests/gcs/mission_world.World`` (the station's core, ``gcs.core.station.StationCore``,
kinematic ArduCopters, no sockets, simulated time) flies a line abreast (bench_gcs.fleet_config)
to FLY; then ``--ticks`` control ticks (``MissionDriver.tick``: observe, mission and law, setpoint
messages; packing and sending are not in it) are timed in thread CPU time, with the collector
off as the station has it (gcs.shell.collector). The same ticks every run, so two versions of the
code compare under load with ``--callgrind``: instrumentation is switched on (``callgrind_control
-i on``) around each tick only, and the instruction count of the ticks is callgrind's total
(``callgrind_annotate``; each toggle adds a little of the same to every run).
"""

from __future__ import annotations

import argparse
import gc
import os
import subprocess
import tempfile
import time
from pathlib import Path

from formation.mission import Phase
from gcs.shell.collector import settle_heap
from tests.bench import bench_gcs
from tests.gcs.mission_world import World


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=100)
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument("--callgrind", action="store_true", help="instrument the ticks only (run under callgrind)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        bench_gcs.fleet_config(args.vehicles, Path(tmp))
        world = World(duration_s=600.0, config=str(Path(tmp) / f"bench{args.vehicles}.toml"))
    world.run(300.0, stop_at=Phase.FLY)
    if world.mission.phase is not Phase.FLY:
        raise SystemExit(f"no FLY phase: {world.mission.phase} ({world.mission.result})")
    for _ in range(20):  # into the formation's steady state
        world.step()
    settle_heap()
    gc.disable()
    tick = world.core.driver.tick
    cpu: list[float] = []

    def toggle(on: bool) -> None:
        subprocess.run(["callgrind_control", "-i", "on" if on else "off", str(os.getpid())],
                       capture_output=True, check=False)

    def timed(now_s: float):
        if args.callgrind:
            toggle(True)
        k0 = time.thread_time()
        try:
            return tick(now_s)
        finally:
            cpu.append(time.thread_time() - k0)
            if args.callgrind:
                toggle(False)

    world.core.driver.tick = timed  # type: ignore[method-assign]
    for _ in range(args.ticks):
        world.step()
    cpu.sort()
    print(f"{args.vehicles} vehicles, {len(cpu)} FLY ticks on a fake clock: MissionDriver.tick CPU "
          f"min {cpu[0] * 1e3:.3f} ms, p50 {cpu[len(cpu) // 2] * 1e3:.3f} ms, "
          f"p90 {cpu[int(0.9 * len(cpu))] * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
