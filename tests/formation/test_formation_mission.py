"""The mission machine alone: synthetic observations in, typed effects out (no MAVLink, no sim)."""

from __future__ import annotations

from formation.mission import (
    AUTOMATIC,
    OPERATOR,
    TRANSITIONS,
    Arm,
    Command,
    CommandResult,
    FailureKind,
    FleetObs,
    LandedState,
    LockFrame,
    Mission,
    MissionPlan,
    Notice,
    NoticeKind,
    Phase,
    Pose,
    Reply,
    ReplyKind,
    Setpoint,
    Tick,
    VehicleObs,
)
from formation.mission import actions as act
from formation.mission.effects import SetpointFrame
from formation.mission.phases import Trigger
from formation.mission.text import FAILURE_TEXT, NOTICE_TEXT
from formation.shapes import Offset

PLAN = MissionPlan(leader=1, followers=(2, 3), offsets={2: Offset(-4, 4), 3: Offset(-4, -4)},
                   takeoff_alt_m={1: 5.0, 2: 5.0, 3: 5.0}, takeoff_delay_s={1: 0.0, 2: 0.0, 3: 0.0}, duration_s=10.0)


HOME_E_M = {1: 0.0, 2: 4.0, 3: -4.0}  # each follower 4 m in front of its slot: nobody's path crosses another's


def vehicle(sysid: int, now_s: float, **kw: object) -> VehicleObs:
    base = VehicleObs(sysid, heard=True, connected=True, mode_name="GUIDED", velocity_mode_name="GUIDED",
                      landed_state=LandedState.ON_GROUND, relative_alt_m=0.0, last_heartbeat_s=now_s,
                      position_rx_s=now_s, pose=Pose(0.0, HOME_E_M[sysid], 0.0, 0, 0, 0, 0.0, 0.0))
    return base._replace(**kw)  # type: ignore[arg-type]


def fleet(now_s: float, **per: dict[str, object]) -> FleetObs:
    return FleetObs({s: vehicle(s, now_s, **per.get(f"v{s}", {})) for s in (1, 2, 3)})


def commands(effects: list[object]) -> list[Command]:
    return [e for e in effects if isinstance(e, Command)]


def accept_all(m: Mission, effects: list[object], now_s: float) -> list[object]:
    out: list[object] = []
    for c in commands(effects):
        out += m.handle(CommandResult(c.cmd_id, c.sysid, c.action, True, "CMD"), now_s)
    return out


def test_from_ground_to_formation_the_effects_are_typed_and_in_order() -> None:
    m = Mission(PLAN, AUTOMATIC)
    out = m.handle(Tick(fleet(0.0)), 0.0)
    assert [n.data["phase"] for n in out if isinstance(n, Notice) and n.kind is NoticeKind.PHASE] == [
        "connect", "preflight"]
    out = m.handle(Tick(fleet(0.05)), 0.05)
    assert any(isinstance(e, LockFrame) for e in out) and m.phase is Phase.ARM
    assert [(c.sysid, c.action) for c in commands(out)] == [(s, act.TAKEOFF_MODE) for s in (1, 2, 3)]
    accept_all(m, out, 0.1)
    out = m.handle(Tick(fleet(0.1)), 0.1)
    assert [(c.sysid, c.action) for c in commands(out)] == [(s, act.ARM) for s in (1, 2, 3)]
    accept_all(m, out, 0.15)
    armed = {"armed": True}
    out = m.handle(Tick(fleet(0.15, v1=armed, v2=armed, v3=armed)), 0.15)
    # ARM again right before each take-off (a vehicle may have auto-disarmed during a long stagger).
    assert m.phase is Phase.TAKEOFF and [c.action for c in commands(out)] == [act.ARM] * 3
    accept_all(m, out, 0.17)
    out = m.handle(Tick(fleet(0.17, v1=armed, v2=armed, v3=armed)), 0.17)
    assert [c.action for c in commands(out)] == [act.takeoff(5.0)] * 3
    assert not any(isinstance(e, Setpoint) for e in out)
    accept_all(m, out, 0.2)
    up = {"armed": True, "landed_state": LandedState.IN_AIR, "relative_alt_m": 5.0}
    out = m.handle(Tick(fleet(0.2, v1=up, v2=up, v3=up)), 0.2)
    assert m.phase is Phase.FORM_UP
    out = m.handle(Tick(fleet(0.25, v1=up, v2=up, v3=up)), 0.25)
    sps = [e for e in out if isinstance(e, Setpoint)]
    assert [(s.sysid, s.frame) for s in sps] == [(1, SetpointFrame.NED), (2, SetpointFrame.BODY),
                                                 (3, SetpointFrame.BODY)]


def test_a_take_off_refused_because_the_vehicle_auto_disarmed_arms_it_again_first() -> None:
    """Its take-off lost on a bad link, a vehicle auto-disarms on the ground (DISARM_DELAY); the
    retries are refused (FAILED, not armed): the retry must arm it again, not ask for ever."""
    m = Mission(PLAN, AUTOMATIC)
    armed = {"armed": True}
    t = 0.0
    while m.phase is not Phase.TAKEOFF:
        out = m.handle(Tick(fleet(t, v1=armed, v2=armed, v3=armed) if m.phase is Phase.ARM else fleet(t)), t)
        accept_all(m, out, t)
        t += 0.05
    out = []
    while not any(c.action.kind is act.ActionKind.TAKEOFF for c in commands(out)):
        out = m.handle(Tick(fleet(t, v1=armed, v2=armed, v3=armed)), t)
        accept_all(m, [e for e in out if isinstance(e, Command) and e.action == act.ARM], t)
        t += 0.05
    take = next(c for c in commands(out) if c.sysid == 1 and c.action.kind is act.ActionKind.TAKEOFF)
    accept_all(m, [c for c in commands(out) if c.sysid != 1], t)
    # vehicle 1 has disarmed by itself; its take-off comes back refused
    m.handle(CommandResult(take.cmd_id, 1, take.action, False, "MAV_CMD_NAV_TAKEOFF", "MAV_RESULT_FAILED", 4,
                           retryable=True), t)
    v1: dict[str, object] = {}  # disarmed
    sent = []
    for _ in range(60):  # 3 s: past the 1 s backoff
        t += 0.05
        out = m.handle(Tick(fleet(t, v1=v1, v2=armed, v3=armed)), t)
        sent += [c.action for c in commands(out) if c.sysid == 1]
        if any(c.sysid == 1 and c.action == act.ARM for c in commands(out)):
            accept_all(m, [c for c in commands(out) if c.sysid == 1], t)
            v1 = armed  # its HEARTBEAT says armed a little later
    assert sent == [act.ARM, act.takeoff(5.0)], sent
    assert m.phase is Phase.TAKEOFF


def flying(policy=AUTOMATIC) -> tuple[Mission, dict[str, object]]:
    m = Mission(PLAN, policy)
    up = {"armed": True, "landed_state": LandedState.IN_AIR, "relative_alt_m": 5.0, "in_velocity_control": True}
    t = 0.0
    for _ in range(12):
        # On the ground until the mission has armed and sent the take-off (a fleet already flying
        # at the first look would be taken over as it is instead).
        state = up if m.phase in (Phase.TAKEOFF, Phase.FORM_UP, Phase.FLY) else (
            {"armed": True} if m.phase is Phase.ARM else {})
        out = m.handle(Tick(fleet(t, v1=state, v2=state, v3=state)), t)
        t += 0.05
        accept_all(m, out, t)
        if policy is OPERATOR and m.phase is Phase.READY:
            accept_all(m, m.handle(Arm(request_id=0), t), t)
    return m, up


def test_a_lost_leader_holds_the_followers_and_stops_them_at_once() -> None:
    m, up = flying()
    assert m.phase in (Phase.FORM_UP, Phase.FLY), m.phase
    t = 1.0
    out = m.handle(Tick(fleet(t, v1={**up, "connected": False}, v2=up, v3=up)), t)
    assert m.phase is Phase.FAILED
    f = m.result.failure
    assert f.kind is FailureKind.LINK_LOST and f.sysid == 1 and f.uncommanded == (1,)
    assert [(e.sysid, e.vx_m_s, e.vy_m_s) for e in out if isinstance(e, Setpoint)] == [(2, 0.0, 0.0), (3, 0.0, 0.0)]
    assert [(c.sysid, c.action) for c in commands(out)] == [(2, act.HOLD), (3, act.HOLD)]
    failed = [e for e in out if isinstance(e, Notice) and e.kind is NoticeKind.FAILED]
    assert len(failed) == 1 and failed[0].failure is f
    accept_all(m, out, t + 0.05)
    assert m.finished


def test_a_refused_command_is_a_typed_failure_naming_the_command() -> None:
    m = Mission(PLAN, AUTOMATIC)
    m.handle(Tick(fleet(0.0)), 0.0)
    out = m.handle(Tick(fleet(0.05)), 0.05)
    c = commands(out)[1]
    m.handle(CommandResult(c.cmd_id, c.sysid, c.action, False, "MAV_CMD_DO_SET_MODE", "MAV_RESULT_DENIED", 2), 0.1)
    m.handle(Tick(fleet(0.1)), 0.1)
    assert m.phase is Phase.FAILED
    f = m.result.failure
    assert f.kind is FailureKind.COMMAND_FAILED and f.sysid == 2
    assert (f.data.command, f.data.detail, f.data.result) == ("MAV_CMD_DO_SET_MODE", "MAV_RESULT_DENIED", 2)


def test_operator_requests_get_exactly_one_reply() -> None:
    m = Mission(PLAN, OPERATOR)
    m.handle(Tick(fleet(0.0)), 0.0)
    m.handle(Tick(fleet(0.05)), 0.05)
    assert m.phase is Phase.READY
    out = m.handle(Arm(request_id=7), 0.05)
    assert m.phase is Phase.ARM and not [e for e in out if isinstance(e, Reply)]  # answered when armed
    out = accept_all(m, out, 0.1)
    out += accept_all(m, m.handle(Tick(fleet(0.1)), 0.1), 0.15)
    armed = {"armed": True}
    out += m.handle(Tick(fleet(0.15, v1=armed, v2=armed, v3=armed)), 0.15)
    replies = [e for e in out if isinstance(e, Reply)]
    assert replies == [Reply(7, True, ReplyKind.DONE, {"request": "arm", "n": 3})] and m.phase is Phase.ARMED


def test_the_table_and_the_texts_cover_everything() -> None:
    for (phase, trigger), target in TRANSITIONS.items():
        assert isinstance(phase, Phase) and isinstance(trigger, Trigger), (phase, trigger, target)
    assert set(FAILURE_TEXT) == set(FailureKind) and set(NOTICE_TEXT) == set(NoticeKind)
    # A failure can happen in every phase but the two final ones.
    assert {p for (p, t) in TRANSITIONS if t is Trigger.FAILURE} == set(Phase) - {Phase.FAILED, Phase.DONE}


def test_two_vehicles_too_close_hold_the_fleet_and_close_slots_are_refused() -> None:
    from formation.mission import SetOffsets

    m, up = flying()
    assert m.phase in (Phase.FORM_UP, Phase.FLY)
    near = {**up, "pose": Pose(0.0, 1.0, -5.0, 0, 0, 0, 0.0, 0.0)}  # follower 3 1 m from the leader
    out = m.handle(Tick(fleet(1.0, v1={**up, "pose": Pose(0.0, 0.0, -5.0, 0, 0, 0, 0.0, 0.0)}, v2=up, v3=near)), 1.0)
    assert m.phase is Phase.FAILED and m.result.failure.kind is FailureKind.TOO_CLOSE
    assert {m.result.failure.sysid, m.result.failure.data.other} == {1, 3}
    assert m.result.failure.data.distance_m == 1.0 and any(isinstance(e, Setpoint) for e in out)
    m2 = Mission(PLAN, OPERATOR)
    out = m2.handle(SetOffsets({2: Offset(-4, 4), 3: Offset(-4, 4.5)}, request_id=3), 0.0)
    (reply,) = [e for e in out if isinstance(e, Reply)]
    assert not reply.ok and reply.kind is ReplyKind.BAD_SLOTS and "0.50 m apart" in reply.data["problem"]
    out = m2.handle(SetOffsets({2: Offset(-4, 4), 3: Offset(float("nan"), 1)}, request_id=4), 0.0)
    assert "not finite" in next(e for e in out if isinstance(e, Reply)).data["problem"]


def test_a_land_asked_for_while_the_fleet_is_still_on_the_ground_taking_off_lands_every_armed_vehicle() -> None:
    """Seen in CI: the operator's land came 0.8 s after NAV_TAKEOFF, while the vehicles were armed
    and still on the ground; they got no LAND, climbed to 5 m and hovered for the land timeout."""
    from formation.mission import Land

    m = Mission(PLAN, AUTOMATIC)
    armed = {"armed": True}
    t = 0.0
    out: list[object] = []
    while not any(c.action.kind is act.ActionKind.TAKEOFF for c in commands(out)):
        out = m.handle(Tick(fleet(t, v1=armed, v2=armed, v3=armed) if m.phase is not Phase.PREFLIGHT
                            else fleet(t)), t)
        accept_all(m, out, t)
        t += 0.05
    out = m.handle(Land(request_id=7), t)
    out += m.handle(Tick(fleet(t, v1=armed, v2=armed, v3=armed)), t)
    lands = [c for c in commands(out) if c.action == act.LAND]
    assert m.phase is Phase.LAND and sorted(c.sysid for c in lands) == [1, 2, 3]
    t += 0.05
    m.handle(Tick(fleet(t, v1=armed, v2=armed, v3=armed)), t)   # all on the ground, LAND not yet taken
    assert m.phase is Phase.LAND
    accept_all(m, lands, t)
    t += 0.05
    m.handle(Tick(fleet(t)), t)                                  # landed: disarmed
    assert m.phase is Phase.DONE


def test_after_a_failover_the_lost_leader_can_still_be_commanded_by_the_operator() -> None:
    """The roster shrinks after a failover; the configured fleet does not: the operator must
    still be able to land (or take over) the vehicle the formation went on without."""
    from dataclasses import replace

    from formation.mission import VehicleCommands

    plan = replace(PLAN, successors=(2, 3))
    m = Mission(plan, AUTOMATIC)
    up = {"armed": True, "landed_state": LandedState.IN_AIR, "relative_alt_m": 5.0, "in_velocity_control": True}
    t = 0.0
    while m.phase is not Phase.FORM_UP and t < 5.0:
        state = up if m.phase in (Phase.TAKEOFF, Phase.FORM_UP, Phase.FLY) else (
            {"armed": True} if m.phase is Phase.ARM else {})
        accept_all(m, m.handle(Tick(fleet(t, v1=state, v2=state, v3=state)), t), t)
        t += 0.05
    assert m.phase is Phase.FORM_UP
    t += 0.05
    out_of_it = {**up, "in_velocity_control": False}  # its pilot took it over (LOITER, say)
    out = m.handle(Tick(fleet(t, v1=out_of_it, v2=up, v3=up)), t)
    assert any(isinstance(e, Notice) and e.kind is NoticeKind.LEADER_CHANGED for e in out)
    assert m.roster.leader == 2 and m.roster.lost == (1,) and m.plan.sysids == (1, 2, 3)
    t += 0.05
    out = m.handle(VehicleCommands((1,), (act.LAND,), take_over=False, request_id=9), t)
    assert [(c.sysid, c.action) for c in commands(out)] == [(1, act.LAND)]
    assert not [e for e in out if isinstance(e, Reply)]  # answered once the LAND is accepted
    out = accept_all(m, out, t)
    out += m.handle(Tick(fleet(t, v1=out_of_it, v2=up, v3=up)), t)
    (reply,) = [e for e in out if isinstance(e, Reply)]
    assert reply.request_id == 9 and reply.ok
