"""The formation's error as an outsider measures it, from a run's flight.tlog and its config.

    python -m tests.bench.tlog_rms RUN_DIR/flight.tlog --config configs/paper.toml [--settle 10]

Nothing of the gcs's own bookkeeping is used: only what the vehicles said (GLOBAL_POSITION_INT
for position, ATTITUDE for the leader's yaw) and what the ground station sent (its commands mark
the end of the formation flight), with the slots taken from the config (``[formation.shape]``,
the leader's body frame: forward, right). So it measures real autopilots and vehicle_sim alike.

- Positions: each vehicle's lat/lon/alt as NED metres about the config's origin (WGS-84); with
  ``--aligned`` (or ``corrections``) minus the frame corrections the gcs published in the run's
  run.json (``extras.frame_alignment.corrections_m``): the error in the frame the gcs flew.
- Time: each sample at its vehicle's own clock (``time_boot_ms``), put on the ground station's
  clock per 5 s chunk by a least-squares fit of the tlog's receive stamps, shifted to the
  fastest packet of the chunk (a PX4 SITL's boot clock drifts against the host's; receive times
  alone carry the link's and the scheduler's jitter). ``--align recv`` uses the stamps as they are.
- Window: from ``--settle`` s after every vehicle is at the take-off altitude (relative_alt at
  least ``takeoff_alt_m`` − 0.3 m), until the first landing/return/hold command the ground station
  sends after that (or its last setpoint to a follower, if earlier).
- Slots: those in force at each sample time (``SlotSchedule``). The config's first shape's from
  the start; a ``[[formation.changes]]`` shape's (the product's own config and shape code:
  ``load_scenario``, ``offsets_for``, dealt to the followers in the config's order as the
  ``fixed`` rule does) from the moment the gcs took it, its ``shape_changed`` event in the run's
  run.json; the slots of a ``slots_assigned`` event (the ``optimal`` rule: at form-up, a change,
  a failover, a readmit) from its time. The events' times are put on the tlog's clock by the
  run's start.json and ticks.f64 (the mission's clock starts at its first tick). Not seen: a
  failover's slots under the ``fixed`` rule (no event carries them).
- Error: the follower's horizontal distance from its slot (the leader's position, interpolated
  to the follower's sample time, plus the offset rotated by the leader's yaw); also its two
  components in the leader's body frame (ex forward, ey right), the altitude error, and how
  often ex, ey cross zero (an oscillation's frequency is half that rate).
"""

from __future__ import annotations

import argparse
import bisect
import itertools
import math
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from formation.geodesy import LocalTangentPlane
from formation.scenario import Scenario, load_scenario
from formation.shapes import Offset, offsets_for
from gcs.shell.journal import read_start, read_ticks

CHUNK_S = 5.0  # boot-clock chunk over which the receive stamps are fitted
ALT_MARGIN_M = 0.3
# Commands that end the formation flight (the gcs's land, return and hold).
END_COMMANDS = {mavutil.mavlink.MAV_CMD_DO_SET_MODE, mavutil.mavlink.MAV_CMD_NAV_LAND,
                mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH}


@dataclass
class Track:
    """One vehicle's samples: time (s, ground clock), NED (m), relative altitude (m)."""

    t: list[float]
    ned: list[tuple[float, float, float]]
    rel_alt: list[float]


@dataclass(frozen=True)
class FollowerError:
    sysid: int
    n: int
    rms_m: float
    max_m: float
    rms_ex_m: float
    rms_ey_m: float
    mean_ex_m: float
    mean_ey_m: float
    rms_alt_m: float
    crossings_hz: float  # zero crossings of ex and ey per second (mean of the two)


@dataclass(frozen=True)
class SlotSchedule:
    """The followers' slots over a run: ``first`` from the start, then each ``(from_s, slots)`` of
    ``later`` (the tlog's clock, UNIX s, ascending) from its time on."""

    first: Mapping[int, Offset]
    later: tuple[tuple[float, Mapping[int, Offset]], ...] = ()

    def at(self, t_s: float) -> Mapping[int, Offset]:
        k = bisect.bisect_right([t for t, _ in self.later], t_s)
        return self.first if k == 0 else self.later[k - 1][1]


def slot_schedule(sc: Scenario, run_dir: Path) -> SlotSchedule:
    """The slots in force over the run in ``run_dir`` (see the module docstring). A config without
    shape changes needs no run files (its slots are the first shape's, unless run.json says the
    gcs assigned others); one with changes needs run.json and start.json beside the tlog."""
    first = dict(sc.offsets)
    run_json = run_dir / "run.json"
    if not sc.formation.changes and not run_json.is_file():
        return SlotSchedule(first)
    for need in (run_json, run_dir / "start.json"):
        if not need.is_file():
            raise SystemExit(f"{need}: missing; the config's [[formation.changes]] need the run's times")
    import json

    start = read_start(run_dir)
    ticks = read_ticks(run_dir)
    mission_t0 = ticks[0] if ticks else 0.0  # run.json's times are since the mission's first tick
    followers = [v.sysid for v in sc.fleet.followers]
    later: list[tuple[float, Mapping[int, Offset]]] = []
    changes = 0
    for e in json.loads(run_json.read_text())["events"]:
        slots: Mapping[int, Offset] | None = None
        if e["kind"] == "shape_changed" and changes < len(sc.formation.changes):
            shape = sc.formation.changes[changes].shape
            changes += 1
            slots = dict(zip(followers, offsets_for(shape, len(followers)), strict=True))
        elif e["kind"] == "slots_assigned" and e.get("assignment"):
            slots = {int(k): Offset(*v) for k, v in e["assignment"]["slots"].items()}
        if slots is not None:
            later.append((start.t0_unix_s + (mission_t0 + e["t_s"]) / start.speedup, slots))
    return SlotSchedule(first, tuple(later))


def _align(recv: list[float], boot_s: list[float]) -> list[float]:
    """Boot-clock times on the receive clock: per CHUNK_S of boot time, recv ≈ a + b·boot fitted,
    then a lowered to the chunk's fastest packet (the least delayed)."""
    out: list[float] = []
    i, n = 0, len(boot_s)
    while i < n:
        j = i
        while j < n and boot_s[j] - boot_s[i] < CHUNK_S:
            j += 1
        xs, ys = boot_s[i:j], recv[i:j]
        if len(xs) >= 3 and xs[-1] > xs[0]:
            mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
            b = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sum((x - mx) ** 2 for x in xs)
        else:
            b, mx, my = 1.0, xs[0], ys[0]
        a = min(y - b * x for x, y in zip(xs, ys, strict=True))
        out += [a + b * x for x in xs]
        i = j
    return out


def published_corrections(run_json: Path) -> dict[int, tuple[float, float, float]]:
    """The gcs's frame corrections (NED m per vehicle) from a run.json; none if it has none."""
    import json

    data = json.loads(run_json.read_text())
    fa = (data.get("extras") or {}).get("frame_alignment") or {}
    return {int(k): (v[0], v[1], v[2]) for k, v in (fa.get("corrections_m") or {}).items()}


def read_run(tlog: Path, gcs_sysid: int, plane: LocalTangentPlane, align: str = "boot",
             corrections: dict[int, tuple[float, float, float]] | None = None) -> tuple[
        dict[int, Track], dict[int, tuple[list[float], list[float]]], list[float], dict[int, list[float]]]:
    """Tracks per vehicle, (t, yaw) per vehicle, the gcs's end-command times, setpoint times per target."""
    conn = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    raw: dict[int, list[tuple[float, float, tuple[float, float, float], float]]] = {}
    att: dict[int, list[tuple[float, float, float]]] = {}
    ends: list[float] = []
    sps: dict[int, list[float]] = {}
    while True:
        m = conn.recv_match(type=["GLOBAL_POSITION_INT", "ATTITUDE", "COMMAND_LONG", "COMMAND_INT",
                                  "SET_POSITION_TARGET_LOCAL_NED"])
        if m is None:
            break
        t, src, kind = m._timestamp, m.get_srcSystem(), m.get_type()
        if src == gcs_sysid:
            if kind in ("COMMAND_LONG", "COMMAND_INT") and m.command in END_COMMANDS:
                ends.append(t)
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                sps.setdefault(m.target_system, []).append(t)
        elif kind == "GLOBAL_POSITION_INT" and (m.lat or m.lon):
            ned = plane.to_ned(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3)
            c = (corrections or {}).get(src)
            if c is not None:
                ned = (ned[0] - c[0], ned[1] - c[1], ned[2] - c[2])
            raw.setdefault(src, []).append((t, m.time_boot_ms * 1e-3, ned, m.relative_alt * 1e-3))
        elif kind == "ATTITUDE":
            att.setdefault(src, []).append((t, m.time_boot_ms * 1e-3, m.yaw))
    tracks: dict[int, Track] = {}
    clocks: dict[int, tuple[list[float], list[float]]] = {}
    for s, rows in raw.items():
        rows.sort(key=lambda r: r[1])
        recv, boot = [r[0] for r in rows], [r[1] for r in rows]
        t = _align(recv, boot) if align == "boot" else recv
        tracks[s] = Track(t, [r[2] for r in rows], [r[3] for r in rows])
        clocks[s] = (boot, t)
    yaws: dict[int, tuple[list[float], list[float]]] = {}
    for s, arows in att.items():
        arows.sort(key=lambda r: r[1])
        if align == "boot" and s in clocks:
            boot, t = clocks[s]
            ts = [_interp(boot, t, b) for _, b, _ in arows]
        else:
            ts = [r[0] for r in arows]
        yaws[s] = (ts, [r[2] for r in arows])
    return tracks, yaws, ends, sps


def _interp(xs: list[float], ys: list[float], x: float) -> float:
    """Linear interpolation (extrapolation at the ends) of ys(xs) at x."""
    k = min(max(bisect.bisect_left(xs, x), 1), len(xs) - 1)
    x0, x1 = xs[k - 1], xs[k]
    w = 0.0 if x1 == x0 else (x - x0) / (x1 - x0)
    return ys[k - 1] + w * (ys[k] - ys[k - 1])


def _interp_angle(xs: list[float], ys: list[float], x: float) -> float:
    k = min(max(bisect.bisect_left(xs, x), 1), len(xs) - 1)
    x0, x1 = xs[k - 1], xs[k]
    w = 0.0 if x1 == x0 else (x - x0) / (x1 - x0)
    d = math.remainder(ys[k] - ys[k - 1], 2.0 * math.pi)
    return ys[k - 1] + w * d


def window(tracks: dict[int, Track], takeoff_alt_m: float, settle_s: float, ends: list[float],
           sps: dict[int, list[float]], followers: list[int]) -> tuple[float, float]:
    """(start, end) of the measurement on the ground clock (see the module docstring)."""
    up = []
    for tr in tracks.values():
        k = next((i for i, a in enumerate(tr.rel_alt) if a >= takeoff_alt_m - ALT_MARGIN_M), None)
        if k is None:
            raise SystemExit("a vehicle never reached the take-off altitude")
        up.append(tr.t[k])
    t0 = max(up) + settle_s
    end = next((t for t in sorted(ends) if t > t0), math.inf)
    last_sp = min((max(sps[f]) for f in followers if sps.get(f)), default=math.inf)
    t1 = min(end, last_sp)
    if not t1 > t0:
        raise SystemExit(f"no formation flight after the settling time (window {t0:.1f} .. {t1:.1f})")
    return t0, t1


def slot_errors(tracks: dict[int, Track], yaws: dict[int, tuple[list[float], list[float]]], leader: int,
                offsets: Mapping[int, Offset] | SlotSchedule, followers: list[int],
                keep: Callable[[float], bool]) -> list[FollowerError]:
    """Each follower's error from its slot over the samples whose time ``keep`` accepts (see the
    module docstring: the leader interpolated to the follower's sample time, the offset rotated
    by the leader's yaw); ``offsets``: the slots, or a schedule of them (the slot in force at
    each sample's time; a sample while the follower has none is left out)."""
    schedule = offsets if isinstance(offsets, SlotSchedule) else SlotSchedule(offsets)
    lt, lyaw = tracks[leader], yaws[leader]
    ln = [p[0] for p in lt.ned]
    le = [p[1] for p in lt.ned]
    ld = [p[2] for p in lt.ned]
    out = []
    for f in followers:
        tr = tracks[f]
        norms, exs, eys, alts, ts = [], [], [], [], []
        for t, (n, e, d) in zip(tr.t, tr.ned, strict=True):
            off = schedule.at(t).get(f)
            if off is None or not keep(t):
                continue
            pn, pe, pd = _interp(lt.t, ln, t), _interp(lt.t, le, t), _interp(lt.t, ld, t)
            psi = _interp_angle(lyaw[0], lyaw[1], t)
            c, s = math.cos(psi), math.sin(psi)
            # follower relative to the leader, in the leader's body frame; error = slot − that
            dn, de = n - pn, e - pe
            fx, fy = c * dn + s * de, -s * dn + c * de
            ex, ey = off.dx_m - fx, off.dy_m - fy
            exs.append(ex)
            eys.append(ey)
            norms.append(math.hypot(ex, ey))
            alts.append((pd - off.dalt_m) - d)
            ts.append(t)
        if len(norms) < 2:
            continue
        span = ts[-1] - ts[0]

        def crossings(xs: list[float]) -> int:
            m = sum(xs) / len(xs)
            return sum(1 for a, b in itertools.pairwise(xs) if (a - m) * (b - m) < 0.0)

        out.append(FollowerError(
            f, len(norms), math.sqrt(sum(x * x for x in norms) / len(norms)), max(norms),
            math.sqrt(sum(x * x for x in exs) / len(exs)), math.sqrt(sum(x * x for x in eys) / len(eys)),
            sum(exs) / len(exs), sum(eys) / len(eys), math.sqrt(sum(x * x for x in alts) / len(alts)),
            (crossings(exs) + crossings(eys)) / 2.0 / span if span > 0 else math.nan))
    return out


def follower_errors(scenario_path: str, tlog: Path, settle_s: float = 10.0, align: str = "boot",
                    gcs_sysid: int | None = None, corrections: dict[int, tuple[float, float, float]] | None = None,
                    speedup: float = 1.0, keep: Callable[[float], bool] | None = None,
                    ) -> tuple[list[FollowerError], float, float]:
    """``speedup``: the run's --speedup (the tlog's stamps are wall time: ``settle_s`` is sim s);
    ``keep``: which sample times (the tlog's clock) of the window count (None: all; e.g. the straight
    legs of a route)."""
    sc = load_scenario(scenario_path)
    fleet = sc.fleet
    plane = LocalTangentPlane(fleet.origin_lat_deg, fleet.origin_lon_deg, fleet.origin_alt_m)
    gcs = int(sc.gcs.get("sysid", 255)) if gcs_sysid is None else gcs_sysid
    tracks, yaws, ends, sps = read_run(tlog, gcs, plane, align, corrections)
    leader = fleet.leader.sysid
    followers = [v.sysid for v in fleet.followers if v.sysid in tracks]
    t0, t1 = window(tracks, fleet.takeoff_alt_m, settle_s / speedup, ends, sps, followers)
    return slot_errors(tracks, yaws, leader, slot_schedule(sc, tlog.parent), followers,
                       lambda t: t0 <= t <= t1 and (keep is None or keep(t))), t0, t1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tlog", type=Path)
    ap.add_argument("--config", required=True, help="the config the run flew (slots, homes, origin)")
    ap.add_argument("--settle", type=float, default=10.0, help="s after all are at altitude (default 10)")
    ap.add_argument("--align", choices=("boot", "recv"), default="boot")
    ap.add_argument("--speedup", type=float, default=1.0, help="the run's --speedup (settle is in sim s)")
    ap.add_argument("--aligned", action="store_true",
                    help="remove the frame corrections the gcs published (run.json beside the tlog)")
    args = ap.parse_args(argv)
    corr = published_corrections(args.tlog.with_name("run.json")) if args.aligned else None
    rows, t0, t1 = follower_errors(args.config, args.tlog, args.settle, args.align, corrections=corr,
                                   speedup=args.speedup)
    print(f"{args.tlog}: window {t1 - t0:.1f} s (from {args.settle:g} s after all at altitude to the landing)")
    print(f"{'sysid':>5} {'n':>6} {'RMS m':>7} {'max m':>7} {'ex RMS':>7} {'ey RMS':>7} {'ex mean':>8} "
          f"{'ey mean':>8} {'alt RMS':>7} {'x-ings/s':>8}")
    for r in rows:
        print(f"{r.sysid:>5} {r.n:>6} {r.rms_m:>7.3f} {r.max_m:>7.3f} {r.rms_ex_m:>7.3f} {r.rms_ey_m:>7.3f} "
              f"{r.mean_ex_m:>8.3f} {r.mean_ey_m:>8.3f} {r.rms_alt_m:>7.3f} {r.crossings_hz:>8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
