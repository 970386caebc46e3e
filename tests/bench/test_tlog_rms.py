"""tests/bench/tlog_rms.py measures against the slots in force at each sample: a synthetic run
(a tlog written with pymavlink, the run's start.json, ticks.f64 and run.json) of
configs/shapes7.toml whose followers sit exactly on the line's slots, then on the V's from the
moment the gcs took its first shape change, then, after a slots_assigned event, on that
assignment. Measured with the schedule the error is nil; against the first shape alone it is
metres."""

from __future__ import annotations

import json
import math
import os
import struct
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from formation.geodesy import LocalTangentPlane
from formation.scenario import load_scenario
from formation.shapes import Offset, offsets_for
from tests.bench import tlog_rms

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "configs" / "shapes7.toml"
T0_UNIX = 1_800_000_000.0
SPEEDUP = 2.0
FIRST_TICK_S = 0.6  # the mission's clock starts at its first tick (ticks.f64's first entry)
CHANGE_S, ASSIGN_S, END_S = 20.0, 40.0, 60.0  # run.json's clock (since the first tick)


def _unix(t_s: float) -> float:
    return T0_UNIX + (FIRST_TICK_S + t_s) / SPEEDUP


def _write_run(run: Path, swapped: dict[int, Offset]) -> None:
    sc = load_scenario(str(CONFIG))
    fleet = sc.fleet
    plane = LocalTangentPlane(fleet.origin_lat_deg, fleet.origin_lon_deg, fleet.origin_alt_m)
    followers = [v.sysid for v in fleet.followers]
    v_slots = dict(zip(followers, offsets_for(sc.formation.changes[0].shape, len(followers)), strict=True))
    alt = fleet.takeoff_alt_m
    links = {s: mav.MAVLink(None, srcSystem=s, srcComponent=1) for s in [fleet.leader.sysid, *followers]}
    with (run / "flight.tlog").open("wb") as out:
        for k in range(int(END_S * 5)):  # 5 Hz of run time; the leader still at the origin, nose north
            t_s = k / 5.0
            for s, link in links.items():
                slots = sc.offsets if t_s < CHANGE_S else v_slots if t_s < ASSIGN_S else swapped
                north, east = (0.0, 0.0) if s == fleet.leader.sysid else (slots[s].dx_m, slots[s].dy_m)
                lat, lon, amsl = plane.to_geodetic(north, east, -alt)
                boot_ms = int(t_s / SPEEDUP * 1000) + 1000
                msgs = [mav.MAVLink_global_position_int_message(boot_ms, round(lat * 1e7), round(lon * 1e7),
                                                                 round(amsl * 1e3), round(alt * 1e3), 0, 0, 0, 0)]
                if s == fleet.leader.sysid:
                    msgs.append(mav.MAVLink_attitude_message(boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
                for m in msgs:
                    out.write(struct.pack(">Q", int(_unix(t_s) * 1e6)) + m.pack(link))
    (run / "start.json").write_text(json.dumps({"t0_unix_s": T0_UNIX, "speedup": SPEEDUP, "operator": False,
                                                "duration_s": 60.0, "gcs_sysid": 255}))
    (run / "ticks.f64").write_bytes(struct.pack("<2d", FIRST_TICK_S, FIRST_TICK_S + 0.05))
    slots = {str(s): [o.dx_m, o.dy_m, o.dalt_m] for s, o in swapped.items()}
    events = [{"t_s": 0.0, "kind": "phase", "severity": 6, "sysid": None, "text": "phase connect"},
              {"t_s": CHANGE_S, "kind": "shape_changed", "severity": 6, "sysid": None, "text": "shape change 1"},
              {"t_s": ASSIGN_S, "kind": "slots_assigned", "severity": 6, "sysid": None, "text": "slots",
               "assignment": {"cause": "operator", "slots": slots, "moved": [], "cost_m2": 0.0,
                              "given_cost_m2": 0.0}}]
    (run / "run.json").write_text(json.dumps({"events": events}))


def test_the_error_is_taken_from_the_slot_in_force_at_each_sample(tmp_path):
    sc = load_scenario(str(CONFIG))
    followers = [v.sysid for v in sc.fleet.followers]
    v_slots = dict(zip(followers, offsets_for(sc.formation.changes[0].shape, len(followers)), strict=True))
    swapped = {**v_slots, followers[0]: v_slots[followers[1]], followers[1]: v_slots[followers[0]]}
    _write_run(tmp_path, swapped)
    tlog = tmp_path / "flight.tlog"
    rows, t0, t1 = tlog_rms.follower_errors(str(CONFIG), tlog, settle_s=0.0, speedup=SPEEDUP)
    assert len(rows) == len(followers) and t1 - t0 > 25.0
    assert max(r.max_m for r in rows) < 0.05  # on every slot it was asked for, when it was asked
    # The same samples against the first shape's slots throughout: metres off after the change.
    plane_tracks, yaws, _, _ = tlog_rms.read_run(tlog, 255, LocalTangentPlane(
        sc.fleet.origin_lat_deg, sc.fleet.origin_lon_deg, sc.fleet.origin_alt_m))
    fixed = tlog_rms.slot_errors(plane_tracks, yaws, sc.fleet.leader.sysid, sc.offsets, followers,
                                 lambda t: t0 <= t <= t1)
    assert max(r.rms_m for r in fixed) > 3.0
    # The schedule itself: the first shape, the change's at its event, the assignment at its own.
    schedule = tlog_rms.slot_schedule(sc, tmp_path)
    assert schedule.at(_unix(CHANGE_S) - 0.01) == dict(sc.offsets)
    assert schedule.at(_unix(CHANGE_S) + 0.01) == v_slots
    assert schedule.at(_unix(ASSIGN_S) + 0.01)[followers[0]] == v_slots[followers[1]]
    assert math.isclose(schedule.later[0][0], _unix(CHANGE_S))


def test_a_config_with_changes_needs_the_runs_times(tmp_path):
    with pytest.raises(SystemExit, match=r"run\.json: missing"):
        tlog_rms.slot_schedule(load_scenario(str(CONFIG)), tmp_path)
