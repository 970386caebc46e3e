"""A vehicle that is already landing keeps landing: a mission that takes over a fleet with vehicles
in LAND or RTL (their GCS failsafe, a pilot, another station) leaves them to finish, commands
nothing to them, watches them until landed and disarmed and counts them landed; and a vehicle
process the shell started that exits is a lost vehicle like any other (failover, empty slot)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from formation.mission import (
    AUTOMATIC,
    OPERATOR,
    Command,
    CommandResult,
    FailureKind,
    Mission,
    Notice,
    NoticeKind,
    Phase,
    Tick,
    VehicleExited,
)
from formation.mission import actions as act
from formation.mission.observation import LandedState
from formation.mission.text import describe
from tests.formation.test_mission_table import PLAN, fleet, flying_mission

LAND = {"in_landing_mode": True, "mode_name": "LAND", "in_velocity_control": False,
        "landed_state": LandedState.LANDING}
RTL = {"in_landing_mode": True, "mode_name": "RTL", "in_velocity_control": False}
DOWN_ARMED = {**LAND, "landed_state": LandedState.ON_GROUND}
DOWN = {**DOWN_ARMED, "armed": False}


def _commands(out: list) -> list[Command]:
    return [e for e in out if isinstance(e, Command)]


def _notices(out: list, kind: NoticeKind) -> list[Notice]:
    return [e for e in out if isinstance(e, Notice) and e.kind is kind]


def test_a_fleet_found_landing_is_left_to_land_and_counted_landed() -> None:
    m = Mission(PLAN, AUTOMATIC)
    out: list = []
    t = 0.0
    for _ in range(2):
        out += m.handle(Tick(fleet(t, flying=True, v1=LAND, v2=LAND, v3=LAND)), t)
        t += 0.05
    (found,) = _notices(out, NoticeKind.REACQUIRED)
    assert found.data["landing"] == {1: "LAND", 2: "LAND", 3: "LAND"}
    assert "left to land by themselves" in describe(found) and "hold" not in describe(found)
    assert m.phase is Phase.LAND and m.left_to_land == {1, 2, 3} and m.uncommanded() == (1, 2, 3)
    for _ in range(40):  # descending, then down but still armed: watched, nothing sent
        out += m.handle(Tick(fleet(t, flying=True, v1=LAND, v2=LAND, v3=LAND)), t)
        t += 0.05
    out += m.handle(Tick(fleet(t, flying=True, v1=DOWN_ARMED, v2=DOWN, v3=DOWN)), t)
    assert m.phase is Phase.LAND and m.result is None  # vehicle 1 has not disarmed yet
    assert not _commands(out)  # no BRAKE, no LAND: nobody is stopped
    t += 0.05
    out = m.handle(Tick(fleet(t, flying=False, v1=DOWN, v2=DOWN, v3=DOWN)), t)
    assert m.phase is Phase.DONE and m.finished and not _commands(out)
    assert m.result is not None and m.result.ok and m.result.landed == 3 and m.result.left_to_land == 3
    (fin,) = _notices(out, NoticeKind.FINISHED)
    assert describe(fin) == "OK: 3 vehicles landed (3 found landing by themselves, watched until down)"


def test_only_the_hovering_vehicles_are_reacquired_the_returning_one_is_left_alone() -> None:
    m = Mission(replace(PLAN, reacquire="hold", hold_timeout_s=1.0), AUTOMATIC)
    out: list = []
    t = 0.0
    for _ in range(2):
        out += m.handle(Tick(fleet(t, flying=True, v3=RTL)), t)
        t += 0.05
    (found,) = _notices(out, NoticeKind.REACQUIRED)
    assert "3 in RTL: left to land by themselves" in describe(found) and "the others taken over" in describe(found)
    assert m.phase is Phase.HOLD and m.uncommanded() == (3,)
    holds = _commands(out)
    assert {c.sysid for c in holds} == {1, 2} and {c.action.kind for c in holds} == {act.ActionKind.HOLD}
    for c in holds:
        m.handle(CommandResult(c.cmd_id, c.sysid, c.action, True, "CMD"), t)
    out = []
    while m.phase is Phase.HOLD and t < 3.0:  # the hold timeout: the plan lands the hovering ones only
        out += m.handle(Tick(fleet(t, flying=True, v3=RTL)), t)
        t += 0.05
    assert m.phase is Phase.LAND
    lands = _commands(out)
    assert {c.sysid for c in lands} == {1, 2} and {c.action.kind for c in lands} == {act.ActionKind.LAND}


def test_formation_is_not_reacquired_with_a_vehicle_landing() -> None:
    m = Mission(replace(PLAN, reacquire="formation"), AUTOMATIC)
    for t in (0.0, 0.05):
        m.handle(Tick(fleet(t, flying=True, v2=LAND)), t)
    assert m.phase is Phase.HOLD and m.left_to_land == {2}


def test_the_operator_sees_a_landing_fleet_airborne_and_nothing_is_sent() -> None:
    m = Mission(PLAN, OPERATOR)
    out = []
    for t in (0.0, 0.05):
        out += m.handle(Tick(fleet(t, flying=True, v1=LAND, v2=RTL, v3=LAND)), t)
    assert m.phase is Phase.AIRBORNE and m.left_to_land == {1, 2, 3} and not _commands(out)


@pytest.mark.parametrize("returncode", [-9, 1])
def test_a_spawned_leader_that_exits_fails_over_to_its_successor(returncode: int) -> None:
    m, t = flying_mission(replace(PLAN, successors=(2, 3)))
    out = m.handle(VehicleExited(1, returncode), t)
    (changed,) = _notices(out, NoticeKind.LEADER_CHANGED)
    assert changed.data["failure"].kind is FailureKind.VEHICLE_EXITED and changed.data["new"] == 2
    assert f"status {returncode}" in describe(changed)
    assert m.phase is Phase.FORM_UP and m.result is None and m.roster.leader == 2 and m.roster.lost == (1,)
    assert not m.handle(VehicleExited(1, returncode), t)  # told again: already out of the formation


def test_a_spawned_follower_that_exits_leaves_its_slot_empty_when_the_plan_says_so() -> None:
    m, t = flying_mission(replace(PLAN, drop_lost_followers=True))
    out = m.handle(VehicleExited(3, -9), t)
    assert _notices(out, NoticeKind.FOLLOWER_DROPPED) and m.result is None and m.roster.followers == (2,)
    m2, t2 = flying_mission(PLAN)
    m2.handle(VehicleExited(3, -9), t2)
    assert m2.phase is Phase.FAILED and m2.result is not None
    assert m2.result.failure is not None and m2.result.failure.kind is FailureKind.VEHICLE_EXITED
