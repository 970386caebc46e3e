"""The crossing scenario offline (configs/crossing12.toml): twelve vehicles line abreast whose
followers take off on the mirror side of their slots, so the form-up crosses the whole line
through itself; then a V, then a column, every follower keeping its configured slot
(assign_slots = "fixed"). With the safety filter no pair comes within safety_radius_m (true
states) and the mission completes; with it off, the same flight ends in the separation guard's hold."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from formation.mission.effects import NoticeKind
from formation.offline import OfflineError, OfflineResult, offline_report, simulate
from formation.scenario import load_scenario
from formation.separation import separation_of

CROSSING = Path(__file__).resolve().parents[2] / "configs" / "crossing12.toml"


def min_separation_m(r: OfflineResult, radius_m: float = 2.0) -> float:
    """The smallest 3-D distance between two airborne vehicles' true positions over the recorded
    flight (formation.separation, as run.json reports it)."""
    v = r.vehicles
    n = min(len(s.t_s) for s in v.values())  # recorded in lockstep: the same times
    t = next(iter(v.values())).t_s[:n]
    return separation_of(t, {s: (x.n_m[:n], x.e_m[:n], x.d_m[:n]) for s, x in v.items()}, radius_m).min_m


def test_the_crossing_flies_through_with_the_filter():
    sc = load_scenario(CROSSING)
    assert sc.formation.safety_filter and len(sc.fleet.vehicles) == 12
    r = simulate(sc)
    assert r.mission.result is not None and r.mission.result.ok
    assert min_separation_m(r) >= sc.formation.safety_radius_m
    changed = [e.notice.data["shape"] for e in r.events if e.notice.kind is NoticeKind.SHAPE_CHANGED]
    assert changed == ["v", "column"], changed
    counts = r.mission.safety.interventions
    assert set(counts) == {v.sysid for v in sc.fleet.vehicles} and min(counts.values()) > 0
    reported = offline_report(r).extras["safety_filter"]  # run.json's extras.safety_filter
    assert reported["interventions"] == {str(s): n for s, n in sorted(counts.items())}


def test_without_the_filter_the_same_crossing_ends_in_the_separation_hold():
    sc = load_scenario(CROSSING)
    sc = replace(sc, formation=replace(sc.formation, safety_filter=False))
    with pytest.raises(OfflineError, match=r"vehicles \d+ and \d+ .* apart .*min_separation_m 1\.5.*the fleet holds"):
        simulate(sc)


def test_a_follower_limited_to_1_m_s_crossing_the_others_is_gone_round():
    """Vehicle 12 (slot at one end of the line, home at the other: it crosses the whole line)
    flies at most 1 m/s (SIM_SPEED_MAX, its own params: the gcs does not know); the law asks it
    for 3 m/s. The filter stops counting on it once it has not flown its setpoints for 2 s, and
    the others go round it: no pair within the radius, the mission completes (a slow form-up)."""
    sc = load_scenario(CROSSING)
    vehicles = tuple(replace(v, params={"SIM_SPEED_MAX": 1.0}) if v.sysid == 12 else v for v in sc.fleet.vehicles)
    sc = replace(sc, fleet=replace(sc.fleet, vehicles=vehicles))
    r = simulate(sc)
    assert r.mission.result is not None and r.mission.result.ok
    assert min_separation_m(r) >= sc.formation.safety_radius_m
    assert r.fly_start_s is not None and r.fly_start_s - r.formation_start_s > 40.0  # it did fly slowly
