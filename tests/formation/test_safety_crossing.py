"""The crossing scenario offline (configs/crossing12.toml): twelve vehicles line abreast whose
followers take off on the mirror side of their slots, so the form-up crosses the whole line
through itself. With the safety filter no pair comes within safety_radius_m (true states) and
the mission completes; with it off, the same flight ends in the separation guard's hold."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from formation.offline import OfflineError, OfflineResult, simulate
from formation.scenario import load_scenario

CROSSING = Path(__file__).resolve().parents[2] / "configs" / "crossing12.toml"


def min_separation_m(r: OfflineResult) -> float:
    """The smallest 3-D distance between two vehicles' true positions over the recorded flight."""
    v = r.vehicles
    worst = np.inf
    for a, b in itertools.combinations(sorted(v), 2):
        n = min(len(v[a].t_s), len(v[b].t_s))
        d = np.sqrt((v[a].n_m[:n] - v[b].n_m[:n]) ** 2 + (v[a].e_m[:n] - v[b].e_m[:n]) ** 2
                    + (v[a].d_m[:n] - v[b].d_m[:n]) ** 2)
        worst = min(worst, float(d.min()))
    return worst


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
