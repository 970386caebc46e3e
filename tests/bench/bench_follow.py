"""ArduCopter's own FOLLOW mode against skein's followers, side by side on real ArduCopter SITL, the
leader flying the same AUTO mission that another ground station uploaded.

    python -m tests.bench.bench_follow [--methods follow skein] [--laps 3] [--follow-hz 20]
    python -m tests.bench.bench_follow --methods follow --follow-hz 4 --follow "" --follow FOLL_POS_P=0.3

Needs the prebuilt SITL of ``../shared/sitl`` (``--sitl DIR``); nothing here is part of CI. Per
method, a fresh fleet of three ArduCopters at the config's homes (``bench_real_sitl.start_fleet``;
sysid 1 the leader, 2 and 3 the followers), and this script as the other ground station
(``tests.bench.sitl_station``): it uploads to the leader the square (``tests.support.missions``:
NAV_TAKEOFF, a ``--hover`` s NAV_LOITER_TIME for the followers to take off and form up, DO_CHANGE_SPEED,
four NAV_WAYPOINTs back to the start, flown ``--laps`` times, then NAV_LAND) and starts it (GUIDED,
arm, mode AUTO, MAV_CMD_MISSION_START, as a MAVProxy user would).

- ``follow``: the followers take off in GUIDED to the mission's altitude and, once the leader is
  up, enter FOLLOW with the FOLL_* parameters of ArduPilot's own example
  (libraries/SITL/examples/follow-copter.sh: FOLL_ENABLE 1, FOLL_SYSID the leader, FOLL_OFS_TYPE 1,
  FOLL_YAW_BEHAVE 2, FOLL_ALT_TYPE 1, FOLL_DIST_MAX 1000, FOLL_POS_P left at its default; the wiki's
  follow-mode page lists the same) and the offsets of the config's slots: FOLL_OFS_X forward,
  FOLL_OFS_Y right, FOLL_OFS_Z down = −slot altitude. A follower sees only what reaches its own link,
  so this station forwards the leader's GLOBAL_POSITION_INT to them (as MAVProxy does between its
  links), at most ``--follow-hz`` a second (ardupilot#33109: 4 Hz is what users see). When the
  leader's mission reaches its NAV_LAND the followers are switched to LAND. By default two runs
  (``FOLLOW_RUNS``): the example's parameters alone, and with FOLL_ACCEL_H = 0 — this SITL (ArduPilot
  master of 2025-09) predates ardupilot#33038: with its default heading shaping on, the offset
  point's velocity is fed forward with the wrong sign and |offset| times too large, and at every
  corner the followers fly off at WPNAV_SPEED (tens of metres; the FOLL log shows the leader's
  estimate itself is fine).
- ``skein``: the mission started, this station leaves the link and ``gcs --headless`` flies the
  config with ``[trajectory] kind = "external"`` (the leader not commanded, estimated from its
  telemetry) and the law's speed limit ``--skein-max-speed``, by default FOLLOW's (WPNAV_SPEED,
  10 m/s: paper.toml's 3 m/s cannot keep up with a 5 m/s leader, and at 6 m/s a V follower 7 m
  from the leader, whose slot swings ~10 m at each 90° corner, is not back before the next): it
  takes off the followers once the leader flies and flies the formation around it until the leader
  lands (or ``--duration``).

The error is measured as an outsider would, from the tlogs (``tests.bench.tlog_rms.slot_errors``:
each follower sample against the leader's interpolated position plus the slot rotated by its yaw),
horizontal RMS and max over the straight legs only: from ``--after-corner`` s after the leader
passes a corner to ``--before-corner`` s before the next, on the legs after the first
``--skip-legs`` (the form-up; the same legs for both methods). Corners are found from the leader's
reported positions (closest approach to each corner of the square, in order).

Measured 2026-12-21 (defaults: paper.toml's law, a V of 5 m, 3 laps, 20 Hz; load 1.1-3.9), RMS / max
per follower: FOLLOW as the example sets it 44.6 / 68 and 39.3 / 57 m (the #33038 bug); FOLLOW with
FOLL_ACCEL_H 0 0.50 / 0.78 and 0.68 / 1.7 m (the leader forwarded at 4 Hz: 0.51 / 0.80 and
0.84 / 2.2 m); skein 25.2 / 30 and 22.3 / 27 m, its guard holding the fleet after 7 legs (at each
corner the inner rear slot backs up, the law brakes the follower to a stop and it re-accelerates at
2.5 m/s²: 15 m behind when the next corner comes; with configs/external_square.toml, 6 m/s:
18.8 / 13.3 m, mission completed).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.geodesy import LocalTangentPlane
from formation.scenario import Scenario, load_scenario
from tests.bench import follow_legs
from tests.bench.bench_fleet import free_udp_ports
from tests.bench.bench_real_sitl import SHARED_SITL, start_fleet, stop_fleet
from tests.bench.bench_station import gcs_command
from tests.bench.sitl_station import Forward, Station
from tests.bench.tlog_rms import FollowerError, read_run, slot_errors
from tests.support import missions
from vehicle_sim.telemetry import Home

M = mavlink2
REPO = Path(__file__).resolve().parents[2]
GUIDED, AUTO, LAND, FOLLOW = 4, 3, 9, 23   # ArduCopter mode numbers (reference §1.5)
STREAM_HZ = 20.0                           # GLOBAL_POSITION_INT / ATTITUDE asked of every vehicle (the gcs's rate)
BOOT_S = 150.0                             # ArduCopter SITL: ready for GUIDED arming 40-60 s after start
# The follow runs by default: the example's parameters as they are, and with the leader-heading shaping
# off (FOLL_ACCEL_H 0 turns all of AP_Follow's kinematic shaping off): this SITL (master of 2025-09)
# predates ardupilot#33038, whose fix of the heading-relative offset's velocity (offset x z instead
# of z x offset, times |offset| once more) only matters while that shaping is on.
FOLLOW_RUNS = ("", "FOLL_ACCEL_H=0")
FOLL_EXAMPLE = {"FOLL_ENABLE": 1, "FOLL_OFS_TYPE": 1, "FOLL_YAW_BEHAVE": 2, "FOLL_ALT_TYPE": 1, "FOLL_DIST_MAX": 1000}


@dataclass
class Result:
    method: str
    errors: list[FollowerError]
    rate_hz: float          # the leader's GLOBAL_POSITION_INT as the followers' controller got it
    legs: int
    note: str = ""


def mission(sc: Scenario, args: argparse.Namespace) -> tuple[Home, list[missions.Item], int]:
    """The leader's home, the items (take-off, ``--hover`` s NAV_LOITER_TIME over the start — the
    followers' take-off and form-up, either method —, the square ``--laps`` times, NAV_LAND), the
    NAV_LAND's seq."""
    fleet = sc.fleet
    plane = LocalTangentPlane(fleet.origin_lat_deg, fleet.origin_lon_deg, fleet.origin_alt_m)
    lat, lon, alt = plane.to_geodetic(fleet.leader.home_ne_m[0], fleet.leader.home_ne_m[1], 0.0)
    home = Home(lat, lon, alt)
    lap = missions.square(home, args.leg, args.speed, args.alt)     # home, takeoff, speed, 4 waypoints
    hover = missions.at(home, 0.0, 0.0, args.alt, M.MAV_CMD_NAV_LOITER_TIME, hold_s=args.hover)
    items = [*lap[:2], hover, *lap[2:], *lap[-4:] * (args.laps - 1), missions.Item(M.MAV_CMD_NAV_LAND)]
    return home, items, len(items) - 1


def boot(st: Station, ids: list[int]) -> None:
    """Every vehicle heard and streaming; each one armable is left to ``arm`` (EKF position ~45 s)."""
    st.wait("every vehicle's HEARTBEAT", lambda: all(st.get(s, "HEARTBEAT") for s in ids), 60.0)
    for s in ids:
        for msg_id, hz in ((M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, STREAM_HZ), (M.MAVLINK_MSG_ID_ATTITUDE, STREAM_HZ),
                           (M.MAVLINK_MSG_ID_MISSION_CURRENT, 2.0), (M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2.0)):
            st.interval(s, msg_id, hz)


def arm(st: Station, sysid: int) -> None:
    """GUIDED and armed, retried until ArduCopter has its position estimate (its 'Need Position Estimate')."""
    def ready() -> bool:
        if st.mode(sysid) != GUIDED and st.set_mode(sysid, GUIDED) != 0:
            return False
        return st.command(sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    deadline = time.monotonic() + BOOT_S
    while not ready():
        if time.monotonic() > deadline:
            raise RuntimeError(f"vehicle {sysid} not armable within {BOOT_S:g} s: {st.texts[-4:]}")
        st.pump(2.0)   # (pump waits, receiving)


def take_off(st: Station, ids: list[int], alt_m: float) -> None:
    for s in ids:
        arm(st, s)
        if st.command(s, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) != 0:
            raise RuntimeError(f"vehicle {s}: takeoff refused: {st.texts[-4:]}")
    st.wait(f"{ids} at {alt_m:g} m", lambda: all(st.rel_alt_m(s) > alt_m - 0.5 for s in ids), 60.0)


def start_leader(st: Station, leader: int, items: list[missions.Item]) -> None:
    deadline = time.monotonic() + BOOT_S
    while (ack := st.upload(leader, items)) != M.MAV_MISSION_ACCEPTED:   # NO_SPACE while it boots
        if time.monotonic() > deadline:
            raise RuntimeError(f"leader: mission refused (MISSION_ACK {ack})")
        st.pump(2.0)
    arm(st, leader)
    if st.set_mode(leader, AUTO) != 0 or st.command(leader, M.MAV_CMD_MISSION_START) != 0:
        raise RuntimeError(f"leader: AUTO / MISSION_START refused: {st.texts[-4:]}")


def on_mission_item(st: Station, leader: int, seq: int) -> bool:
    mc = st.get(leader, "MISSION_CURRENT")
    return mc is not None and mc.seq >= seq


def parse_params(text: str) -> dict[str, float]:
    """``"NAME=VALUE,NAME=VALUE"`` (empty: none)."""
    out = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        name, sep, value = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"{item!r}: expected NAME=VALUE")
        out[name.strip().upper()] = float(value)
    return out


@contextlib.contextmanager
def sitl_fleet(args: argparse.Namespace, sc: Scenario, run_dir: Path) -> Iterator[int]:
    """A fresh real ArduCopter fleet at the config's homes for one run (its UDP port), stopped however
    the run ends (with --keep its DataFlash logs copied first)."""
    port = free_udp_ports(1)[0]
    proc = start_fleet(args.sitl, "ardupilot", port, homes(sc), args.speedup, run_dir / "sitl.log", {})
    try:
        yield port
    finally:
        keep_autopilot_logs(run_dir, args.keep)
        stop_fleet(proc)


def fly_follow(args: argparse.Namespace, sc: Scenario, run_dir: Path, extra: dict[str, float]) -> Result:
    leader, followers = sc.fleet.leader.sysid, [v.sysid for v in sc.fleet.followers]
    _, items, land_seq = mission(sc, args)
    tlog = run_dir / "follow.tlog"
    with sitl_fleet(args, sc, run_dir) as port, Station(port, tlog) as st:
        boot(st, [leader, *followers])
        fwd = Forward(leader, "GLOBAL_POSITION_INT", tuple(followers), args.follow_hz)
        st.forwards.append(fwd)
        for f in followers:
            off = sc.offsets[f]
            params = {**FOLL_EXAMPLE, "FOLL_SYSID": leader, "FOLL_OFS_X": off.dx_m, "FOLL_OFS_Y": off.dy_m,
                      "FOLL_OFS_Z": -off.dalt_m, **extra}
            for name, value in params.items():
                got = st.set_param(f, name, float(value))
                if abs(got - float(value)) > 1e-3:
                    raise RuntimeError(f"vehicle {f}: {name} = {value} not taken ({got})")
        take_off(st, followers, args.alt)
        start_leader(st, leader, items)
        st.wait("the leader at the mission's altitude", lambda: st.rel_alt_m(leader) > args.alt - 0.5, 60.0)
        for f in followers:
            if st.set_mode(f, FOLLOW) != 0:
                raise RuntimeError(f"vehicle {f}: FOLLOW refused: {st.texts[-4:]}")
        st.wait("the leader's NAV_LAND", lambda: on_mission_item(st, leader, land_seq), args.timeout)
        for f in followers:
            st.set_mode(f, LAND)
        st.wait("every vehicle landed and disarmed",
                lambda: not any(st.armed(s) for s in [leader, *followers]), 90.0)
    errors, spans = measure(args, sc, [tlog])
    return Result("ArduCopter FOLLOW", errors, fwd.rate_hz(), len(spans),
                  note="example's FOLL_*" + "".join(f", {k}={v:g}" for k, v in extra.items()))


def set_table(text: str, table: str, body: dict[str, str], replace: bool = False) -> str:
    """The TOML ``text`` with ``[table]``'s keys set to ``body`` (TOML values as written); with
    ``replace`` the table holds only those. The table is added at the end if absent."""
    lines = text.splitlines()
    head = next((k for k, ln in enumerate(lines) if ln.strip() == f"[{table}]"), None)
    if head is None:
        return text.rstrip("\n") + f"\n\n[{table}]\n" + "".join(f"{k} = {v}\n" for k, v in body.items())
    end = next((k for k in range(head + 1, len(lines)) if re.match(r"\s*\[", lines[k])), len(lines))
    keep = [] if replace else [ln for ln in lines[head + 1:end]
                               if not any(re.match(rf"\s*{re.escape(k)}\s*=", ln) for k in body)]
    table_lines = [lines[head], *[f"{k} = {v}" for k, v in body.items()], *keep, ""]
    return "\n".join([*lines[:head], *table_lines, *lines[end:]]) + "\n"


def flown_config(args: argparse.Namespace, out: Path) -> Path:
    """The config both methods fly: ``--config`` with its shape's kind ``--shape`` (default a V: both
    followers behind the leader; paper.toml's (5, 5) slot sits on the inside of the square's right
    turns, in the leader's way: FOLLOW flew it within 1.4 m of the leader, skein's guard holds)."""
    text = args.config.read_text()
    if args.shape != "config":
        text = set_table(text, "formation.shape", {"kind": f'"{args.shape}"'})
    out.write_text(text)
    return out


def skein_config(args: argparse.Namespace, out: Path) -> Path:
    """The flown config with ``[trajectory] kind = "external"`` alone and the law's speed limit above
    the leader's (paper.toml's 3 m/s could not keep up with a 5 m/s leader)."""
    text = set_table(args.flown.read_text(), "trajectory", {"kind": '"external"'}, replace=True)
    out.write_text(set_table(text, "formation.law", {"max_speed_m_s": repr(float(args.skein_max_speed))}))
    return out


def fly_skein(args: argparse.Namespace, sc: Scenario, run_dir: Path) -> Result | str:
    config = skein_config(args, run_dir / "external.toml")
    try:
        load_scenario(config)
    except (ValueError, KeyError, SystemExit):
        return "not available (kind = external not on main)"
    leader, followers = sc.fleet.leader.sysid, [v.sysid for v in sc.fleet.followers]
    _, items, _ = mission(sc, args)
    before = run_dir / "before.tlog"
    with sitl_fleet(args, sc, run_dir) as port:
        with Station(port, before) as st:   # the other ground station: the mission, then it leaves the link
            boot(st, [leader, *followers])
            start_leader(st, leader, items)
        cmd = [*gcs_command(), "--headless", "--config", str(config), "--listen", f"udpin:127.0.0.1:{port}",
               "--speedup", f"{args.speedup:g}", "--log-dir", str(run_dir / "gcs")]
        cmd += ["--duration", f"{args.duration:g}"]
        with (run_dir / "gcs.log").open("w") as out:
            rc = subprocess.run(["nice", "-n", "10", *cmd], stdout=out, stderr=subprocess.STDOUT, cwd=REPO,
                                timeout=args.timeout, check=False).returncode
    tlog = run_dir / "gcs" / "flight.tlog"
    if not tlog.exists():
        return f"FAILED: gcs exit {rc}, no tlog (see {run_dir / 'gcs.log'})"
    errors, spans = measure(args, sc, [before, tlog])
    heard = read_run(tlog, int(sc.gcs.get("sysid", 255)), plane_of(sc))[0][leader].t
    rate = follow_legs.rate_hz(heard, spans[0][0], spans[-1][1]) if spans else follow_legs.rate_hz(heard)
    return Result("skein", errors, rate, len(spans), note=f"gcs exit {rc}")


def keep_autopilot_logs(run_dir: Path, keep: Path | None) -> None:
    """With --keep: each ArduCopter's DataFlash logs (its FOLL/FOL2 estimate of the leader) copied
    beside the tlogs before run-ardupilot removes its working directories."""
    if keep is None:
        return
    for console in re.findall(r"console: (\S+)/console.log", (run_dir / "sitl.log").read_text()):
        src = Path(console) / "logs"
        if src.is_dir():
            shutil.copytree(src, run_dir / "autopilot" / Path(console).name, dirs_exist_ok=True)


def homes(sc: Scenario) -> list[str]:
    return [f"{v.home_ne_m[0]:g},{v.home_ne_m[1]:g}" for v in sorted(sc.fleet.vehicles, key=lambda v: v.sysid)]


def plane_of(sc: Scenario) -> LocalTangentPlane:
    f = sc.fleet
    return LocalTangentPlane(f.origin_lat_deg, f.origin_lon_deg, f.origin_alt_m)


def measure(args: argparse.Namespace, sc: Scenario,
            tlogs: list[Path]) -> tuple[list[FollowerError], list[tuple[float, float]]]:
    """Slot errors over the straight legs, from the tlogs of the run (in order; the leader's track
    joined across them, the followers' from any)."""
    gcs = int(sc.gcs.get("sysid", 255))
    runs = [read_run(t, gcs, plane_of(sc)) for t in tlogs]
    tracks, yaws = follow_legs.join([r[0] for r in runs]), follow_legs.join_yaws([r[1] for r in runs])
    leader = sc.fleet.leader.sysid
    lh = sc.fleet.leader.home_ne_m
    corners = follow_legs.square_corners(lh, args.leg, args.laps)
    times = follow_legs.corner_times(tracks[leader], corners, args.alt)
    spans = follow_legs.straight_spans(times, args.skip_legs, args.after_corner, args.before_corner)
    followers = [v.sysid for v in sc.fleet.followers if v.sysid in tracks]
    return slot_errors(tracks, yaws, leader, sc.offsets, followers,
                       lambda t: any(a <= t <= b for a, b in spans)), spans


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", choices=("follow", "skein"), default=["follow", "skein"])
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "paper.toml", help="homes, slots, origin, law")
    ap.add_argument("--shape", default="v", help="[formation.shape] kind both methods fly ('config': the config's)")
    ap.add_argument("--sitl", type=Path, default=SHARED_SITL, help="directory with run-ardupilot")
    ap.add_argument("--speedup", type=float, default=1.0, help="ArduCopter SITL --speedup (and the gcs's)")
    ap.add_argument("--alt", type=float, default=10.0, help="mission altitude above home, m")
    ap.add_argument("--leg", type=float, default=40.0, help="square's side, m")
    ap.add_argument("--speed", type=float, default=5.0, help="DO_CHANGE_SPEED, m/s")
    ap.add_argument("--laps", type=int, default=3)
    ap.add_argument("--hover", type=float, default=15.0, help="s the leader hovers after its take-off")
    ap.add_argument("--skip-legs", type=int, default=4, help="legs not measured (the form-up)")
    ap.add_argument("--after-corner", type=float, default=4.0, help="s after a corner not measured")
    ap.add_argument("--before-corner", type=float, default=1.0, help="s before a corner not measured")
    ap.add_argument("--follow-hz", type=float, default=STREAM_HZ,
                    help="FOLLOW: the leader's GLOBAL_POSITION_INT forwarded at most this often (0: all)")
    ap.add_argument("--follow", action="append", type=parse_params, metavar="NAME=VALUE,...",
                    help="FOLLOW: one run with these parameters beside the example's (repeatable; \"\": the example "
                         f"alone; default: {' and '.join(repr(v) for v in FOLLOW_RUNS)})")
    ap.add_argument("--skein-max-speed", type=float, default=10.0,
                    help="skein: [formation.law] max_speed_m_s (m/s; default FOLLOW's limit, ArduCopter's WPNAV_SPEED)")
    ap.add_argument("--duration", type=float, default=900.0,
                    help="skein: gcs --duration, s (the leader's landing ends the flight before)")
    ap.add_argument("--timeout", type=float, default=600.0, help="wall s for the mission")
    ap.add_argument("--keep", type=Path, help="keep the runs' directories under this directory")
    return ap


def run(args: argparse.Namespace, out: Callable[[str], None] = print) -> list[Result | tuple[str, str]]:
    """Every run asked (a fresh fleet each): a Result, or (run name, why there is none)."""
    args.follow = args.follow or [parse_params(v) for v in FOLLOW_RUNS]
    results: list[Result | tuple[str, str]] = []
    with tempfile.TemporaryDirectory(prefix="bench_follow") as tmp:
        base = args.keep or Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        args.flown = flown_config(args, base / "flown.toml")
        sc = load_scenario(args.flown)
        slots = (f"{s}: ({o.dx_m:g}, {o.dy_m:g}, {o.dalt_m:g})" for s, o in sorted(sc.offsets.items()))
        out(f"slots (forward, right, up m): {', '.join(slots)}")
        runs = [(f"follow{k}", p) for k, p in enumerate(args.follow)] if "follow" in args.methods else []
        runs += [("skein", {})] if "skein" in args.methods else []
        for name, extra in runs:
            run_dir = base / name
            run_dir.mkdir(parents=True, exist_ok=True)
            try:
                r = fly_skein(args, sc, run_dir) if name == "skein" else fly_follow(args, sc, run_dir, extra)
            except (RuntimeError, AssertionError, subprocess.TimeoutExpired) as exc:
                r = f"FAILED: {exc}"
            results.append(r if isinstance(r, Result) else (name, r))
            out(f"[{name}] done, load {os.getloadavg()[0]:.2f}")
    return results


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a kill stops the fleets too (the finally blocks)
    if not (args.sitl / "run-ardupilot").exists():
        ap.error(f"--sitl {args.sitl}: no run-ardupilot there")
    print(f"bench_follow: {' '.join(sys.argv)}\nload {os.getloadavg()[0]:.2f}; square {args.leg:g} m x "
          f"{args.laps} laps at {args.speed:g} m/s, {args.alt:g} m up; straight legs after the first {args.skip_legs}, "
          f"{args.after_corner:g} s after / {args.before_corner:g} s before each corner", flush=True)
    results = run(args, out=lambda s: print(s, flush=True))
    print(f"\n{'method':<18} {'sysid':>5} {'RMS m':>7} {'max m':>7} {'alt RMS':>7} {'samples':>7} {'legs':>4} "
          f"{'leader Hz':>9}  notes")
    for r in results:
        if not isinstance(r, Result):
            print(f"{'skein' if r[0] == 'skein' else 'ArduCopter FOLLOW'}: {r[1]}")
            continue
        for e in r.errors:
            print(f"{r.method:<18} {e.sysid:>5} {e.rms_m:>7.3f} {e.max_m:>7.3f} {e.rms_alt_m:>7.3f} {e.n:>7} "
                  f"{r.legs:>4} {r.rate_hz:>9.1f}  {r.note}")
        if not r.errors:
            print(f"{r.method:<18} no samples on the straight legs ({r.note})")
    print("RMS/max: horizontal distance from the slot (tlog, the positions the vehicles reported; the leader "
          "interpolated, its yaw rotating the slot); leader Hz: its GLOBAL_POSITION_INT as the followers' controller "
          "got it (FOLLOW: forwarded by this station; skein: heard by the gcs). "
          f"Load at the end {os.getloadavg()[0]:.2f}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
