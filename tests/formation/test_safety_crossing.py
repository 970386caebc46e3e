"""The crossing scenario offline (configs/crossing12.toml): twelve vehicles line abreast whose
followers take off on the mirror side of their slots, so the form-up crosses the whole line
through itself. With the safety filter no pair comes within safety_radius_m (true states) and
the mission completes; with it off, the same flight ends in the separation guard's hold."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from formation.offline import OfflineError, OfflineResult, simulate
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
    counts = r.mission.safety.interventions
    assert set(counts) == {v.sysid for v in sc.fleet.vehicles} and min(counts.values()) > 0


def test_without_the_filter_the_same_crossing_ends_in_the_separation_hold():
    sc = load_scenario(CROSSING)
    sc = replace(sc, formation=replace(sc.formation, safety_filter=False))
    with pytest.raises(OfflineError, match=r"vehicles \d+ and \d+ .* apart .*min_separation_m 1\.5.*the fleet holds"):
        simulate(sc)
