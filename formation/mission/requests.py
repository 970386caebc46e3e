"""The operator's requests: checked against the policy and the phase, turned into the table's
transitions (or the roster's changes), and answered by exactly one typed ``Reply`` each: at once
when refused or done, or later, when what it started has completed (a ``Waiter``).

Every handler is ``(m, request, now_s) -> None``; none calls another. Holding the fleet (a hold
request, or the operator taking a vehicle over in the formation) is one function, ``hold``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from formation.mission import actions as act
from formation.mission import failures as fd
from formation.mission.commands import Chain, command_failure
from formation.mission.context import Ctx, Entry, Go, HoldOrder, LandOrder, Pause
from formation.mission.effects import (
    AssignCause,
    Failure,
    FailureKind,
    HoldCause,
    LandCause,
    Notice,
    NoticeKind,
    PhaseRefusal,
    Reply,
    ReplyKind,
    Severity,
)
from formation.mission.ending import Hold as Holding
from formation.mission.ending import Land as Landing
from formation.mission.events import (
    Arm,
    Hold,
    Land,
    Nudge,
    Readmit,
    SetOffsets,
    StartFormation,
    Takeoff,
    VehicleCommands,
)
from formation.mission.ground import Arm as Arming
from formation.mission.ground import preflight_problems
from formation.mission.phases import ACTIVE_CONTROL, TRANSITIONS, Phase, Trigger
from formation.mission.slots import current_shape, reassign, set_slots
from formation.mission.stick import on_nudge
from formation.scenario import slot_problem
from formation.shapes import Offset


@dataclass
class Waiter:
    """A request waiting for what it started; ``check`` gives its reply when due."""

    request_id: int
    check: Callable[[], Reply | None]


def answer_waiters(m: Ctx, waiters: list[Waiter]) -> list[Waiter]:
    """Emit the replies that are due; the waiters still waiting."""
    keep = []
    for w in waiters:
        reply = w.check()
        if reply is None:
            keep.append(w)
        else:
            m.emit(reply)
    return keep


def _wait(m: Ctx, waiters: list[Waiter], request_id: int, done: Callable[[], bool], **data: Any) -> None:
    """Reply ``DONE`` with ``data`` to ``request_id`` once ``done()``, or why the mission failed first."""
    if not request_id:
        return

    def check() -> Reply | None:
        if m.phase is Phase.FAILED:
            return Reply(request_id, False, ReplyKind.MISSION_FAILED,
                         {"failure": m.result.failure if m.result else None})
        if done():
            return Reply(request_id, True, ReplyKind.DONE, data)
        return None

    waiters.append(Waiter(request_id, check))


def _wrong_phase(m: Ctx, request_id: int, request: str, why: PhaseRefusal) -> None:
    m.reply(request_id, False, ReplyKind.WRONG_PHASE, request=request, phase=m.phase, why=why)


def _gate(m: Ctx, request: str, trigger: Trigger, request_id: int, *, on_ground: bool = False) -> bool:
    """Refuse a request the policy does not take, or a ground start that is not possible."""
    if not m.policy.takes(trigger, m.phase):
        m.reply(request_id, False, ReplyKind.AUTOMATIC, request=request)
        return False
    if not on_ground:
        return True
    if m.phase in (Phase.CONNECT, Phase.PREFLIGHT):
        missing = [s for s in m.roster.sysids if not m.obs[s].heard]
        m.reply(request_id, False, ReplyKind.NOT_READY, request=request, missing=missing,
                problems={} if missing else preflight_problems(m))
        return False
    if m.phase is Phase.FAILED and not m.all_down():
        m.reply(request_id, False, ReplyKind.FAILED_AIRBORNE, request=request)
        return False
    return True


def hold(m: Ctx, order: HoldOrder, now_s: float) -> None:
    """Hold the fleet (but ``order.exclude``); a formation flight is paused, to resume where it was."""
    pause = None
    if m.phase in ACTIVE_CONTROL:
        pause = Pause(m.flight.traj_time_s(now_s), now_s, flying=m.phase is Phase.FLY)
    m.go(Go(Trigger.REQ_HOLD, Entry(hold=order, pause=pause)), now_s)


def on_arm(m: Ctx, waiters: list[Waiter], ev: Arm, now_s: float) -> None:
    if not _gate(m, "arm", Trigger.REQ_ARM, ev.request_id, on_ground=True):
        return
    if m.phase is Phase.ARMED or (isinstance(m.unit, Arming) and not m.unit.then_takeoff):
        m.reply(ev.request_id, True, ReplyKind.ALREADY, request="arm", phase=m.phase)
        return
    if (m.phase, Trigger.REQ_ARM) not in TRANSITIONS:
        _wrong_phase(m, ev.request_id, "arm", PhaseRefusal.NOT_ON_GROUND)
        return
    m.go(Go(Trigger.REQ_ARM), now_s)
    _wait(m, waiters, ev.request_id, lambda: m.phase is not Phase.ARM, request="arm", n=len(m.roster.sysids))


def on_takeoff(m: Ctx, waiters: list[Waiter], ev: Takeoff, now_s: float) -> None:
    if not _gate(m, "takeoff", Trigger.REQ_TAKEOFF, ev.request_id, on_ground=True):
        return
    if (m.phase, Trigger.REQ_TAKEOFF) not in TRANSITIONS:
        _wrong_phase(m, ev.request_id, "takeoff", PhaseRefusal.NOT_ON_GROUND)
        return
    alts: Mapping[int, float] = (dict(m.plan.takeoff_alt_m) if ev.alt_m is None
                                 else dict.fromkeys(m.roster.sysids, ev.alt_m))
    if isinstance(m.unit, Arming):  # arming already: take off once armed (the table stays)
        m.unit.then_takeoff, m.unit.takeoff_alt_m = True, alts
    m.go(Go(Trigger.REQ_TAKEOFF, Entry(takeoff_alt_m=alts, then_takeoff=True)), now_s)
    _wait(m, waiters, ev.request_id,
          lambda: (m.phase is Phase.TAKEOFF and m.commands.all_done()) or m.phase is Phase.AIRBORNE,
          request="takeoff", n=len(m.roster.sysids), alt_m=sorted(set(alts.values())))


def on_start(m: Ctx, waiters: list[Waiter], ev: StartFormation, now_s: float) -> None:
    if not _gate(m, "start_formation", Trigger.REQ_START, ev.request_id):
        return
    if m.phase in ACTIVE_CONTROL:
        _wrong_phase(m, ev.request_id, "start_formation", PhaseRefusal.FLYING_FORMATION)
        return
    if (m.phase, Trigger.REQ_START) not in TRANSITIONS:
        _wrong_phase(m, ev.request_id, "start_formation", PhaseRefusal.NOT_AIRBORNE)
        return
    down = [s for s in m.roster.sysids if m.obs[s].is_down]
    if down:
        m.reply(ev.request_id, False, ReplyKind.VEHICLES_DOWN, request="start_formation", sysids=down)
        return
    pause = m.unit.paused if isinstance(m.unit, Holding) else None
    m.go(Go(Trigger.REQ_START, Entry(pause=pause)), now_s)
    m.reply(ev.request_id, True, ReplyKind.FORMATION_STARTED, resumed=pause is not None,
            followers=len(m.roster.followers), leader=m.roster.leader)


def on_hold(m: Ctx, waiters: list[Waiter], ev: Hold, now_s: float) -> None:
    if not _gate(m, "hold", Trigger.REQ_HOLD, ev.request_id):
        return
    if (m.phase, Trigger.REQ_HOLD) not in TRANSITIONS:
        over = m.phase in (Phase.DONE, Phase.FAILED) and m.policy.finishes
        _wrong_phase(m, ev.request_id, "hold", PhaseRefusal.OVER if over else PhaseRefusal.NOTHING_FLYING)
        return
    hold(m, HoldOrder(HoldCause.OPERATOR), now_s)
    _wait(m, waiters, ev.request_id, m.commands.all_done, request="hold", n=len(m.commands.phase))


def on_land(m: Ctx, waiters: list[Waiter], ev: Land, now_s: float) -> None:
    request = "rtl" if ev.rtl else "land"
    if not _gate(m, request, Trigger.REQ_LAND, ev.request_id):
        return
    if (m.phase, Trigger.REQ_LAND) not in TRANSITIONS:
        _wrong_phase(m, ev.request_id, request, PhaseRefusal.NOTHING_TO_LAND)
        return
    if isinstance(m.unit, Landing) and m.unit.order.rtl == ev.rtl:
        m.reply(ev.request_id, True, ReplyKind.ALREADY, request=request, phase=m.phase)
        return
    why = {"rtl": ev.rtl, "cause": LandCause.OPERATOR}
    cause = None
    if m.policy.finishes:  # the automatic run ends with it
        cause = Failure(FailureKind.OPERATOR_LAND, None, fd.OperatorLand(ev.rtl, LandCause.OPERATOR))
    m.result = None
    m.go(Go(Trigger.REQ_LAND, Entry(land=LandOrder(ev.rtl, cause),
                                    announce=Notice(NoticeKind.LANDING, Severity.INFO, None, why))), now_s)
    _wait(m, waiters, ev.request_id,
          lambda: m.phase is not Phase.LAND or m.commands.all_done(), request=request, n=len(m.roster.sysids))


def on_offsets(m: Ctx, waiters: list[Waiter], ev: SetOffsets, now_s: float) -> None:
    missing = [s for s in m.roster.followers if s not in ev.offsets]
    if missing:
        m.reply(ev.request_id, False, ReplyKind.NO_OFFSETS, missing=missing)
        return
    offsets: dict[int, Offset] = {s: ev.offsets[s] for s in m.roster.followers}
    problem = slot_problem(list(offsets.values()), m.plan.min_separation_m, m.plan.max_offset_m)
    if problem is not None:
        m.reply(ev.request_id, False, ReplyKind.BAD_SLOTS, request="set_shape", problem=problem)
        return
    set_slots(m, offsets, AssignCause.OPERATOR)
    m.reply(ev.request_id, True, ReplyKind.OFFSETS_SET)


def on_readmit(m: Ctx, waiters: list[Waiter], ev: Readmit, now_s: float) -> None:
    s, v, rid = ev.sysid, m.obs[ev.sysid], ev.request_id
    if s in m.roster.sysids:
        m.reply(rid, False, ReplyKind.IN_FORMATION, sysid=s)
    elif s not in m.roster.lost:
        m.reply(rid, False, ReplyKind.NEVER_FLEW, sysid=s)
    elif m.phase not in ACTIVE_CONTROL and m.phase is not Phase.HOLD:
        _wrong_phase(m, rid, "readmit", PhaseRefusal.NOT_IN_FORMATION)
    elif v.autopilot_error is not None:
        m.reply(rid, False, ReplyKind.NO_AUTOPILOT, sysid=s, error=v.autopilot_error)
    elif not v.connected:
        m.reply(rid, False, ReplyKind.LINK_LOST, sysid=s)
    elif v.is_down or v.pose is None:
        m.reply(rid, False, ReplyKind.NOT_FLYING, sysid=s)
    else:
        roster = m.roster.readmitted(s, current_shape(m), m.plan.min_separation_m, m.plan.max_offset_m)
        if isinstance(roster, str):
            m.reply(rid, False, ReplyKind.BAD_SLOTS, request="readmit", sysid=s, problem=roster)
            return
        m.roster = roster
        reassign(m, AssignCause.READMIT)
        m.flight.law_states.pop(s, None)
        if m.phase in ACTIVE_CONTROL:  # (a held formation asks for the mode when it resumes)
            m.flight.velocity_mode_at_s[s] = now_s + v.prestream_s
        slot = m.roster.offsets[s]
        m.notice(NoticeKind.FOLLOWER_READMITTED, s, slot=(slot.dx_m, slot.dy_m), followers=list(roster.followers))
        m.reply(rid, True, ReplyKind.READMITTED, sysid=s, slot=(slot.dx_m, slot.dy_m))


def on_vehicle_commands(m: Ctx, waiters: list[Waiter], ev: VehicleCommands, now_s: float) -> None:
    """Per-vehicle commands: to any configured vehicle (the plan's, not only the roster's: a
    replaced leader or a dropped follower is still the operator's to land)."""
    rid = ev.request_id
    for s in ev.sysids:
        v = m.obs[s]
        if s not in m.plan.sysids:
            m.reply(rid, False, ReplyKind.NOT_IN_FLEET, sysid=s, fleet=m.plan.sysids)
            return
        if not v.heard:
            m.reply(rid, False, ReplyKind.NOT_HEARD, sysid=s)
            return
        if v.autopilot_error is not None:
            m.reply(rid, False, ReplyKind.NO_AUTOPILOT, sysid=s, error=v.autopilot_error)
            return
        if not v.connected:
            m.reply(rid, False, ReplyKind.LINK_LOST, sysid=s)
            return
    alt = ev.takeoff_alt_m
    action = act.takeoff(alt) if alt is not None else ev.actions[-1]
    if ev.take_over and m.phase in ACTIVE_CONTROL:
        hold(m, HoldOrder(HoldCause.TAKEN_OVER, ev.sysids, {"sysids": ev.sysids, "action": action}), now_s)
    chains = m.commands.request(
        ev.sysids, lambda s: ev.actions if alt is None else act.takeoff_steps(alt, armed=m.obs[s].armed),
        m.obs, now_s)
    if rid:
        waiters.append(Waiter(rid, lambda: _vehicle_commands_reply(rid, chains, ev, action)))


def _vehicle_commands_reply(request_id: int, chains: list[Chain], ev: VehicleCommands,
                            action: act.Action) -> Reply | None:
    if not all(c.done or c.failed for c in chains):
        return None
    errors = [command_failure(c.error) for c in chains if c.error is not None]
    if errors:
        return Reply(request_id, False, ReplyKind.COMMAND_FAILED, {"failures": errors})
    return Reply(request_id, True, ReplyKind.DONE, {"request": "vehicle_commands", "sysids": ev.sysids,
                                                    "action": action})


HANDLERS: dict[type, Callable[[Ctx, list[Waiter], Any, float], None]] = {
    Arm: on_arm,
    Takeoff: on_takeoff,
    StartFormation: on_start,
    Hold: on_hold,
    Land: on_land,
    SetOffsets: on_offsets,
    Readmit: on_readmit,
    VehicleCommands: on_vehicle_commands,
    Nudge: on_nudge,
}

__all__ = ["HANDLERS", "Waiter", "answer_waiters", "hold"]
