"""Slot assignment in the mission machine (synthetic observations): the operator's set_shape
under "optimal" and "fixed", and the notice's typed data and words."""

from __future__ import annotations

from dataclasses import replace

import pytest

from formation.mission import FleetObs, Notice, NoticeKind, Pose, Reply, SetOffsets, Tick
from formation.mission.effects import AssignCause
from formation.mission.text import describe
from formation.shapes import Offset
from tests.formation.test_formation_mission import PLAN, flying, vehicle


def _swapped_request(plan):
    m, up = flying()
    m.plan = plan
    # The leader at the origin facing north; follower 2 8 m to its right, follower 3 8 m to its left.
    poses = {1: Pose(0.0, 0.0, -5.0, 0, 0, 0, 0.0, 0.0), 2: Pose(0.0, 8.0, -5.0, 0, 0, 0, 0.0, 0.0),
             3: Pose(0.0, -8.0, -5.0, 0, 0, 0, 0.0, 0.0)}
    obs = FleetObs({s: vehicle(s, 1.0, **up, pose=poses[s]) for s in (1, 2, 3)})
    m.handle(Tick(obs), 1.0)
    # The operator gives 2 the left slot and 3 the right one: their paths would cross.
    return m, m.handle(SetOffsets({2: Offset(0.0, -5.0), 3: Offset(0.0, 5.0)}, request_id=5), 1.0)


def test_optimal_gives_the_operators_slots_to_the_followers_nearest_them():
    m, out = _swapped_request(PLAN)
    assert m.roster.offsets[2] == Offset(0.0, 5.0) and m.roster.offsets[3] == Offset(0.0, -5.0)
    (n,) = [e for e in out if isinstance(e, Notice) and e.kind is NoticeKind.SLOTS_ASSIGNED]
    assert n.data["cause"] is AssignCause.OPERATOR and n.data["moved"] == [2, 3]
    assert n.data["slots"] == {2: (0.0, 5.0, 0.0), 3: (0.0, -5.0, 0.0)}
    assert n.data["cost_m2"] == pytest.approx(2 * 9.0) and n.data["given_cost_m2"] == pytest.approx(2 * 169.0)
    text = describe(n)
    assert text.startswith("slots assigned (set_shape, least total squared distance): 2 → (0, 5), 3 → (0, -5)")
    assert "2 of 2 followers" in text and "18 m² instead of 338 m²" in text
    # The OFFSETS notice says the slots flown, after the assignment; the request is answered.
    kinds = [e.kind for e in out if isinstance(e, Notice)]
    assert kinds.index(NoticeKind.SLOTS_ASSIGNED) < kinds.index(NoticeKind.OFFSETS)
    assert next(e for e in out if isinstance(e, Notice) and e.kind is NoticeKind.OFFSETS).data["offsets"] == {
        2: (0.0, 5.0), 3: (0.0, -5.0)}
    assert [e.ok for e in out if isinstance(e, Reply)] == [True]


def test_fixed_flies_the_operators_slots_as_given_and_says_no_assignment():
    m, out = _swapped_request(replace(PLAN, assign_slots="fixed"))
    assert m.roster.offsets[2] == Offset(0.0, -5.0) and m.roster.offsets[3] == Offset(0.0, 5.0)
    assert not [e for e in out if isinstance(e, Notice) and e.kind is NoticeKind.SLOTS_ASSIGNED]


def test_the_words_of_an_assignment_that_keeps_every_slot_and_of_one_that_moves_many():
    keep = Notice(NoticeKind.SLOTS_ASSIGNED, data={"cause": AssignCause.FORM_UP, "slots": {2: (-4.0, 4.0, 0.0)},
                                                   "moved": [], "cost_m2": 32.4, "given_cost_m2": 32.4})
    assert describe(keep) == ("slots assigned (form-up, least total squared distance): every follower keeps its "
                              "slot (32 m²)")
    slots = {s: (0.0, 5.0 * s, 0.0) for s in range(2, 100)}
    many = Notice(NoticeKind.SLOTS_ASSIGNED, data={"cause": AssignCause.FAILOVER, "slots": slots,
                                                   "moved": list(range(2, 22)), "cost_m2": 10.0,
                                                   "given_cost_m2": 900.0})
    text = describe(many)
    assert "(failover," in text and "9 → (0, 45) and 12 more (20 of 98 followers" in text and "10 →" not in text


def test_a_failover_and_a_readmit_assign_the_slots_anew_and_say_so():
    from formation.mission import Readmit
    from tests.formation.test_mission_table import PLAN as TABLE_PLAN
    from tests.formation.test_mission_table import fleet as table_fleet
    from tests.formation.test_mission_table import flying_mission

    m, t = flying_mission(replace(TABLE_PLAN, successors=(2,)))
    out = m.handle(Tick(table_fleet(t, flying=True, v1={"connected": False})), t)
    (n,) = [e for e in out if isinstance(e, Notice) and e.kind is NoticeKind.SLOTS_ASSIGNED]
    assert n.data["cause"] is AssignCause.FAILOVER and set(n.data["slots"]) == {3} == set(m.roster.offsets)

    m, t = flying_mission(replace(TABLE_PLAN, drop_lost_followers=True))
    m.handle(Tick(table_fleet(t, flying=True, v3={"connected": False})), t)
    m.handle(Tick(table_fleet(t + 0.05, flying=True)), t + 0.05)
    out = m.handle(Readmit(3, request_id=7), t + 0.05)
    (n,) = [e for e in out if isinstance(e, Notice) and e.kind is NoticeKind.SLOTS_ASSIGNED]
    assert n.data["cause"] is AssignCause.READMIT and set(n.data["slots"]) == {2, 3}
    (r,) = [e for e in out if isinstance(e, Reply)]
    assert r.ok and r.data["slot"] == (m.roster.offsets[3].dx_m, m.roster.offsets[3].dy_m)
