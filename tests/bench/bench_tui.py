"""TUI CPU use at 3 and 20 vehicles: process CPU time over a fixed wall interval under run_test.

usage: python -m tests.bench.bench_tui [--seconds S] [--sizes 3,20] [--repeat N]

A synthetic in-memory client moves every vehicle on a circle, changes every formation error
and adds an event every second, so every frame has fresh numbers in every cell (the worst
case for the 10 Hz render). Headless ``run_test`` still renders each frame, so it is a fair
proxy for the real terminal (add ~10-20 % for writing to a real terminal). With ``--repeat N``
each case runs N times and the best (lowest CPU) run is printed: other load on the machine only
ever adds CPU time.

Goal (issue 5): ≤ 15 % of a core at 3 vehicles, ≤ 30 % at 20. Measured on the 2-core dev box:
before the line-API widgets (fleet DataTable, Static + Sparkline per follower, Text map)
28-33 % / 62-81 %; after ~9-12 % / ~19-23 %.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import time

from gcs.bus.node import BusSnapshot
from gcs.bus.schema import CommandReply, CommandRequest, Event, FollowerStatus, FormationStatus, LinkInfo, VehicleState
from gcs.tui import GroundStationApp


class MovingFleet:
    fleet = "bench"

    def __init__(self, n: int) -> None:
        self.n = n
        self.t0 = time.monotonic()
        self.events: list[Event] = []
        self.snapshots = 0

    def snapshot(self) -> BusSnapshot:
        now = time.monotonic()
        t = now - self.t0
        self.snapshots += 1
        vehicles = {}
        for i in range(1, self.n + 1):
            a = 0.2 * t + i
            vehicles[i] = VehicleState(
                sysid=i, t_s=t, autopilot="ardupilot", mode="GUIDED", armed=True, landed_state="IN_AIR",
                n_m=20 * math.cos(a) + 3 * i, e_m=20 * math.sin(a), d_m=-10 - math.sin(t + i),
                vn_m_s=-4 * math.sin(a), ve_m_s=4 * math.cos(a), yaw_rad=a + math.pi / 2,
                gps_fix=3, gps_sats=12, battery_v=16.0 - 0.001 * t, battery_pct=95 - 0.01 * t, prearm_ok=True,
                link=LinkInfo(rate_hz=40 + math.sin(t), loss_pct=abs(math.sin(t * 0.3)), last_heard_s=0.02, rtt_ms=9))
        followers = [FollowerStatus(i, math.sin(t + i), math.cos(t + i) * 0.5, 0.01 * math.sin(t), False,
                                    0.3, slot_n_m=vehicles[i].n_m + 1, slot_e_m=vehicles[i].e_m - 1)
                     for i in range(2, self.n + 1)]
        status = FormationStatus(t_s=t, phase="fly", leader=1, shape="vee", elapsed_s=t, rms_m=0.4,
                                 followers=followers)
        if int(t) > len(self.events):
            self.events.append(Event(t_s=t, kind="statustext", text=f"tick {int(t)}", sysid=1))
        return BusSnapshot(now_s=now, vehicles=vehicles, received_s={i: now for i in vehicles}, formation=status,
                           events=tuple(self.events), events_total=len(self.events), gcs_alive=True,
                           alive_vehicles=frozenset(vehicles))

    async def send(self, request: CommandRequest, timeout_s: float = 5.0) -> CommandReply:
        return CommandReply(ok=True, verb=request.verb)


async def measure(n: int, seconds: float, size=(140, 45)) -> dict[str, float]:
    client = MovingFleet(n)
    app = GroundStationApp(client)
    async with app.run_test(size=size) as pilot:
        await pilot.pause(1.0)  # warm up: widgets mounted, first frames drawn
        frames0 = app.frames
        cpu0, wall0 = time.process_time(), time.monotonic()
        await asyncio.sleep(seconds)
        cpu1, wall1 = time.process_time(), time.monotonic()
        frames = app.frames - frames0
    wall = wall1 - wall0
    return {"vehicles": n, "wall_s": wall, "cpu_s": cpu1 - cpu0, "cpu_pct": 100 * (cpu1 - cpu0) / wall,
            "fps": frames / wall, "ms_per_frame": 1000 * (cpu1 - cpu0) / max(frames, 1)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--sizes", default="3,20")
    p.add_argument("--repeat", type=int, default=1, help="runs per case; the best is printed")
    args = p.parse_args()
    print(f"TUI CPU under run_test (140x45, 10 Hz UI), {args.seconds:g} s wall per case")
    print(f"{'vehicles':>8} {'cpu %':>7} {'frames/s':>9} {'ms/frame':>9}")
    for n in (int(x) for x in args.sizes.split(",")):
        r = min((asyncio.run(measure(n, args.seconds)) for _ in range(max(args.repeat, 1))),
                key=lambda r: r["cpu_pct"])
        print(f"{r['vehicles']:>8} {r['cpu_pct']:>7.1f} {r['fps']:>9.1f} {r['ms_per_frame']:>9.1f}")


if __name__ == "__main__":
    main()
