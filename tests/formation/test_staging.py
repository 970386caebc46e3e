"""Group take-off and landing without conflicts (formation.mission.staging): the pure rules against
analytic cases, the land phase's turns on synthetic observations, and a fleet whose homes are 2 m
apart (a safety radius of 3 m) flown offline: in the air, no pair closer than the radius during the
take-off and the landing, and never closer than their homes are."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from formation.mission import Command, CommandResult, Phase, Tick
from formation.mission import Land as LandRequest
from formation.mission import actions as act
from formation.mission.observation import LandedState
from formation.mission.staging import clear_to_land, clear_to_return, layer_released, takeoff_layers
from formation.offline import simulate
from formation.scenario import scenario_from_mapping
from tests.formation.test_mission_table import PLAN, fleet, flying_mission


def test_close_homes_get_layers_far_ones_share_layer_zero() -> None:
    homes = {1: (0.0, 0.0), 2: (0.0, 2.0), 3: (0.0, 4.0), 4: (0.0, 6.0), 5: (50.0, 0.0)}
    assert takeoff_layers(homes, 3.0) == {1: 0, 2: 1, 3: 0, 4: 1, 5: 0}
    assert takeoff_layers(homes, 2.0) == {1: 0, 2: 0, 3: 0, 4: 0, 5: 0}  # 2 m apart is not closer than 2 m
    assert takeoff_layers({1: (0.0, 0.0), 2: (0.0, 1.0), 3: (1.0, 0.0)}, 3.0) == {1: 0, 2: 1, 3: 2}
    layers = {1: 0, 2: 1, 3: 2}
    assert layer_released(2, layers, {}, 3.0) and not layer_released(1, layers, {3: 2.0}, 3.0)
    assert layer_released(1, layers, {3: 3.5}, 3.0) and not layer_released(0, layers, {3: 3.5, 2: None}, 3.0)


def test_nobody_descends_onto_a_lower_vehicle() -> None:
    where = {1: (0.0, 0.0, -5.0), 2: (0.0, 1.0, -9.0), 3: (10.0, 0.0, -9.0), 4: (0.0, 2.5, -5.2)}
    assert clear_to_land(1, where, 2.0)          # lowest in its column
    assert not clear_to_land(2, where, 2.0)      # 1 is below it, 1 m aside
    assert clear_to_land(3, where, 2.0)          # nobody near
    assert clear_to_land(4, where, 2.0)          # 2.5 m from 1, and at its level (side by side)
    assert not clear_to_land(4, where | {5: (0.0, 3.0, -3.0)}, 2.0)


def test_a_way_home_must_keep_the_radius_from_the_others_and_their_ways() -> None:
    where = {1: (0.0, 0.0, -6.0), 2: (0.0, 10.0, -6.0), 3: (20.0, 5.0, -6.0)}
    # 1 goes home to (0, 10)'s side: its leg passes vehicle 2 hovering there.
    assert not clear_to_return(1, where, (0.0, 12.0), {}, 2.0)
    assert clear_to_return(1, where, (-5.0, 0.0), {}, 2.0)
    # 3's leg crosses the leg of 2 already returning (from (0, 10) to (10, 0)).
    assert not clear_to_return(3, where, (0.0, 5.0), {2: ((0.0, 10.0), (10.0, 0.0))}, 2.0)
    assert clear_to_return(3, where, (25.0, 5.0), {2: ((0.0, 10.0), (10.0, 0.0))}, 2.0)


def _commands(out: list) -> list[Command]:
    return [e for e in out if isinstance(e, Command)]


def test_the_land_phase_lands_a_column_lowest_first_and_the_others_hold() -> None:
    m, t = flying_mission(replace(PLAN, safety_radius_m=2.0))
    # Vehicle 3 hovers 1 m aside and 3 m above vehicle 1 (stacked slots): it waits for 1.
    above = {"pose": fleet(t, flying=True)[1].pose._replace(e_m=1.0, d_m=-8.0)}
    m.handle(Tick(fleet(t, flying=True, v3=above)), t)
    out = m.handle(LandRequest(request_id=1), t)
    assert m.phase is Phase.LAND
    sent = {c.sysid: c.action.kind for c in _commands(out)}
    assert sent == {1: act.ActionKind.LAND, 2: act.ActionKind.LAND, 3: act.ActionKind.HOLD}, sent
    for c in _commands(out):
        m.handle(CommandResult(c.cmd_id, c.sysid, c.action, True, "CMD"), t)
    out = m.handle(Tick(fleet(t + 0.05, flying=True, v3=above)), t + 0.05)
    assert not any(c.sysid == 3 and c.action.kind is act.ActionKind.LAND for c in _commands(out))
    down = {"armed": False, "landed_state": LandedState.ON_GROUND}
    out = m.handle(Tick(fleet(t + 0.1, flying=True, v1=down, v3=above)), t + 0.1)
    assert [c.action.kind for c in _commands(out) if c.sysid == 3] == [act.ActionKind.LAND]
    # Without the filter (the paper's common start) everyone lands at once, as before.
    m, t = flying_mission(replace(PLAN, safety_filter=False))
    m.handle(Tick(fleet(t, flying=True, v3=above)), t)
    out = m.handle(LandRequest(request_id=1), t)
    assert {c.sysid: c.action.kind for c in _commands(out)} == {s: act.ActionKind.LAND for s in (1, 2, 3)}


def _scenario(*, staged: bool) -> dict:
    homes = [(0.0, 0.0), (0.0, 2.0), (0.0, 4.0), (0.0, 6.0)]
    return {
        "gcs": {"duration_s": 3.0},
        "fleet": {"takeoff_alt_m": 5.0, "vehicles": [
            {"sysid": i + 1, "role": "leader" if i == 0 else "follower", "home_ne_m": list(h)}
            for i, h in enumerate(homes)]},
        "formation": {"safety_radius_m": 3.0, "safety_filter": staged, "form_up_timeout_s": 60.0,
                      "law": {"switching": "sat", "kf": [1.0, 1.0, 1.0], "gain_L": [1.0, 1.0, 0.5],
                              "max_speed_m_s": 3.0},  # gcs/default.toml's (tuned on the closed loop)
                      # the slots keep the layers (form-up only moves east) and 2.5 m apart, closer than
                      # the radius: the higher ones land after those below them
                      "shape": {"kind": "explicit", "offsets": [[0.0, 2.5, 3.0], [0.0, 5.0, 0.0], [0.0, 7.5, 3.0]]}},
        "trajectory": {"kind": "line", "start_ned_m": [0.0, 0.0, -5.0], "speed_m_s": 0.2},
    }


def _windows(r) -> dict[str, tuple[float, float]]:
    """Phase name → (start, end) in the vehicles' time."""
    starts = [(e.t_s, e.notice.data["phase"]) for e in r.events if e.notice.kind.value == "phase"]
    return {p: (t0, t1) for (t0, p), (t1, _) in itertools.pairwise([*starts, (1e9, "")])}


def _min_in_air(r, t0: float, t1: float) -> tuple[float, float]:
    """(least 3-D distance of a pair both in the air, least of any pair) between t0 and t1."""
    in_air, anyhow = math.inf, math.inf
    for a, b in itertools.combinations(sorted(r.vehicles), 2):
        va, vb = r.vehicles[a], r.vehicles[b]
        k = (va.t_s >= t0) & (va.t_s <= t1)
        pa = np.stack([va.n_m[k], va.e_m[k], va.d_m[k]], axis=1)
        pb = np.stack([vb.n_m[k], vb.e_m[k], vb.d_m[k]], axis=1)
        dist = np.linalg.norm(pa - pb, axis=1)
        up = (pa[:, 2] < -0.3) & (pb[:, 2] < -0.3)
        anyhow = min(anyhow, float(dist.min()))
        if up.any():
            in_air = min(in_air, float(dist[up].min()))
    return in_air, anyhow


def test_homes_2_m_apart_take_off_and_land_a_radius_apart_offline() -> None:
    r = simulate(scenario_from_mapping(_scenario(staged=True), "staged.toml"), record_landing=True)
    assert r.mission is not None and r.mission.result is not None and r.mission.result.ok, r.mission.result
    w = _windows(r)
    texts = [e.notice for e in r.events if e.notice.kind.value == "staged"]
    assert texts and texts[0].data["layers"] == {1: 0, 2: 1, 3: 0, 4: 1}
    # The layers' altitudes as the take-off ended: 5 m and 8 m.
    for s, alt in ((1, 5.0), (2, 8.0), (3, 5.0), (4, 8.0)):
        v = r.vehicles[s]
        assert -v.d_m[np.searchsorted(v.t_s, w["form_up"][0])] == pytest.approx(alt, abs=0.3)
    in_air, anyhow = _min_in_air(r, *w["takeoff"])
    assert in_air >= 3.0 - 0.1 and anyhow >= 2.0 - 0.05, (in_air, anyhow)  # on the ground: their homes' 2 m
    in_air, anyhow = _min_in_air(r, *w["land"])
    # Landed where they hovered: at their slots 2.5 m apart, each within the form-up tolerance (0.3 m).
    assert in_air >= 3.0 - 0.1 and anyhow >= 2.5 - 2 * 0.3, (in_air, anyhow)
    staged = [n.data for n in texts if n.data["what"] == "land"]
    assert staged == [{"what": "land", "waiting": [2, 4]}], staged


def test_without_staging_the_same_take_off_has_pairs_inside_the_radius() -> None:
    r = simulate(scenario_from_mapping(_scenario(staged=False), "unstaged.toml"))
    in_air, _ = _min_in_air(r, *_windows(r)["takeoff"])
    assert in_air < 2.2, in_air  # side by side, their homes' 2 m apart: inside the 3 m radius


def test_a_fleet_rtl_goes_in_turns_where_ways_home_cross() -> None:
    m, t = flying_mission(replace(PLAN, safety_radius_m=2.0))
    assert m.homes == {1: (0.0, 0.0), 2: (-4.0, 4.0), 3: (-4.0, -4.0)}
    p = fleet(t, flying=True)[1].pose
    # 2 hovers at (0, -6) with its home at (-4, 4), 3 at (0, 6) with its home at (-4, -4): their ways cross.
    swapped = {"v2": {"pose": p._replace(n_m=0.0, e_m=-6.0)}, "v3": {"pose": p._replace(n_m=0.0, e_m=6.0)}}
    m.handle(Tick(fleet(t, flying=True, **swapped)), t)
    out = m.handle(LandRequest(rtl=True, request_id=1), t)
    assert m.phase is Phase.LAND
    assert {c.sysid: c.action.kind for c in _commands(out)} == {
        1: act.ActionKind.RTL, 2: act.ActionKind.RTL, 3: act.ActionKind.HOLD}
    for c in _commands(out):
        m.handle(CommandResult(c.cmd_id, c.sysid, c.action, True, "CMD"), t)
    out = m.handle(Tick(fleet(t + 0.05, flying=True, **swapped)), t + 0.05)
    assert not any(c.sysid == 3 and c.action.kind is act.ActionKind.RTL for c in _commands(out))
    down = {"armed": False, "landed_state": LandedState.ON_GROUND}
    out = m.handle(Tick(fleet(t + 0.1, flying=True, v2={**swapped["v2"], **down}, v3=swapped["v3"])), t + 0.1)
    assert [c.action.kind for c in _commands(out) if c.sysid == 3] == [act.ActionKind.RTL]
