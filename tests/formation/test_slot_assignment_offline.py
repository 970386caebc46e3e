"""Slot assignment in the mission, offline: followers that took off on the mirror side of their
slots form up without crossing under ``assign_slots = "optimal"`` (the run's minimum separation
stays near the spacing) and cross under ``"fixed"`` (the separation guard holds the fleet);
every assignment is a typed notice with the slots, who moved and the costs."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from formation.mission.effects import AssignCause, NoticeKind
from formation.offline import OfflineError, offline_report, simulate
from formation.report import write_reports
from formation.scenario import scenario_from_mapping
from formation.separation import separation_of
from formation.shapes import Offset

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _mirrored(assign_slots: str, **formation):
    """configs/line7.toml with each follower's home on the far side of the leader from its slot
    (slot (0, 5) from (0, -4), slot (0, -5) from (0, 4), ...)."""
    data = tomllib.loads((CONFIGS / "line7.toml").read_text())
    for v in data["fleet"]["vehicles"]:
        v["home_ne_m"] = [v["home_ne_m"][0], -v["home_ne_m"][1]]
    data["formation"].update(assign_slots=assign_slots, **formation)
    return scenario_from_mapping(data, "<line7 mirrored>")


def _separation(r):
    t = r.vehicles[1].t_s
    assert all(len(v.t_s) == len(t) for v in r.vehicles.values())
    return separation_of(t, {s: (v.n_m, v.e_m, v.d_m) for s, v in r.vehicles.items()}, 2.0)


def test_optimal_assignment_forms_the_mirrored_fleet_up_without_crossing(tmp_path):
    r = simulate(_mirrored("optimal"), duration_s=25.0, land=False)
    assert r.mission is not None and r.mission.fly_start_s is not None
    sep = _separation(r)
    # Homes 4 m apart, slots 5 m: nobody crosses anybody, so the fleet never closes in below ~4 m.
    assert sep.min_m >= 3.5 and sep.inside == (), sep
    notices = [e.notice for e in r.events if e.notice.kind is NoticeKind.SLOTS_ASSIGNED]
    assert len(notices) == 1 and notices[0].data["cause"] is AssignCause.FORM_UP
    d = notices[0].data
    # Each follower takes the mirror of its configured slot: 2 <-> 3, 4 <-> 5, 6 <-> 7.
    assert d["slots"] == {2: (0.0, -5.0, 0.0), 3: (0.0, 5.0, 0.0), 4: (0.0, -10.0, 0.0), 5: (0.0, 10.0, 0.0),
                          6: (0.0, -15.0, 0.0), 7: (0.0, 15.0, 0.0)}
    assert d["moved"] == [2, 3, 4, 5, 6, 7]
    assert d["cost_m2"] == pytest.approx(2 * (1.0 + 4.0 + 9.0), abs=1.0)  # 1, 2, 3 m off on each side
    assert d["given_cost_m2"] > 10 * d["cost_m2"]
    assert r.mission.roster.offsets[2] == Offset(0.0, -5.0, 0.0)
    # run.json has it, typed.
    write_reports(offline_report(r), tmp_path, plots=False)
    run = json.loads((tmp_path / "run.json").read_text())
    (e,) = [e for e in run["events"] if e["kind"] == "slots_assigned"]
    assert e["assignment"]["cause"] == "form_up" and e["assignment"]["slots"]["2"] == [0.0, -5.0, 0.0]
    assert e["assignment"]["moved"] == [2, 3, 4, 5, 6, 7] and e["text"].startswith("slots assigned (form-up")


def test_fixed_assignment_sends_the_mirrored_fleet_across_and_the_guard_holds_it():
    with pytest.raises(OfflineError, match=r"vehicles \d and \d .* apart .*min_separation_m 1.5"):
        simulate(_mirrored("fixed", safety_filter=False), duration_s=25.0, land=False)


def test_fixed_assignment_without_the_guard_crosses_within_the_radius():
    r = simulate(_mirrored("fixed", safety_filter=False, min_separation_m=0.0), duration_s=10.0, land=False)
    sep = _separation(r)
    assert sep.min_m < 1.5 and sep.inside, sep
    assert not [e for e in r.events if e.notice.kind is NoticeKind.SLOTS_ASSIGNED]
