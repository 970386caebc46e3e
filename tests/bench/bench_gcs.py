"""Benchmark the gcs core: control-loop latency and MAVLink messages handled per second.

    python tests/bench/bench_gcs.py [--fly-s 10] [--sizes 3 20]

One process, one thread, wall clock (no speedup), real UDP sockets on 127.0.0.1: the gcs
core (LinkManager + Fleet + Mission + MissionDriver, exactly as gcs.shell.station wires them) on one socket, and N
kinematic scripted ArduCopters (tests/gcs/mission_peer.py) on their own sockets, each
streaming what the gcs requests (GLOBAL_POSITION_INT and ATTITUDE at 20 Hz, SYS_STATUS,
GPS_RAW_INT, EXTENDED_SYS_STATE, HOME_POSITION at 1 Hz) plus HEARTBEAT at 1 Hz, one
datagram per message. The mission runs connect → … → fly at 20 Hz; measurements are taken
during FLY only.

Figures (wall time):
- latency: for every setpoint sent to a vehicle, sendto() time minus the receive time of the
  newest GLOBAL_POSITION_INT of that vehicle the law used — includes the wait for the next
  20 Hz control tick (telemetry and control are not phase-locked, so ~U(0, 50 ms));
- step: the control tick's own cost (driver.tick: observe, mission, pack, sendto for the whole fleet);
- msgs/s: messages the gcs decoded per wall second, and per second of CPU time spent in the
  gcs receive path (decode + link accounting + fleet update), i.e. its capacity.
The scripted vehicles share the CPU with the gcs, so these are pessimistic.
"""

from __future__ import annotations

import argparse
import select
import socket
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gcs"))  # mission_peer, scripted_peer

from mission_peer import KinematicCopter

from formation.mission import Mission, Phase
from gcs.config import default_config_text, load_config
from gcs.mavlink.driver import MissionDriver
from gcs.mavlink.fleet import Fleet
from gcs.mavlink.link import LinkConfig, LinkManager

CONTROL_DT_S = 0.05
VEHICLE_DT_S = 0.005  # the scripted vehicles' loop (200 Hz)
LINK_TICK_S = 0.02


def fleet_config(n: int, tmp: Path):
    """The embedded default (a V flying north) with ``n`` vehicles 4 m apart on an east-west line."""
    head, _, rest = default_config_text().partition("[[fleet.vehicles]]")
    tail = rest[rest.index("[formation]"):]
    vehicles = "".join(
        f'[[fleet.vehicles]]\nsysid = {i}\nrole = "{"leader" if i == 1 else "follower"}"\n'
        f"home_ne_m = [0.0, {4.0 * ((i // 2) if i % 2 == 0 else -(i // 2))}]\n\n"
        for i in range(1, n + 1)
    )
    path = tmp / f"bench{n}.toml"
    path.write_text(head + vehicles + tail)
    return load_config(path)


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def bench(n: int, fly_s: float, tmp: Path) -> dict[str, float]:
    cfg = fleet_config(n, tmp)
    link = LinkManager(LinkConfig(own_system=cfg.gcs.sysid))
    fleet = Fleet(link, [v.sysid for v in cfg.fleet.vehicles], cfg.fleet.leader.sysid)
    plan = replace(cfg.mission_plan(), duration_s=fly_s + 30.0)

    gsock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gsock.bind(("127.0.0.1", 0))
    gsock.setblocking(False)
    gaddr = gsock.getsockname()
    peers: dict[int, tuple[KinematicCopter, socket.socket]] = {}
    by_fd = {}
    for v in cfg.fleet.vehicles:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        peers[v.sysid] = (KinematicCopter(v.sysid, home_ne_m=v.home_ne_m), s)
        by_fd[s.fileno()] = v.sysid

    t0 = time.monotonic()

    def now() -> float:
        return time.monotonic() - t0

    def gcs_send(out) -> None:
        for peer_id, data in out:
            gsock.sendto(data, peer_id)

    mission = Mission(plan)
    driver = MissionDriver(mission, fleet)
    last_gpi_rx: dict[int, float] = {}
    latencies: list[float] = []
    steps: list[float] = []
    rx_msgs = 0
    rx_cpu_s = 0.0
    fly_t0: float | None = None
    next_vehicle = next_control = next_tick = next_beat = 0.0

    while True:
        t = now()
        if mission.phase is Phase.FLY and fly_t0 is None:
            fly_t0 = t
            rx_msgs, rx_cpu_s = 0, 0.0
            latencies.clear()
            steps.clear()
        if fly_t0 is not None and t - fly_t0 >= fly_s:
            break
        if mission.finished:
            raise SystemExit(f"{n} vehicles: mission ended early: {mission.result}")
        if t > 90.0:
            raise SystemExit(f"{n} vehicles: no FLY phase after 90 s ({mission.phase})")
        # vehicles: telemetry, one datagram per message
        if t >= next_vehicle:
            next_vehicle += VEHICLE_DT_S
            beat = t >= next_beat
            if beat:
                next_beat += 1.0
            for peer, s in peers.values():
                chunks = [peer.heartbeat()] if beat else []
                data = peer.tick(t)
                if data:
                    chunks.extend(_split(data))
                for c in chunks:
                    s.sendto(c, gaddr)
        # gcs: drain its socket, then the vehicles' sockets
        ready, _, _ = select.select([gsock, *(s for _, s in peers.values())], [], [], 0.001)
        for r in ready:
            if r is gsock:
                while True:
                    try:
                        data, addr = gsock.recvfrom(65536)
                    except BlockingIOError:
                        break
                    c0 = time.perf_counter()
                    t_rx = now()
                    msgs = link.receive(addr, data, t_rx)
                    for m in msgs:
                        fleet.on_message(m, t_rx)
                        if m.get_type() == "GLOBAL_POSITION_INT":
                            last_gpi_rx[m.get_srcSystem()] = t_rx
                    gcs_send(link.data_to_send())
                    rx_cpu_s += time.perf_counter() - c0
                    rx_msgs += len(msgs)
            else:
                peer, s = peers[by_fd[r.fileno()]]
                while True:
                    try:
                        data, _ = s.recvfrom(65536)
                    except BlockingIOError:
                        break
                    reply = peer.receive(data, now())
                    for c in _split(reply) if reply else ():
                        s.sendto(c, gaddr)
        t = now()
        if t >= next_tick:
            next_tick = t + LINK_TICK_S
            gcs_send(link.tick(t))
        if t >= next_control:
            next_control += CONTROL_DT_S
            c0 = time.perf_counter()
            setpoints = driver.tick(t)
            gcs_send(link.data_to_send())
            for sysid, msg in setpoints:
                peer_id, data = link.send_to(sysid, msg)
                gsock.sendto(data, peer_id)
                if fly_t0 is not None and msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and sysid in last_gpi_rx:
                    latencies.append(now() - last_gpi_rx[sysid])
            gcs_send(link.data_to_send())
            if fly_t0 is not None:
                steps.append(time.perf_counter() - c0)

    wall = now() - fly_t0
    for _, s in peers.values():
        s.close()
    gsock.close()
    return {
        "n": n,
        "lat_p50_ms": pct(latencies, 0.5) * 1e3,
        "lat_p99_ms": pct(latencies, 0.99) * 1e3,
        "step_p50_ms": pct(steps, 0.5) * 1e3,
        "step_p99_ms": pct(steps, 0.99) * 1e3,
        "msgs_per_s": rx_msgs / wall,
        "capacity_msgs_per_cpu_s": rx_msgs / rx_cpu_s if rx_cpu_s else float("nan"),
        "setpoints": len(latencies),
    }


def _split(data: bytes) -> list[bytes]:
    """Split a concatenation of MAVLink2 frames into frames (one datagram each)."""
    out = []
    i = 0
    while i < len(data):
        if data[i] != 0xFD:
            out.append(data[i:])
            break
        length = data[i + 1]
        signed = data[i + 2] & 0x01
        size = 10 + length + 2 + (13 if signed else 0)
        out.append(data[i:i + size])
        i += size
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fly-s", type=float, default=10.0, help="wall seconds measured in the FLY phase")
    ap.add_argument("--sizes", type=int, nargs="+", default=[3, 20])
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            rows.append(bench(n, args.fly_s, Path(tmp)))
    print(f"gcs core over UDP loopback, {args.fly_s:g} s of FLY per row (wall clock, 20 Hz control)")
    print(f"{'vehicles':>8} {'lat p50':>9} {'lat p99':>9} {'step p50':>9} {'step p99':>9} "
          f"{'msgs/s':>8} {'capacity':>12} {'setpoints':>9}")  # fmt: skip
    print(f"{'':>8} {'ms':>9} {'ms':>9} {'ms':>9} {'ms':>9} {'handled':>8} {'msgs/CPU-s':>12} {'':>9}")
    for r in rows:
        print(f"{r['n']:>8} {r['lat_p50_ms']:>9.2f} {r['lat_p99_ms']:>9.2f} {r['step_p50_ms']:>9.3f} "
              f"{r['step_p99_ms']:>9.3f} {r['msgs_per_s']:>8.0f} {r['capacity_msgs_per_cpu_s']:>12.0f} "
              f"{r['setpoints']:>9}")  # fmt: skip
    print("lat = setpoint sendto() − receipt of the newest GLOBAL_POSITION_INT it used (includes the wait "
          "for the next 20 Hz tick); step = one control tick for the whole fleet; capacity = messages per "
          "CPU second of the gcs receive path (decode + link + fleet).")


if __name__ == "__main__":
    main()
