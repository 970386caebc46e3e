"""The mission machine, table-driven (h11's style): every (phase, trigger) pair of the transition
table under both policies, every operator request in every phase, and failover, readmit and
reacquire on synthetic observations. No sockets, no MAVLink: events in, typed effects out."""

from __future__ import annotations

from dataclasses import replace

import pytest

from formation.mission import (
    AUTOMATIC,
    OPERATOR,
    TRANSITIONS,
    Arm,
    Command,
    CommandResult,
    FailureKind,
    FleetObs,
    Hold,
    Interrupt,
    Land,
    LandedState,
    Mission,
    MissionPlan,
    Notice,
    NoticeKind,
    Phase,
    Pose,
    Readmit,
    Reply,
    ReplyKind,
    StartFormation,
    Takeoff,
    Tick,
    VehicleExited,
    VehicleObs,
)
from formation.mission import actions as act
from formation.mission.context import Entry, Go
from formation.mission.effects import Failure
from formation.mission.failures import VehicleExited as VehicleExitedData
from formation.mission.machine import UNITS
from formation.mission.phases import STAY, Decision, Trigger
from formation.mission.text import describe, reply_text
from formation.shapes import Offset

PLAN = MissionPlan(leader=1, followers=(2, 3), offsets={2: Offset(-4, 4), 3: Offset(-4, -4)},
                   takeoff_alt_m={1: 5.0, 2: 5.0, 3: 5.0}, takeoff_delay_s={1: 0.0, 2: 0.0, 3: 0.0}, duration_s=10.0)
POLICIES = [AUTOMATIC, OPERATOR]
EXITED = Failure(FailureKind.VEHICLE_EXITED, 3, VehicleExitedData(1))
GROUND = frozenset({Phase.CONNECT, Phase.PREFLIGHT, Phase.READY, Phase.ARM, Phase.ARMED, Phase.DONE})


def vehicle(sysid: int, now_s: float, *, flying: bool) -> VehicleObs:
    pose = Pose(-4.0 * (sysid > 1), 4.0 * (sysid == 2) - 4.0 * (sysid == 3), -5.0 if flying else 0.0,
                0, 0, 0, 0.0, 0.0)
    return VehicleObs(sysid, heard=True, connected=True, armed=flying, mode_name="GUIDED",
                      in_velocity_control=flying, velocity_mode_name="GUIDED",
                      landed_state=LandedState.IN_AIR if flying else LandedState.ON_GROUND,
                      relative_alt_m=5.0 if flying else 0.0, last_heartbeat_s=now_s, position_rx_s=now_s, pose=pose)


def fleet(now_s: float, *, flying: bool, **per: dict[str, object]) -> FleetObs:
    return FleetObs({s: vehicle(s, now_s, flying=flying)._replace(**per.get(f"v{s}", {}))  # type: ignore[arg-type]
                     for s in (1, 2, 3)})


def resolved(phase: Phase, trigger: Trigger, policy) -> Phase:
    """The phase the table and the policy say ``trigger`` leads to from ``phase`` (itself: stays)."""
    target = TRANSITIONS.get((phase, trigger), STAY)
    if isinstance(target, Decision):
        target = policy.decisions[target]
    return phase if target is STAY else target


def at(phase: Phase, policy, *, flying: bool | None = None) -> Mission:
    """A mission put in ``phase`` (its unit made as a transition would make it), seeing a fleet on
    the ground or flying as that phase would."""
    m = Mission(PLAN, policy)
    flying = phase not in GROUND if flying is None else flying
    m.handle(Tick(fleet(0.0, flying=flying)), 0.0)  # connect
    m._enter(phase, Entry(failure=EXITED), 0.0)
    if phase is Phase.FLY:
        m.flight.formation_start_s = m.flight.fly_start_s = 0.0  # as form-up would have left it
    m._out.clear()
    return m


@pytest.mark.parametrize("policy", POLICIES, ids=lambda p: p.name)
@pytest.mark.parametrize(("phase", "trigger"), sorted(TRANSITIONS, key=lambda k: (k[0].value, k[1].value)),
                         ids=lambda v: v.value)
def test_every_transition_of_the_table_enters_its_phase_with_its_unit(phase, trigger, policy):
    m = at(phase, policy)
    entry = Entry(failure=EXITED)
    assert m.go(Go(trigger, entry), 1.0)
    want = resolved(phase, trigger, policy)
    assert m.phase is want and type(m.unit) is UNITS[want] if want is not phase else m.phase is phase
    # The phase notice says it, and the new phase's unit ticks on the next observations.
    out = m.handle(Tick(fleet(1.05, flying=phase not in GROUND)), 1.05)
    phases = [e.data["phase"] for e in out if isinstance(e, Notice) and e.kind is NoticeKind.PHASE]
    assert phases[:1] == ([want.value] if want is not phase else phases[:1])


@pytest.mark.parametrize("policy", POLICIES, ids=lambda p: p.name)
@pytest.mark.parametrize("phase", list(Phase), ids=lambda p: p.value)
def test_a_pair_not_in_the_table_is_no_transition(phase, policy):
    m = at(phase, policy)
    for trigger in Trigger:
        if (phase, trigger) not in TRANSITIONS:
            assert not m.go(Go(trigger), 1.0) and m.phase is phase


REQUESTS = {
    Trigger.REQ_ARM: lambda rid: Arm(request_id=rid),
    Trigger.REQ_TAKEOFF: lambda rid: Takeoff(request_id=rid),
    Trigger.REQ_START: lambda rid: StartFormation(request_id=rid),
    Trigger.REQ_HOLD: lambda rid: Hold(request_id=rid),
    Trigger.REQ_LAND: lambda rid: Land(request_id=rid),
}


@pytest.mark.parametrize("policy", POLICIES, ids=lambda p: p.name)
@pytest.mark.parametrize("phase", list(Phase), ids=lambda p: p.value)
@pytest.mark.parametrize("trigger", list(REQUESTS), ids=lambda t: t.value)
def test_every_request_in_every_phase_is_taken_as_the_table_says_or_refused_with_one_typed_reply(
        trigger, phase, policy):
    m = at(phase, policy)
    out = m.handle(REQUESTS[trigger](7), 1.0)
    replies = [e for e in out if isinstance(e, Reply)]
    refused = [r for r in replies if not r.ok]
    taken = policy.takes(trigger, phase) and (phase, trigger) in TRANSITIONS
    if trigger in (Trigger.REQ_ARM, Trigger.REQ_TAKEOFF) and phase in (Phase.CONNECT, Phase.PREFLIGHT):
        taken = False  # not ready yet: refused with what it waits for
        if policy.takes(trigger, phase):
            assert refused and refused[0].kind is ReplyKind.NOT_READY
    if trigger in (Trigger.REQ_ARM, Trigger.REQ_TAKEOFF) and phase is Phase.FAILED and policy.takes(trigger, phase):
        taken = False  # a failed mission with vehicles in the air: land them first
        assert refused and refused[0].kind is ReplyKind.FAILED_AIRBORNE
    already = (trigger is Trigger.REQ_ARM and phase in (Phase.ARM, Phase.ARMED) and policy.takes(trigger, phase))
    if already:
        assert [r.kind for r in replies] == [ReplyKind.ALREADY] and m.phase is phase
        return
    if taken:
        assert not refused, [reply_text(r) for r in refused]
        assert m.phase is resolved(phase, trigger, policy)
    else:
        assert len(refused) == 1 and m.phase is phase, (replies, m.phase)
        assert reply_text(refused[0])  # every refusal renders
        if not policy.takes(trigger, phase):
            assert refused[0].kind is ReplyKind.AUTOMATIC
    # Exactly one reply in all: now, or once what it started completes (or the mission fails).
    later: list[object] = []
    t = 1.0
    for _ in range(3):
        t += 0.05
        later += m.handle(Tick(fleet(t, flying=phase not in GROUND)), t)
        for c in [e for e in later if isinstance(e, Command)]:
            later += m.handle(CommandResult(c.cmd_id, c.sysid, c.action, True, "CMD"), t)
    assert len(replies) + len([e for e in later if isinstance(e, Reply) and e.request_id == 7]) <= 1


@pytest.mark.parametrize("policy", POLICIES, ids=lambda p: p.name)
@pytest.mark.parametrize("phase", list(Phase), ids=lambda p: p.value)
def test_a_vehicle_process_exiting_fails_every_phase_but_the_final_ones(phase, policy):
    m = at(phase, policy)
    m.result = None if phase not in (Phase.FAILED, Phase.DONE) else m.result
    m.handle(VehicleExited(2, -9), 1.0)
    assert m.phase is resolved(phase, Trigger.FAILURE, policy)
    if phase not in (Phase.FAILED, Phase.DONE):
        assert m.result.failure.kind is FailureKind.VEHICLE_EXITED and m.result.failure.sysid == 2


@pytest.mark.parametrize("policy", POLICIES, ids=lambda p: p.name)
@pytest.mark.parametrize("phase", list(Phase), ids=lambda p: p.value)
def test_an_interrupt_lands_or_stops_as_the_table_says(phase, policy):
    m = at(phase, policy)
    out = m.handle(Interrupt(), 1.0)
    assert m.interrupted and m.phase is resolved(phase, Trigger.INTERRUPT, policy)
    if m.phase is Phase.LAND and phase is not Phase.LAND:
        assert any(isinstance(e, Notice) and e.kind is NoticeKind.INTERRUPTED for e in out)
        assert {c.action for c in out if isinstance(c, Command)} <= {act.LAND}
    for e in out:
        if isinstance(e, Notice):
            assert describe(e)


# -- failover, readmit, reacquire -----------------------------------------------------------------------
def flying_mission(plan: MissionPlan, policy=AUTOMATIC) -> tuple[Mission, float]:
    """Through the whole start (arm, take off) to form-up, on synthetic observations."""
    m = Mission(plan, policy)
    t = 0.0
    while m.phase is not Phase.FORM_UP and t < 5.0:
        up = m.phase in (Phase.TAKEOFF, Phase.FORM_UP)
        obs = fleet(t, flying=up) if up or m.phase is not Phase.ARM else fleet(
            t, flying=False, v1={"armed": True}, v2={"armed": True}, v3={"armed": True})
        for c in [e for e in m.handle(Tick(obs), t) if isinstance(e, Command)]:
            m.handle(CommandResult(c.cmd_id, c.sysid, c.action, True, "CMD"), t)
        t += 0.05
    assert m.phase is Phase.FORM_UP
    return m, t


def test_failover_the_successor_leads_the_slots_are_recomputed_and_the_lost_leader_stays_in_the_fleet():
    m, t = flying_mission(replace(PLAN, successors=(2, 3)))
    out = m.handle(Tick(fleet(t, flying=True, v1={"connected": False})), t)
    (changed,) = [e for e in out if isinstance(e, Notice) and e.kind is NoticeKind.LEADER_CHANGED]
    assert changed.data["old"] == 1 and changed.data["new"] == 2
    assert changed.data["failure"].kind is FailureKind.LINK_LOST
    assert m.phase is Phase.FORM_UP and m.roster.leader == 2 and m.roster.followers == (3,)
    assert m.roster.lost == (1,) and m.plan.leader == 1 and m.plan.followers == (2, 3)  # the plan is untouched
    assert set(m.roster.offsets) == {3}
    # Everyone still in the formation stops while the slots change; then the law runs around vehicle 2.
    assert {e.sysid for e in out if hasattr(e, "vx_m_s")} == {2, 3}
    out = m.handle(Tick(fleet(t + 0.05, flying=True, v1={"connected": False})), t + 0.05)
    assert {e.sysid for e in out if hasattr(e, "vx_m_s")} == {2, 3} and m.phase is Phase.FORM_UP


def test_without_a_successor_that_can_lead_the_fleet_holds():
    m, t = flying_mission(replace(PLAN, successors=(2,)))
    m.handle(Tick(fleet(t, flying=True, v1={"connected": False}, v2={"in_velocity_control": False})), t)
    assert m.phase is Phase.FAILED and m.result.failure.kind is FailureKind.LINK_LOST


def test_a_dropped_follower_is_readmitted_to_its_old_slot_once_it_is_back():
    m, t = flying_mission(replace(PLAN, drop_lost_followers=True))
    out = m.handle(Tick(fleet(t, flying=True, v3={"connected": False})), t)
    assert any(isinstance(e, Notice) and e.kind is NoticeKind.FOLLOWER_DROPPED and e.sysid == 3 for e in out)
    assert m.phase is Phase.FORM_UP and m.roster.followers == (2,) and m.roster.lost == (3,)
    t += 0.05
    (r,) = [e for e in m.handle(Readmit(3, request_id=5), t) if isinstance(e, Reply)]
    assert not r.ok and r.kind is ReplyKind.LINK_LOST  # still silent
    (r,) = [e for e in m.handle(Readmit(2, request_id=6), t) if isinstance(e, Reply)]
    assert not r.ok and r.kind is ReplyKind.IN_FORMATION
    m.handle(Tick(fleet(t, flying=True)), t)  # 3 is heard again
    (r,) = [e for e in m.handle(Readmit(3, request_id=7), t) if isinstance(e, Reply)]
    assert r.ok and r.kind is ReplyKind.READMITTED and r.data["slot"] == (-4, -4)
    assert m.roster.followers == (2, 3) and m.roster.lost == ()


@pytest.mark.parametrize("policy", POLICIES, ids=lambda p: p.name)
@pytest.mark.parametrize(("reacquire", "automatic_phase"), [("hold", Phase.HOLD), ("land", Phase.LAND),
                                                            ("formation", Phase.FORM_UP)])
def test_a_fleet_found_flying_is_taken_over_as_it_is(reacquire, automatic_phase, policy):
    m = Mission(replace(PLAN, reacquire=reacquire), policy)
    out = m.handle(Tick(fleet(0.0, flying=True)), 0.0)
    out += m.handle(Tick(fleet(0.05, flying=True)), 0.05)
    (found,) = [e for e in out if isinstance(e, Notice) and e.kind is NoticeKind.REACQUIRED]
    want = automatic_phase if policy is AUTOMATIC else Phase.AIRBORNE
    assert m.phase is want and found.data["then"] is want and found.data["airborne"] == [1, 2, 3]
    sent = {c.action.kind for c in out if isinstance(c, Command)}
    assert not sent & {act.ActionKind.ARM, act.ActionKind.TAKEOFF, act.ActionKind.TAKEOFF_MODE}
    if want is Phase.LAND:
        assert sent == {act.ActionKind.LAND}
    if want is Phase.FORM_UP:
        assert not sent  # nobody is braked on the way to the formation
