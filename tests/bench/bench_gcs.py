"""Benchmark the gcs core: telemetry -> setpoint latency, control step, receive-path capacity.

    python -m tests.bench.bench_gcs [--fly-s 10] [--sizes 3 20 100] [--timer] [--coalesce {no,yes,both}]
                                       [--no-gc-policy]

One process, one thread, wall clock (no speedup), real UDP sockets on 127.0.0.1: the gcs
core (``gcs.core.station.StationCore``, built from the config as gcs.shell.station builds it) on
one socket, and N kinematic scripted ArduCopters (tests/gcs/mission_peer.py) on their
own sockets, each streaming what the gcs requests (GLOBAL_POSITION_INT and ATTITUDE at 20 Hz,
SYS_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE, HOME_POSITION at 1 Hz) plus HEARTBEAT at 1 Hz, one
datagram per message, or (``--coalesce yes``) all the messages due at one instant in one datagram
(as ArduPilot SITL sends over UDP); ``both`` runs each size both ways. The fleet is a line
abreast 4 m apart (they start in their slots). The mission runs connect → … → fly at 20 Hz;
measurements are taken during FLY only.

Control is triggered as in the station: the tick runs right after the leader's fresh
GLOBAL_POSITION_INT has been decoded (bounded by the 20 Hz rate), the timer as the fallback;
``--timer`` runs the old timer-only loop for comparison. The garbage collector runs as in the
station (``gcs.shell.collector``: the heap frozen after start-up, no collection inside a tick);
``--no-gc-policy`` lets it run anywhere.

Figures (wall time):
- latency: for every setpoint sent (every datagram a FLY tick sends to a vehicle: the mission
  commands nothing in FLY here), sendto() time minus the receive time of the leader's newest
  GLOBAL_POSITION_INT (the sample the law used for the leader: the one that triggered the tick);
  ``own age``: the same for a follower's own newest sample (its phase is not the leader's: it
  is carried forward by its velocity);
- step: the control tick's own cost (StationCore.tick: observe, mission, pack, and sendto for the whole fleet);
- setpoint rate per vehicle and the worst vehicle's p99 gap between two setpoints;
- msgs/s: messages the gcs decoded per wall second, and per second of CPU time (the thread's,
  ``time.thread_time``) spent in the gcs receive path (decode + link accounting + fleet update +
  trigger), i.e. its capacity.
The scripted vehicles share the CPU with the gcs, so these are pessimistic.
"""
from __future__ import annotations

import argparse
import contextlib
import gc
import select
import socket
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import Phase
from gcs.config import default_config_text, load_config
from gcs.core.station import StationCore
from gcs.shell.collector import no_collection, settle_heap
from mavwire.header import MAGIC_V2, frame_length
from tests.support.mission_peer import KinematicCopter

CONTROL_DT_S = 0.05
VEHICLE_DT_S = 0.005  # the scripted vehicles' loop (200 Hz)
LINK_TICK_S = 0.02
GPI_ID = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


def fleet_config(n: int, tmp: Path):
    """The embedded default (flying north) with ``n`` vehicles in a line abreast, 4 m apart, in their slots."""
    head, _, rest = default_config_text().partition("[[fleet.vehicles]]")
    tail = rest[rest.index("[formation]"):]
    tail = tail.replace("[formation]\n", f"[formation]\nmax_offset_m = {4.0 * n + 10.0}\n", 1)
    tail = tail.replace('kind = "v"', 'kind = "line_abreast"', 1)
    vehicles = "".join(
        f'[[fleet.vehicles]]\nsysid = {i}\nrole = "{"leader" if i == 1 else "follower"}"\n'
        f"home_ne_m = [0.0, {4.0 * ((i // 2) if i % 2 == 0 else -(i // 2))}]\n\n"
        for i in range(1, n + 1)
    )
    path = tmp / f"bench{n}.toml"
    path.write_text(head + vehicles + tail)
    return load_config(path)


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def bench(n: int, fly_s: float, tmp: Path, *, timer_only: bool = False, coalesce: bool = False,
          gc_policy: bool = True) -> dict[str, float]:
    cfg = fleet_config(n, tmp)
    core = StationCore.build(cfg, duration_s=fly_s + 60.0)
    mission = core.mission
    leader = cfg.fleet.leader.sysid

    gsock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gsock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    gsock.bind(("127.0.0.1", 0))
    gsock.setblocking(False)
    gaddr = gsock.getsockname()
    peers: dict[int, tuple[KinematicCopter, socket.socket]] = {}
    by_fd = {}
    sysid_at: dict[object, int] = {}  # the gcs's peer id (the vehicle's address) -> sysid
    for v in cfg.fleet.vehicles:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        peers[v.sysid] = (KinematicCopter(v.sysid, home_ne_m=v.home_ne_m), s)
        by_fd[s.fileno()] = v.sysid
        sysid_at[s.getsockname()] = v.sysid
    socks = [gsock, *(s for _, s in peers.values())]

    if gc_policy:
        settle_heap()  # as the station does before its control loop
    t0 = time.monotonic()
    mono = time.monotonic

    def now() -> float:
        return time.monotonic() - t0

    def gcs_send(out) -> None:
        for peer_id, data in out:
            gsock.sendto(data, peer_id)

    last_gpi_rx: dict[int, float] = {}
    latencies: list[float] = []
    own_ages: list[float] = []
    steps: list[float] = []
    steps_cpu: list[float] = []  # the same in CPU time (what other load on the machine does not inflate)
    last_sp: dict[int, float] = {}
    sp_gaps: dict[int, list[float]] = {s: [] for s in peers}
    rx_msgs = 0
    rx_cpu_s = 0.0
    fly_t0: float | None = None
    ticks_by = {"telemetry": 0, "timer": 0}
    next_vehicle = next_tick = next_beat = 0.0
    next_control = 0.0  # timer-only mode

    def control(t: float, by_telemetry: bool) -> None:
        with no_collection() if gc_policy else contextlib.nullcontext():
            _control(t, by_telemetry)
        if fly_t0 is not None:
            ticks_by["telemetry" if by_telemetry else "timer"] += 1

    def _control(t: float, by_telemetry: bool) -> None:
        c0, k0 = time.perf_counter(), time.thread_time()
        out = core.tick(t, by_telemetry=by_telemetry)
        stamps: list[float] = []  # sendto() times; the bookkeeping waits until the tick is done
        stamp = stamps.append
        for peer_id, data in out:
            gsock.sendto(data, peer_id)
            stamp(mono())
        if fly_t0 is None:
            return
        steps.append(time.perf_counter() - c0)
        steps_cpu.append(time.thread_time() - k0)
        lead_rx = last_gpi_rx.get(leader)
        for (peer_id, _), ts in zip(out, stamps, strict=True):
            sysid = sysid_at.get(peer_id)
            if lead_rx is None or sysid is None:
                continue
            ts -= t0
            latencies.append(ts - lead_rx)
            if sysid != leader and sysid in last_gpi_rx:
                own_ages.append(ts - last_gpi_rx[sysid])
            if sysid in last_sp:
                sp_gaps[sysid].append(ts - last_sp[sysid])
            last_sp[sysid] = ts

    while True:
        t = now()
        if mission.phase is Phase.FLY and fly_t0 is None:
            fly_t0 = t
            rx_msgs, rx_cpu_s = 0, 0.0
        if fly_t0 is not None and t - fly_t0 >= fly_s:
            break
        if mission.finished:
            raise SystemExit(f"{n} vehicles: mission ended early: {mission.result}")
        if t > 120.0:
            raise SystemExit(f"{n} vehicles: no FLY phase after 120 s ({mission.phase})")
        # vehicles: telemetry, one datagram per message (or all that is due in one)
        if t >= next_vehicle:
            next_vehicle += VEHICLE_DT_S
            beat = t >= next_beat
            if beat:
                next_beat += 1.0
            for peer, s in peers.values():
                data = (peer.heartbeat() if beat else b"") + peer.tick(t)
                for c in ([data] if coalesce else _split(data)) if data else ():
                    s.sendto(c, gaddr)
        wait = 0.001 if timer_only else max(0.0, min(0.001, core.deadline_s() - now()))
        ready, _, _ = select.select(socks, [], [], wait)
        for r in ready:
            if r is gsock:
                while True:  # one datagram at a time, as asyncio's datagram transport reads them
                    try:
                        data, addr = gsock.recvfrom(65536)
                    except BlockingIOError:
                        break
                    c0 = time.thread_time()
                    t_rx = now()
                    msgs = core.receive(addr, data, t_rx, datagram=True)  # as gcs.shell.udp feeds it
                    fire = core.due and not timer_only
                    for m in msgs:  # the bench's own record (timed with the receive path: pessimistic)
                        if m.get_msgId() == GPI_ID:
                            last_gpi_rx[m.get_srcSystem()] = t_rx
                    gcs_send(core.flush())
                    rx_cpu_s += time.thread_time() - c0
                    rx_msgs += len(msgs)
                    if fire:
                        control(now(), True)
            else:
                peer, s = peers[by_fd[r.fileno()]]
                while True:
                    try:
                        data, _ = s.recvfrom(65536)
                    except BlockingIOError:
                        break
                    reply = peer.receive(data, now())
                    for c in ([reply] if coalesce else _split(reply)) if reply else ():
                        s.sendto(c, gaddr)
        t = now()
        if t >= next_tick:
            next_tick = t + LINK_TICK_S
            gcs_send(core.timers(t))
        if timer_only:
            if t >= next_control:
                next_control += CONTROL_DT_S
                control(t, False)
        elif t >= core.deadline_s():
            control(t, False)

    wall = now() - fly_t0
    if gc_policy:
        gc.unfreeze()
    for _, s in peers.values():
        s.close()
    gsock.close()
    worst_gap = max((pct(g, 0.99) for g in sp_gaps.values() if g), default=float("nan"))
    n_sp = sum(len(g) for g in sp_gaps.values())
    return {
        "n": n,
        "coalesce": coalesce,
        "lat_p50_ms": pct(latencies, 0.5) * 1e3,
        "lat_p99_ms": pct(latencies, 0.99) * 1e3,
        "own_age_p50_ms": pct(own_ages, 0.5) * 1e3,
        "step_p50_ms": pct(steps, 0.5) * 1e3,
        "step_p99_ms": pct(steps, 0.99) * 1e3,
        "step_cpu_p50_ms": pct(steps_cpu, 0.5) * 1e3,
        "step_cpu_p99_ms": pct(steps_cpu, 0.99) * 1e3,
        "sp_rate_hz": n_sp / (len(sp_gaps) * wall),
        "worst_gap_p99_ms": worst_gap * 1e3,
        "by_telemetry": ticks_by["telemetry"],
        "by_timer": ticks_by["timer"],
        "msgs_per_s": rx_msgs / wall,
        "capacity_msgs_per_cpu_s": rx_msgs / rx_cpu_s if rx_cpu_s else float("nan"),
        "setpoints": len(latencies),
    }


def _split(data: bytes) -> list[bytes]:
    """Split a concatenation of MAVLink2 frames into frames (one datagram each)."""
    out = []
    i = 0
    while i < len(data):
        size = frame_length(data, i)
        if data[i] != MAGIC_V2 or not size:
            out.append(data[i:])
            break
        out.append(data[i:i + size])
        i += size
    return out


def table(rows: list[dict[str, float]], fly_s: float, timer_only: bool) -> str:
    how = ("timer-only 20 Hz control" if timer_only
           else "control on the leader's fresh telemetry (20 Hz max, timer fallback)")
    lines = [f"gcs core over UDP loopback, {fly_s:g} s of FLY per row (wall clock, {how})",
             f"{'vehicles':>8} {'dgrams':>7} {'lat p50':>8} {'lat p99':>8} {'own age':>8} {'step p50':>9} "
             f"{'step p99':>9} {'step CPU':>9} {'CPU p99':>8} {'sp rate':>8} {'gap p99':>8} {'ticks':>11} "
             f"{'msgs/s':>8} {'capacity':>11}",
             f"{'':>8} {'':>7} {'ms':>8} {'ms':>8} {'p50 ms':>8} {'ms':>9} {'ms':>9} {'p50 ms':>9} {'ms':>8} {'Hz':>8} "
             f"{'worst ms':>8} {'tel/timer':>11} {'handled':>8} {'msgs/CPU-s':>11}"]
    for r in rows:
        lines.append(f"{r['n']:>8} {'coal.' if r['coalesce'] else 'frame':>7} {r['lat_p50_ms']:>8.2f} "
                     f"{r['lat_p99_ms']:>8.2f} {r['own_age_p50_ms']:>8.1f} "
                     f"{r['step_p50_ms']:>9.3f} {r['step_p99_ms']:>9.3f} {r['step_cpu_p50_ms']:>9.3f} "
                     f"{r['step_cpu_p99_ms']:>8.3f} "
                     f"{r['sp_rate_hz']:>8.2f} "
                     f"{r['worst_gap_p99_ms']:>8.1f} {r['by_telemetry']:>5}/{r['by_timer']:<5} "
                     f"{r['msgs_per_s']:>8.0f} {r['capacity_msgs_per_cpu_s']:>11.0f}")
    lines.append("lat = setpoint sendto() − receipt of the leader's newest GLOBAL_POSITION_INT; own age = the same "
                 "for a follower's own sample; step = one control tick for the whole fleet; gap p99 = the worst "
                 "vehicle's p99 gap between setpoints; capacity = messages per CPU second of the gcs receive path; "
                 "dgrams: one frame per datagram, or coalesced (all messages due at one instant in one).")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fly-s", type=float, default=10.0, help="wall seconds measured in the FLY phase")
    ap.add_argument("--sizes", type=int, nargs="+", default=[3, 20, 100])
    ap.add_argument("--timer", action="store_true", help="timer-only control (the loop before issue 11)")
    ap.add_argument("--coalesce", choices=("no", "yes", "both"), default="no",
                    help="the vehicles send all the messages due at one instant in one datagram (yes), one per "
                         "message (no), or each size both ways")
    ap.add_argument("--no-gc-policy", action="store_true",
                    help="let the garbage collector run anywhere (the station freezes the heap after start-up and "
                         "holds collections off inside a control tick: gcs.shell.collector)")
    args = ap.parse_args(argv)
    ways = {"no": (False,), "yes": (True,), "both": (False, True)}[args.coalesce]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            for coalesce in ways:
                rows.append(bench(n, args.fly_s, Path(tmp), timer_only=args.timer, coalesce=coalesce,
                                  gc_policy=not args.no_gc_policy))
    print(table(rows, args.fly_s, args.timer))


if __name__ == "__main__":
    main()
