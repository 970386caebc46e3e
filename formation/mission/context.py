"""What the mission's parts share: the context every phase unit and request handler works in.

``Ctx`` is the narrow interface the parts see of the machine (``machine.Mission`` is one): the
configured plan, the live roster, the latest observations, the command book, the formation flight,
the outbox, and ``go`` (take a transition of the table). A phase unit (``ground``, ``flying``,
``ending``) is made on entering its phase with an ``Entry`` (what the transition brings: the
failure, the flight to resume, how to land) and dropped on leaving it; its ``tick`` returns a
``Go`` (a trigger and the next phase's entry) or None (stay).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from formation.mission.avoidance import SafetyLog, safe
from formation.mission.commands import Commands, Retry
from formation.mission.control import in_vehicle_frames
from formation.mission.datum import Datum
from formation.mission.effects import (
    Effect,
    Failure,
    HoldCause,
    Notice,
    NoticeKind,
    Reply,
    ReplyKind,
    Setpoint,
    Severity,
)
from formation.mission.observation import FleetObs
from formation.mission.phases import TRANSITIONS, Decision, Phase, Trigger
from formation.mission.plan import MissionPlan
from formation.mission.policy import Policy
from formation.mission.record import ControlOutput, FlightRecord
from formation.mission.roster import Roster
from formation.sliding_mode import LawState
from formation.trajectory import Trajectory

if TYPE_CHECKING:
    from formation.mission.stick import Stick


@dataclass(frozen=True)
class MissionResult:
    ok: bool
    failure: Failure | None = None
    interrupted: bool = False
    landed: int = 0  # vehicles landed, for the success line
    left_to_land: int = 0  # ... of which found landing by themselves (left to land, watched until down)


@dataclass(frozen=True)
class Pause:
    """A formation flight held mid-way: where its trajectory was, and since when."""

    traj_t_s: float
    since_s: float
    flying: bool  # the trajectory had started (fly), or not yet (form_up)


@dataclass(frozen=True)
class HoldOrder:
    cause: HoldCause = HoldCause.OPERATOR
    exclude: tuple[int, ...] = ()  # vehicles not to command (the operator's, or lost)
    data: Mapping[str, Any] = field(default_factory=dict)  # the cause's (TAKEN_OVER: sysids, action)


@dataclass(frozen=True)
class LandOrder:
    rtl: bool = False
    cause: Failure | None = None  # the automatic run ends with it (None: a normal end)


@dataclass(frozen=True)
class Entry:
    """What a transition brings to the phase it enters (each phase reads its own)."""

    previous: Phase | None = None  # set by the machine
    failure: Failure | None = None  # FAILED: why; DONE: the result's failure
    hold: HoldOrder = field(default_factory=HoldOrder)  # HOLD
    pause: Pause | None = None  # HOLD: the flight it holds; FORM_UP: the flight it resumes
    land: LandOrder = field(default_factory=LandOrder)  # LAND, then DONE
    takeoff_alt_m: Mapping[int, float] | None = None  # ARM (then TAKEOFF): None: the plan's
    then_takeoff: bool = False  # ARM: take off once armed (the operator asked to take off)
    announce: Notice | None = None  # said before the phase notice, when the transition is taken


@dataclass(frozen=True)
class Go:
    trigger: Trigger
    entry: Entry = field(default_factory=Entry)


def failed(failure: Failure) -> Go:
    return Go(Trigger.FAILURE, Entry(failure=failure))


@dataclass
class Flight:
    """The formation flight: made at formation start, kept through form-ups, holds and failovers
    until the next formation starts. Times are the control clock (s); the trajectory's time is
    ``traj_t0_s`` + time since fly start (held time does not count)."""

    trajectory: Trajectory
    formation_start_s: float | None = None
    fly_start_s: float | None = None
    record: FlightRecord = field(default_factory=lambda: FlightRecord(()))
    last_control: ControlOutput | None = None
    law_states: dict[int, LawState] = field(default_factory=dict)
    velocity_mode_at_s: dict[int, float] = field(default_factory=dict)  # when to ask for GUIDED/OFFBOARD
    held_s: float = 0.0
    traj_t0_s: float = 0.0
    changes_done: int = 0  # the plan's shape changes flown so far (the next is changes[changes_done])
    stick: Stick | None = None  # the virtual stick flies the leader (None: the trajectory does)

    def traj_time_s(self, now_s: float) -> float:
        return self.traj_t0_s + (0.0 if self.fly_start_s is None else now_s - self.fly_start_s)

    def flown_s(self, now_s: float) -> float:
        """Formation flight time so far (held time does not count)."""
        return 0.0 if self.formation_start_s is None else now_s - self.formation_start_s - self.held_s


class Unit:
    """One phase's behaviour and data, alive while the mission is in that phase."""

    ticks: ClassVar[bool] = True  # False: nothing runs in this phase (failed, done)
    retry: ClassVar[Retry] = Retry.NEVER  # what this phase does with its refused commands

    def tick(self, m: Ctx, now_s: float) -> Go | None:
        return None


class Ctx:
    """The mission's shared state and outbox; ``go`` is the machine's."""

    plan: MissionPlan
    policy: Policy
    roster: Roster
    obs: FleetObs
    commands: Commands
    flight: Flight
    datum: Datum
    phase: Phase
    phase_started_s: float | None
    started_s: float | None
    result: MissionResult | None
    interrupted: bool
    unit: Unit
    # Vehicles found landing or returning by themselves (a failsafe, a pilot, another station) when
    # the mission took the fleet over: never commanded, watched until landed and disarmed.
    left_to_land: frozenset[int]
    homes: dict[int, tuple[float, float]]  # where each vehicle stood at preflight (north, east, m): RTL's way home
    safety: SafetyLog  # what the safety filter did (interventions per vehicle)
    _out: list[Effect]

    def go(self, step: Go, now_s: float) -> bool:  # pragma: no cover - the machine's
        raise NotImplementedError

    def emit(self, *effects: Effect) -> None:
        self._out.extend(effects)

    def emit_setpoints(self, setpoints: list[Setpoint], now_s: float) -> None:
        """Velocity setpoints out, through the safety filter (formation frame), then each reference
        point to its vehicle's own frame: the only way the mission sends them."""
        self._out.extend(in_vehicle_frames(safe(self.plan, self.obs, setpoints, self.safety, now_s),
                                           self.datum.applied))

    def notice(self, kind: NoticeKind, sysid: int | None = None, severity: Severity = Severity.INFO,
               **data: Any) -> None:
        self._out.append(Notice(kind, severity, sysid, data))

    def reply(self, request_id: int, ok: bool, kind: ReplyKind, **data: Any) -> None:
        if request_id:
            self._out.append(Reply(request_id, ok, kind, data))

    def elapsed_s(self, now_s: float) -> float:
        return 0.0 if self.phase_started_s is None else now_s - self.phase_started_s

    def target(self, trigger: Trigger, phase: Phase | None = None) -> Phase | None:
        """Where ``trigger`` takes the mission from ``phase`` (default: now) under this policy;
        None: nowhere (not in the table, or it stays)."""
        t = TRANSITIONS.get((self.phase if phase is None else phase, trigger))
        if isinstance(t, Decision):
            t = self.policy.decisions[t]
        return t if isinstance(t, Phase) else None

    def flying_reachable(self, exclude: tuple[int, ...] = (), *, need_down_check: bool = True) -> list[int]:
        """Vehicles of the formation a hold can command: armed, connected, not ``exclude`` nor left
        to land by themselves (and not on the ground)."""
        out = []
        for s in self.roster.commanded:  # never an external leader: it is not ours to stop
            v = self.obs[s]
            if v.autopilot_error is None and v.heard and v.armed and v.connected and s not in exclude and (
                    s not in self.left_to_land) and (not need_down_check or not v.is_down):
                out.append(s)
        return out

    def uncommanded(self) -> tuple[int, ...]:
        """Configured vehicles in the air that the mission does not command now, in the plan's order:
        those left to land by themselves (``left_to_land``) and those out of the formation
        (``roster.lost``: a failover's old leader, a dropped follower). Obstacles, with their own
        velocity, for whatever moves the others (their poses are ``obs[s].pose``)."""
        out = self.left_to_land | frozenset(self.roster.lost)
        return tuple(s for s in self.plan.sysids if s in out and self.obs[s].heard and not self.obs[s].is_down)

    def all_down(self) -> bool:
        """Every vehicle of the formation the mission commands is on the ground (an external leader
        may fly on)."""
        return all(self.obs[s].is_down for s in self.roster.commanded)

