"""The formation mission as a pure state machine: ``Mission.handle(event, now_s) -> [Effect]``.

Events (``events``) in, effects (``effects``) out; no IO, no clock of its own: ``now_s`` is the
caller's control clock (sim seconds). The phases and every transition between them are in
``phases.TRANSITIONS``; ``policy`` says where the automatic and the operator-driven missions differ.
This module is only the machine: it takes the table's transitions (``go``), makes each phase's unit
on entry (``ground``, ``flying``, ``ending``), and runs one tick in a fixed order:

1. the command book advances (a chain's next command goes out on the tick that saw the previous
   one accepted: feed a tick's command results before the tick itself, as the shells do);
2. supervision that holds in every phase of the table's sets: a lost link (``LINK_CHECKED``), stale
   positions (``ACTIVE_CONTROL``), a failed command of the phase's;
3. the phase's own tick.

Who is where: the configured fleet is ``plan`` (never changed), the formation flying now is
``roster`` (``roster``), the formation flight (clock, trajectory, record) is ``flight``
(``context.Flight``); operator requests are ``requests``; commands are ``commands``.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, ClassVar

from formation.mission import failures as fd
from formation.mission.avoidance import SafetyLog
from formation.mission.commands import Commands, command_failure
from formation.mission.context import Ctx, Entry, Flight, Go, LandOrder, MissionResult, Unit, failed
from formation.mission.datum import Datum, corrected
from formation.mission.effects import Effect, Failure, FailureKind, Notice, NoticeKind, Severity
from formation.mission.ending import Done, Failed, Hold, Land
from formation.mission.events import CommandResult, Event, Interrupt, Tick, VehicleExited
from formation.mission.flying import Fly, FormUp, degrade, formed_up
from formation.mission.ground import Arm, Armed, Connect, Preflight, Ready, Takeoff, Waiting, is_up, preflight_problems
from formation.mission.observation import FleetObs, NotReady
from formation.mission.phases import ACTIVE_CONTROL, LINK_CHECKED, TRANSITIONS, Phase, Trigger
from formation.mission.plan import MissionPlan
from formation.mission.policy import AUTOMATIC, Policy
from formation.mission.record import ControlOutput, FlightRecord
from formation.mission.requests import HANDLERS, Waiter, answer_waiters
from formation.mission.roster import Roster
from formation.mission.supervision import link_lost, position_stale
from formation.trajectory import make_trajectory


class Supervised(enum.Enum):
    FLY_ON = "fly_on"  # a lost follower left its slot empty: the formation flies on, nothing else this tick


UNITS: dict[Phase, Callable[[Ctx, Entry, float], Unit]] = {
    Phase.CONNECT: Connect,
    Phase.PREFLIGHT: Preflight,
    Phase.READY: Ready,
    Phase.ARM: Arm,
    Phase.ARMED: Armed,
    Phase.TAKEOFF: Takeoff,
    Phase.AIRBORNE: Waiting,
    Phase.FORM_UP: FormUp,
    Phase.FLY: Fly,
    Phase.HOLD: Hold,
    Phase.LAND: Land,
    Phase.FAILED: Failed,
    Phase.DONE: Done,
}
"""The unit of each phase: made on entering it, dropped on leaving it."""


@dataclass(eq=False)
class Mission(Ctx):
    plan: MissionPlan
    policy: Policy = AUTOMATIC

    def __post_init__(self) -> None:
        self.phase = Phase.CONNECT
        self.phase_started_s = None
        self.started_s = None
        self.result = None
        self.interrupted = False
        self.left_to_land = frozenset()
        self.homes = {}
        self.obs = FleetObs({})
        self.roster = Roster(self.plan.leader, self.plan.followers, dict(self.plan.offsets), self.plan.successors,
                             external_leader=self.plan.external_leader)
        self.flight = Flight(make_trajectory(self.plan.trajectory), record=FlightRecord(self.plan.followers))
        self._out = []
        self.safety = SafetyLog()
        self.commands = Commands(self._out.append)
        self.datum = Datum(self.plan.datum)
        self.unit: Unit = Unit()  # until the first tick enters CONNECT
        self._waiters: list[Waiter] = []
        self._now_s = float("-inf")

    # -- public -------------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        if not self.policy.finishes or self.result is None:
            return False
        if self.phase is Phase.DONE:
            return True
        if not isinstance(self.unit, Failed):
            return False
        return self.commands.settled() or self._now_s >= self.unit.hold_until_s

    # The formation flight, as the shells and reports read it.
    @property
    def formation_start_s(self) -> float | None:
        return self.flight.formation_start_s

    @property
    def fly_start_s(self) -> float | None:
        return self.flight.fly_start_s

    @property
    def record(self) -> FlightRecord:
        return self.flight.record

    @property
    def last_control(self) -> ControlOutput | None:
        return self.flight.last_control

    def metrics(self) -> dict[int, Any]:
        return self.record.metrics(threshold_m=self.plan.converge_threshold_m, settle_s=self.plan.settle_s)

    def preflight_problems(self) -> dict[int, tuple[NotReady, ...]]:
        """Vehicles that are not ready, with why; empty when all are."""
        return preflight_problems(self)

    def handle(self, event: Event, now_s: float) -> list[Effect]:
        """Advance the mission by one event; return what to do now."""
        self._now_s = max(self._now_s, now_s)
        kind = type(event)
        own = self._HANDLERS.get(kind)
        if own is not None:
            own(self, event, now_s)
        else:
            HANDLERS[kind](self, self._waiters, event, now_s)
        self._waiters = answer_waiters(self, self._waiters)
        out = self._out[:]
        self._out.clear()  # (the command book appends to this same list)
        return out

    # -- the table ------------------------------------------------------------------------------
    def go(self, step: Go, now_s: float) -> bool:
        """Take the table's transition for ``step.trigger`` from this phase; False if there is none."""
        if (self.phase, step.trigger) not in TRANSITIONS:
            return False
        target = self.target(step.trigger)
        if target is None:
            return True  # the table says stay
        if step.entry.announce is not None:
            self.emit(step.entry.announce)
        self._enter(target, replace(step.entry, previous=self.phase), now_s)
        return True

    def _enter(self, phase: Phase, entry: Entry, now_s: float) -> None:
        self.phase = phase
        self.phase_started_s = now_s
        self.notice(NoticeKind.PHASE, phase=phase.value)
        self.unit = UNITS[phase](self, entry, now_s)

    # -- events ----------------------------------------------------------------------------------
    def _on_tick(self, ev: Tick, now_s: float) -> None:
        datum = self.datum
        if not datum.settled and self.phase in (Phase.CONNECT, Phase.PREFLIGHT):
            datum.sample(ev.obs, self.roster.sysids, now_s)
        self.obs = corrected(ev.obs, datum.applied) if datum.applied else ev.obs
        if self.started_s is None:
            self.started_s = now_s
            self._enter(Phase.CONNECT, Entry(), now_s)
        self.commands.tick(self.obs, now_s)
        if not self.unit.ticks:
            return
        step = self._supervise(now_s)
        if step is Supervised.FLY_ON:
            return
        if step is None:
            step = self.unit.tick(self, now_s)
        if step is not None:
            self.go(step, now_s)

    def _supervise(self, now_s: float) -> Go | Supervised | None:
        """What holds in every phase of a set: a lost link, stale positions, a failed command
        (None: all is well, the phase ticks)."""
        if self.phase in LINK_CHECKED:
            lost = link_lost(self.roster, self.obs)
            if lost is not None:
                if self.phase is Phase.READY:
                    self.notice(NoticeKind.LINK_LOST_WAITING, lost.sysid, Severity.WARNING)
                    return Go(Trigger.LINK_LOST)
                return degrade(self, lost, now_s) or Supervised.FLY_ON
        if self.phase in ACTIVE_CONTROL:
            stale = position_stale(self.plan, self.roster, self.obs, now_s)
            if stale is not None:
                return degrade(self, stale, now_s) or Supervised.FLY_ON
        failure = self.commands.first_failed()
        return None if failure is None else failed(failure)

    def _on_result(self, ev: CommandResult, now_s: float) -> None:
        retried = self.commands.result(ev, self.unit.retry, self.obs[ev.sysid].is_down, now_s)
        if retried is not None:
            self.notice(NoticeKind.REFUSED, ev.sysid, Severity.WARNING, retry_in_s=retried.delay_s,
                        refusal=command_failure(ev))

    def _on_exited(self, ev: VehicleExited, now_s: float) -> None:
        """A vehicle process the shell started is gone: a lost vehicle like any other (in the
        formation a successor leads, or its slot stays empty, as the plan says; else the fleet
        holds). One already out of the formation changes nothing."""
        if self.result is not None or ev.sysid not in self.roster.sysids:
            return
        failure = Failure(FailureKind.VEHICLE_EXITED, ev.sysid, fd.VehicleExited(ev.returncode),
                          uncommanded=(ev.sysid,))
        step = degrade(self, failure, now_s)
        if step is not None:
            self.go(step, now_s)

    def _on_interrupt(self, ev: Interrupt, now_s: float) -> None:
        """Ctrl-C / SIGTERM / quit: land the fleet (or stop if nothing has left the ground yet)."""
        self.interrupted = True
        why = {"cause": ev.cause, "signal": ev.signal}
        failure = Failure(FailureKind.INTERRUPTED, None, fd.Interrupted(ev.cause, ev.signal))
        if self.phase in (Phase.CONNECT, Phase.PREFLIGHT):
            self.go(Go(Trigger.INTERRUPT, Entry(failure=failure)), now_s)
        elif self.phase not in (Phase.LAND, Phase.DONE):
            self.result = None
            self.emit(Notice(NoticeKind.INTERRUPTED, Severity.WARNING, None, why))
            self.go(Go(Trigger.INTERRUPT, Entry(land=LandOrder(self.plan.end_action == "rtl", failure))), now_s)

    _HANDLERS: ClassVar[dict[type, Callable[[Mission, Any, float], None]]] = {
        Tick: _on_tick,
        CommandResult: _on_result,
        VehicleExited: _on_exited,
        Interrupt: _on_interrupt,
    }


__all__ = ["Mission", "MissionResult", "formed_up", "is_up"]
