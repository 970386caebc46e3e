"""The formation mission as a pure state machine: ``Mission.handle(event, now_s) -> [Effect]``.

Events (``events``) in, effects (``effects``) out; no IO, no clock of its own: ``now_s`` is the
caller's control clock (sim seconds). The phases and every transition between them are in
``phases.TRANSITIONS``; ``policy`` says where the automatic and the operator-driven missions
differ. This module holds what each phase does on entry and on every tick:

- connect: every configured vehicle heard, with an autopilot the shell can speak;
- preflight: every vehicle ready to arm (``observation.NotReady``) and the formation frame
  known; then the frame is frozen (``LockFrame``);
- arm: take-off mode and ARM, per vehicle (``Chain``: one command after another);
- takeoff: take off to each vehicle's altitude after its stagger delay; a vehicle is up when
  it says IN_AIR (ArduPilot ends its take-off at the altitude) or, without a landed state, at
  95 % of the altitude. No setpoint goes to anybody before everyone is up: on ArduPilot a
  setpoint during the take-off abandons it;
- form_up: the followers run the law while the leader holds the trajectory's start at rest
  (PX4: setpoints are streamed ``prestream_s`` before OFFBOARD is asked for); fly starts when
  every follower is within ``form_up_tolerance_m`` of its slot;
- fly: ``control.control`` every tick; ends ``duration_s`` after formation start;
- land: LAND (or RTL) on every vehicle still flying; then done (or ready again).

Supervision (``supervision``) runs on every tick in the phases that need it. Any failure holds
every airborne vehicle that can be reached (zero-velocity setpoints at once when the formation
was flying, then BRAKE / AUTO.LOITER) and, in the automatic mission, ends the run once the holds
are acknowledged (or after ``HOLD_WAIT_S``).

Commands go out as ``Command`` effects with ids; their answers come back as ``CommandResult``
events. Feed the results of a tick before the tick itself (the shells do), so a chain's next
command goes out on the tick that saw the previous one accepted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

from formation.mission import actions as act
from formation.mission.actions import ARM, Action, ActionKind
from formation.mission.control import control, stop_setpoints
from formation.mission.effects import (
    Command,
    Effect,
    Failure,
    FailureKind,
    LockFrame,
    Notice,
    NoticeKind,
    Reply,
    Setpoint,
    Severity,
)
from formation.mission.events import (
    Arm,
    CommandResult,
    Event,
    Hold,
    Interrupt,
    Land,
    Readmit,
    SetOffsets,
    StartFormation,
    Takeoff,
    Tick,
    VehicleCommands,
    VehicleExited,
)
from formation.mission.observation import FleetObs, LandedState, NotReady, VehicleObs
from formation.mission.phases import ACTIVE_CONTROL, LINK_CHECKED, STAY, TRANSITIONS, Decision, Phase, Trigger
from formation.mission.plan import MissionPlan
from formation.mission.policy import AUTOMATIC, Policy
from formation.mission.record import ControlOutput, FlightRecord
from formation.mission.supervision import fell_out, left_mode, link_lost, position_stale, too_close
from formation.mission.text import failure_text
from formation.scenario import slot_problem
from formation.shapes import Offset, offsets_for
from formation.sliding_mode import LawState
from formation.trajectory import Trajectory, TrajectorySample, make_trajectory

UP_FRACTION = 0.95  # take-off done at this fraction of the altitude when there is no landed state
WAITING_EVERY_S = 1.0  # preflight says what it waits for at most this often
RETRY_FIRST_S = 1.0  # a start-up refusal is retried after this, doubling up to RETRY_MAX_S
RETRY_MAX_S = 4.0
RETRYING_PHASES = frozenset({Phase.ARM, Phase.TAKEOFF})  # start-up: the vehicle may still be initialising
HOLD_WAIT_S = 5.0  # after a failure, how long to wait for the holds' acknowledgements


@dataclass(frozen=True)
class MissionResult:
    ok: bool
    failure: Failure | None = None
    interrupted: bool = False
    landed: int = 0  # vehicles landed, for the success line

    @property
    def reason(self) -> str:
        if self.failure is not None:
            return failure_text(self.failure)
        return f"formation flown, {self.landed} vehicles landed"


@dataclass
class Chain:
    """Commands to one vehicle, one after another; the first refusal stops the chain."""

    sysid: int
    pending: list[Action]
    not_before_s: float = -math.inf
    current: int | None = None  # cmd id in flight
    error: CommandResult | None = None
    done_at_s: float | None = None  # when the last command was seen accepted
    refusal: CommandResult | None = None  # the latest refusal being retried
    retries: int = 0
    rearmed_at_retry: int = 0  # the retry for which an ARM was put before a take-off (once each)

    @property
    def done(self) -> bool:
        return self.error is None and not self.pending and self.current is None

    @property
    def failed(self) -> bool:
        return self.error is not None


@dataclass
class _Waiter:
    """An operator request waiting for what it started; ``check`` gives its reply when due."""

    request_id: int
    check: Callable[[], Reply | None]


@dataclass(frozen=True)
class _Pause:
    """A formation flight held mid-way: where its trajectory was, and since when."""

    traj_t_s: float
    since_s: float
    flying: bool  # the trajectory had started (fly), or not yet (form_up)


class _Shifted:
    """A trajectory moved by a fixed NED offset (a failover re-anchors it on the new leader)."""

    def __init__(self, inner: Trajectory, shift_ned_m: tuple[float, float, float]) -> None:
        self.t0_s = inner.t0_s
        self._inner, self._shift = inner, shift_ned_m

    def sample(self, t_s: float) -> TrajectorySample:
        s = self._inner.sample(t_s)
        p, d = s.pos_ned_m, self._shift
        return TrajectorySample((p[0] + d[0], p[1] + d[1], p[2] + d[2]), s.vel_ned_m_s, s.acc_ned_m_s2, s.yaw_rad,
                                s.yaw_rate_rad_s)


class _AtRest:
    """A trajectory frozen at one instant, at rest: a resumed flight forms up on this."""

    def __init__(self, inner: Trajectory, t_s: float) -> None:
        self.t0_s = inner.t0_s
        s = inner.sample(t_s)
        self._sample = TrajectorySample(s.pos_ned_m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), s.yaw_rad, 0.0)

    def sample(self, t_s: float) -> TrajectorySample:
        return self._sample


@dataclass
class _Land:
    """The land phase's data: LAND or RTL, and why (a failure the automatic run ends with)."""

    rtl: bool = False
    cause: Failure | None = None


@dataclass
class Mission:
    plan: MissionPlan
    policy: Policy = AUTOMATIC
    phase: Phase = Phase.CONNECT
    phase_started_s: float | None = None
    started_s: float | None = None
    formation_start_s: float | None = None
    fly_start_s: float | None = None
    result: MissionResult | None = None
    interrupted: bool = False
    obs: FleetObs = field(default_factory=lambda: FleetObs({}))
    record: FlightRecord = field(init=False)
    last_control: ControlOutput | None = None
    law_states: dict[int, LawState] = field(default_factory=dict)
    chains: dict[int, Chain] = field(default_factory=dict)  # the phase's commands, per vehicle
    _requests: dict[int, Chain] = field(default_factory=dict)  # operator's per-vehicle commands, by cmd id
    _up: set[int] = field(default_factory=set)
    _left_ground: set[int] = field(default_factory=set)  # the take-off phase's data: seen taking off
    _velocity_mode_at_s: dict[int, float] = field(default_factory=dict)  # when to ask for GUIDED/OFFBOARD
    _hold_until_s: float = math.inf
    _land: _Land = field(default_factory=_Land)
    _takeoff_after_arm: bool = False  # the arm phase's data: go on to take off once armed
    _takeoff_alt_m: dict[int, float] = field(default_factory=dict)
    _hold_why: str = ""
    _hold_exclude: tuple[int, ...] = ()
    _paused: _Pause | None = None  # the hold phase's data: a formation flight to resume
    _resume: _Pause | None = None  # the form_up phase's data: the flight it resumes
    _traj_t0_s: float = 0.0  # trajectory time at fly start (0, or where a resumed flight was)
    _held_s: float = 0.0  # formation time spent held (not flight time)
    _lost: tuple[int, ...] = ()  # vehicles the formation went on without (failover, dropped followers)
    _waiting_for: dict[int, tuple[NotReady, ...]] = field(default_factory=dict)  # preflight's latest said
    _waiting_said_s: float = -math.inf
    _failure: Failure | None = None  # entering FAILED: why
    _waiters: list[_Waiter] = field(default_factory=list)
    _next_cmd_id: int = 1
    _cmd_owner: dict[int, Chain] = field(default_factory=dict)
    _now_s: float = -math.inf
    _out: list[Effect] = field(default_factory=list)
    _active_before: bool = False  # the formation was flying when the current failure or hold began

    def __post_init__(self) -> None:
        self.trajectory: Trajectory = make_trajectory(self.plan.trajectory)
        self.record = FlightRecord(self.plan.followers)
        self._takeoff_alt_m = dict(self.plan.takeoff_alt_m)

    # -- public -------------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        if not self.policy.finishes or self.result is None:
            return False
        if self.phase is Phase.DONE:
            return True
        if self.phase is not Phase.FAILED:
            return False
        return all(c.done or c.failed for c in self.chains.values()) or self._now_s >= self._hold_until_s

    def elapsed_s(self, now_s: float) -> float:
        return 0.0 if self.phase_started_s is None else now_s - self.phase_started_s

    def metrics(self) -> dict[int, Any]:
        return self.record.metrics(threshold_m=self.plan.converge_threshold_m, settle_s=self.plan.settle_s)

    def handle(self, event: Event, now_s: float) -> list[Effect]:
        """Advance the mission by one event; return what to do now."""
        self._now_s = max(self._now_s, now_s)
        self._out = []
        handler = self._HANDLERS[type(event)]
        handler(self, event, now_s)
        self._answer_waiters()
        out, self._out = self._out, []
        return out

    # -- plumbing -------------------------------------------------------------------------------
    def _emit(self, *effects: Effect) -> None:
        self._out.extend(effects)

    def _notice(self, kind: NoticeKind, sysid: int | None = None, severity: Severity = Severity.INFO,
                **data: Any) -> None:
        self._emit(Notice(kind, severity, sysid, data))

    def _enter(self, phase: Phase, now_s: float) -> None:
        self.phase = phase
        self.phase_started_s = now_s
        self._notice(NoticeKind.PHASE, phase=phase.value)
        self._ON_ENTER.get(phase, Mission._enter_nothing)(self, now_s)

    def _fire(self, trigger: Trigger, now_s: float) -> bool:
        """Take the table's transition for ``trigger`` from this phase; False if there is none."""
        target = TRANSITIONS.get((self.phase, trigger))
        if target is None:
            return False
        if target is STAY:
            return True
        if isinstance(target, Decision):
            target = self.policy.decisions[target]
            if trigger is Trigger.ARMED and self._takeoff_after_arm:
                target = Phase.TAKEOFF
            if target is STAY:
                return True
        assert isinstance(target, Phase)
        self._enter(target, now_s)
        return True

    def _fail(self, failure: Failure, now_s: float) -> None:
        if self.phase in (Phase.FAILED, Phase.DONE):
            return
        self._failure = failure
        self._active_before = self.phase in ACTIVE_CONTROL
        self._fire(Trigger.FAILURE, now_s)

    def _command(self, sysid: int, action: Action, owner: Chain) -> None:
        cmd_id = self._next_cmd_id
        self._next_cmd_id += 1
        owner.current = cmd_id
        self._cmd_owner[cmd_id] = owner
        self._emit(Command(cmd_id, sysid, action))

    def _advance_chains(self, chains: Iterable[Chain], now_s: float) -> None:
        for c in chains:
            if c.error is None and c.current is None and c.pending and now_s >= c.not_before_s:
                if (c.retries > c.rearmed_at_retry and c.pending[0].kind is ActionKind.TAKEOFF
                        and not self.obs[c.sysid].armed):
                    # A take-off being retried to a vehicle that is no longer armed (the autopilot
                    # disarms on the ground after DISARM_DELAY / COM_DISARM_PRFLT when the first
                    # take-off was lost): arm it again first, the take-off stays next.
                    c.rearmed_at_retry = c.retries
                    self._command(c.sysid, ARM, c)
                else:
                    self._command(c.sysid, c.pending.pop(0), c)

    def _set_chains(self, chains: Mapping[int, Sequence[Action]], now_s: float,
                    not_before_s: Mapping[int, float] | None = None) -> None:
        self.chains = {s: Chain(s, list(a), (not_before_s or {}).get(s, -math.inf)) for s, a in chains.items()}
        self._advance_chains(self.chains.values(), now_s)

    def _flying_reachable(self, exclude: Sequence[int] = (), *, need_down_check: bool = True) -> list[int]:
        """Vehicles a hold can command: armed, connected, not ``exclude`` (and not on the ground)."""
        out = []
        for s in self.plan.sysids:
            v = self.obs[s]
            if v.autopilot_error is None and v.heard and v.armed and v.connected and s not in exclude and (
                    not need_down_check or not v.is_down):
                out.append(s)
        return out

    def _all_down(self) -> bool:
        return all(self.obs[s].is_down for s in self.plan.sysids)

    # -- phase entry --------------------------------------------------------------------------------
    def _enter_nothing(self, now_s: float) -> None:
        pass

    def _enter_ready(self, now_s: float) -> None:
        self.chains = {}
        self._land = _Land()
        self.result = None

    def _enter_arm(self, now_s: float) -> None:
        self.result = None
        self._set_chains({s: act.ARM_STEPS for s in self.plan.sysids}, now_s)

    def _enter_waiting(self, now_s: float) -> None:
        self.chains = {}

    def _enter_takeoff(self, now_s: float) -> None:
        self._takeoff_after_arm = False
        self._up = set()
        self._left_ground = set()
        # Armed, in the take-off mode (ARM_STEPS). ARM again right before NAV_TAKEOFF (accepted at
        # once when still armed): with a long stagger a vehicle may have auto-disarmed meanwhile
        # (DISARM_DELAY, 10 s on ArduCopter), and its take-off would be refused.
        self._set_chains({s: (act.ARM, act.takeoff(self._takeoff_alt_m[s])) for s in self.plan.sysids}, now_s,
                         {s: now_s + self.plan.takeoff_delay_s.get(s, 0.0) for s in self.plan.sysids})

    def _enter_form_up(self, now_s: float) -> None:
        self.chains = {}
        self.fly_start_s = None
        self.law_states = {}
        self.last_control = None
        resume = self._resume
        if resume is not None:  # the same flight goes on: same record, same clock, the held time not counted
            self._held_s += now_s - resume.since_s
            self._traj_t0_s = resume.traj_t_s
        else:
            self.formation_start_s = now_s
            self.record = FlightRecord(self.plan.followers)
            self._held_s, self._traj_t0_s = 0.0, 0.0
        self._velocity_mode_at_s = {s: now_s + self.obs[s].prestream_s for s in self.plan.sysids
                                    if not self.obs[s].in_velocity_control}

    def _enter_fly(self, now_s: float) -> None:
        self.fly_start_s = now_s
        if self._resume is not None and not self._resume.flying:
            self._traj_t0_s = 0.0  # held during the first form-up: the trajectory starts now
        self._resume = None

    def _enter_hold(self, now_s: float) -> None:
        self._velocity_mode_at_s = {}
        self._set_chains({s: (act.HOLD,) for s in self._flying_reachable(self._hold_exclude)}, now_s)
        lands = self.policy.decisions[Decision.ON_HOLD_TIMEOUT] is Phase.LAND
        self._notice(NoticeKind.HOLD, why=self._hold_why, timeout_s=self.plan.hold_timeout_s if lands else None)

    def _enter_land(self, now_s: float) -> None:
        self._velocity_mode_at_s = {}
        action = act.RTL if self._land.rtl else act.LAND
        # Every armed vehicle, on the ground too: one that was told to take off may still be on the
        # ground (a land asked for a moment after NAV_TAKEOFF), and would climb and hover after it
        # (seen in CI: two vehicles at 5 m for the whole land timeout). LAND on the ground lands at once.
        self._set_chains({s: (action,) for s in self.plan.sysids
                          if self.obs[s].autopilot_error is None and self.obs[s].heard and self.obs[s].armed},
                         now_s)

    def _enter_failed(self, now_s: float) -> None:
        failure = self._failure
        assert failure is not None
        holders = self._flying_reachable(failure.uncommanded, need_down_check=False)
        self._emit(Notice(NoticeKind.FAILED, Severity.ERROR, failure.sysid, {"holding": holders}, failure=failure))
        self.result = MissionResult(False, failure, self.interrupted)
        was_controlling = self._active_before
        self._set_chains({s: (act.HOLD,) for s in holders}, now_s)
        if was_controlling:
            # Stop at once (the hold modes follow when acknowledged): zero velocity and yaw rate.
            self._emit(*stop_setpoints(s for s in holders if self.obs[s].in_velocity_control))
        self._velocity_mode_at_s = {}
        self._hold_until_s = now_s + HOLD_WAIT_S

    def _enter_done(self, now_s: float) -> None:
        self.chains = {}
        if self.result is None:
            cause = self._land.cause
            self.result = MissionResult(cause is None, cause, self.interrupted, landed=len(self.plan.sysids))
        self._notice(NoticeKind.FINISHED, severity=Severity.INFO if self.result.ok else Severity.WARNING,
                     ok=self.result.ok, reason=self.result.reason)

    _ON_ENTER: ClassVar[dict[Phase, Callable[[Mission, float], None]]] = {
        Phase.READY: _enter_ready,
        Phase.ARM: _enter_arm,
        Phase.ARMED: _enter_waiting,
        Phase.AIRBORNE: _enter_waiting,
        Phase.TAKEOFF: _enter_takeoff,
        Phase.FORM_UP: _enter_form_up,
        Phase.FLY: _enter_fly,
        Phase.HOLD: _enter_hold,
        Phase.LAND: _enter_land,
        Phase.FAILED: _enter_failed,
        Phase.DONE: _enter_done,
    }

    # -- events ----------------------------------------------------------------------------------
    def _on_tick(self, ev: Tick, now_s: float) -> None:
        self.obs = ev.obs
        self._requests = {k: c for k, c in self._requests.items() if not (c.done or c.failed)}
        if self.started_s is None:
            self.started_s = now_s
            self._enter(Phase.CONNECT, now_s)
        self._advance_chains(self.chains.values(), now_s)
        self._advance_chains(self._requests.values(), now_s)
        tick = self._TICKS.get(self.phase)
        if tick is None:
            return
        if self.phase in LINK_CHECKED:
            lost = link_lost(self.plan, self.obs)
            if lost is not None:
                if self.phase is Phase.READY:
                    self._notice(NoticeKind.LINK_LOST_WAITING, lost.sysid, Severity.WARNING)
                    self._fire(Trigger.LINK_LOST, now_s)
                elif not self._degrade(lost, now_s):
                    self._fail(lost, now_s)
                return
        if self.phase in ACTIVE_CONTROL:
            stale = position_stale(self.plan, self.obs, now_s)
            if stale is not None:
                if not self._degrade(stale, now_s):
                    self._fail(stale, now_s)
                return
        failed = next((c for c in self.chains.values() if c.failed), None)
        if failed is not None:
            assert failed.error is not None
            self._fail(_command_failure(failed.error), now_s)
            return
        tick(self, now_s)

    def _on_result(self, ev: CommandResult, now_s: float) -> None:
        chain = self._cmd_owner.pop(ev.cmd_id, None)
        if chain is None or chain.current != ev.cmd_id:
            return  # a chain the mission has since replaced
        chain.current = None
        landing = self.phase is Phase.LAND and not self.obs[ev.sysid].is_down
        unanswered = ev.result is None  # lost on a bad link (the shell already retried and checked telemetry)
        if not ev.accepted and chain in self.chains.values() and (
                (ev.retryable and self.phase in RETRYING_PHASES) or landing
                or (unanswered and self.phase in RETRYING_PHASES | ACTIVE_CONTROL)):
            # Starting up (EKF still converging, GPS not yet good): ask again, with backoff, until
            # the phase's own timeout; the vehicle's reason is reported each time. A LAND/RTL that
            # failed (or whose ACK was lost) is sent again until the vehicle is down: a landing
            # fleet must never be turned into a hovering one. A command nobody answered is sent again
            # too (a lossy link), in start-up and in the formation's mode switches.
            delay = min(RETRY_MAX_S, RETRY_FIRST_S * 2 ** chain.retries)
            chain.retries += 1
            chain.refusal = ev
            chain.pending.insert(0, ev.action)
            chain.not_before_s = now_s + delay
            self._notice(NoticeKind.REFUSED, ev.sysid, Severity.WARNING, retry_in_s=delay,
                         refusal=_command_failure(ev))
        elif not ev.accepted:
            chain.error = ev
            chain.pending.clear()
        elif not chain.pending:
            chain.done_at_s = now_s

    def _on_exited(self, ev: VehicleExited, now_s: float) -> None:
        if self.result is None:
            self._fail(Failure(FailureKind.VEHICLE_EXITED, ev.sysid, {"returncode": ev.returncode},
                               uncommanded=(ev.sysid,)), now_s)

    def _on_interrupt(self, ev: Interrupt, now_s: float) -> None:
        """Ctrl-C / SIGTERM / quit: land the fleet (or stop if nothing has left the ground yet)."""
        self.interrupted = True
        failure = Failure(FailureKind.INTERRUPTED, data={"reason": ev.reason})
        if self.phase in (Phase.CONNECT, Phase.PREFLIGHT):
            self.result = MissionResult(False, failure, interrupted=True)
        elif self.phase not in (Phase.LAND, Phase.DONE):
            self.result = None
            self._notice(NoticeKind.INTERRUPTED, severity=Severity.WARNING, reason=ev.reason)
            self._land = _Land(self.plan.end_action == "rtl", failure)
        self._active_before = self.phase in ACTIVE_CONTROL
        self._fire(Trigger.INTERRUPT, now_s)

    # -- ticks -----------------------------------------------------------------------------------
    def _tick_connect(self, now_s: float) -> None:
        missing = [s for s in self.plan.sysids if not self.obs[s].heard]
        unsupported = [v for v in self.obs if v.heard and v.autopilot_error is not None]
        if unsupported:
            v = unsupported[0]
            self._fail(Failure(FailureKind.UNSUPPORTED_AUTOPILOT, v.sysid, {"error": v.autopilot_error}), now_s)
        elif not missing:
            self._notice(NoticeKind.ALL_HEARD, n=len(self.plan.sysids))
            self._fire(Trigger.ALL_HEARD, now_s)
        elif self.elapsed_s(now_s) > self.plan.connect_timeout_s:
            self._fail(Failure(FailureKind.NOT_HEARD, data={"missing": missing,
                                                            "timeout_s": self.plan.connect_timeout_s}), now_s)

    def preflight_problems(self) -> dict[int, tuple[NotReady, ...]]:
        """Vehicles that are not ready, with why; empty when all are."""
        out = {s: self.obs[s].not_ready if self.obs[s].heard else (NotReady.NOT_HEARD,) for s in self.plan.sysids}
        if not self.obs.frame_known:
            out[self.plan.leader] = (*out[self.plan.leader], NotReady.NO_FRAME)
        return {s: why for s, why in out.items() if why}

    def _tick_preflight(self, now_s: float) -> None:
        problems = self.preflight_problems()
        airborne = [s for s in self.plan.sysids if self.obs[s].heard and not self.obs[s].is_down]
        if airborne and not [s for s in self.plan.sysids if not self.obs[s].heard] and self.obs.frame_known:
            self._reacquire(airborne, now_s)
        elif not problems:
            self._emit(LockFrame())
            self._notice(NoticeKind.PREFLIGHT_PASSED,
                         waiting=self.policy.decisions[Decision.AFTER_PREFLIGHT] is Phase.READY)
            self._fire(Trigger.PREFLIGHT_PASSED, now_s)
        elif self.started_s is not None and now_s - self.started_s > self.plan.preflight_timeout_s:
            self._fail(Failure(FailureKind.PREFLIGHT_TIMEOUT, data={"problems": problems,
                                                                    "timeout_s": self.plan.preflight_timeout_s}),
                       now_s)
        elif problems != self._waiting_for and now_s - self._waiting_said_s >= WAITING_EVERY_S:
            # Say what the fleet is waiting for when it changes (a cold start takes ~40 s); at most
            # once a second, so vehicles a tick apart do not print the same line twice.
            self._notice(NoticeKind.WAITING, problems=problems)
            self._waiting_for, self._waiting_said_s = problems, now_s

    def _reacquire(self, airborne: list[int], now_s: float) -> None:
        """A fleet already in the air (the ground station restarted): nothing is armed, taken off or
        moved; the operator mission waits airborne, the automatic one holds, then does what the plan
        says (hold until told or the hold timeout, land, or fly the formation)."""
        self._emit(LockFrame())
        to_hold = self.policy.decisions[Decision.AFTER_REACQUIRE] is Phase.HOLD
        then = self.plan.reacquire if to_hold else "start formation, hold or land"
        self._notice(NoticeKind.REACQUIRED, severity=Severity.WARNING, airborne=airborne, then=then)
        fly_on = to_hold and self.plan.reacquire == "formation" and len(airborne) == len(self.plan.sysids)
        # On to the formation at once: nobody is braked first (that would leave the mode it needs).
        self._hold_why = "vehicles found flying when the ground station started"
        self._hold_exclude = tuple(self.plan.sysids) if fly_on else ()
        self._fire(Trigger.FOUND_AIRBORNE, now_s)
        if to_hold and self.plan.reacquire == "land":
            self._on_land(Land(reason="after taking over a flying fleet"), now_s)
        elif fly_on:
            self._on_start(StartFormation(), now_s)

    def _tick_arm(self, now_s: float) -> None:
        if all(c.done for c in self.chains.values()) and all(self.obs[s].armed for s in self.plan.sysids):
            self._notice(NoticeKind.ALL_ARMED, n=len(self.plan.sysids))
            self._fire(Trigger.ARMED, now_s)
        elif self.elapsed_s(now_s) > self.plan.takeoff_timeout_s:
            self._fail(Failure(FailureKind.ARM_TIMEOUT, data={"timeout_s": self.plan.takeoff_timeout_s,
                                                              "refusals": self._refusals()}), now_s)

    def _refusals(self) -> list[Failure]:
        """The refusals still being retried, for a timeout's reason."""
        return [_command_failure(c.refusal) for c in self.chains.values() if c.refusal is not None and not c.done]

    def _tick_armed(self, now_s: float) -> None:
        disarmed = [s for s in self.plan.sysids if not self.obs[s].armed]
        if disarmed:
            self._notice(NoticeKind.DISARMED_ON_GROUND, sysids=disarmed)
            self._fire(Trigger.DISARMED, now_s)

    def _tick_takeoff(self, now_s: float) -> None:
        for s in self.plan.sysids:
            chain = self.chains.get(s)
            v = self.obs[s]
            if chain is not None and chain.done:
                if v.armed and v.landed_state in (LandedState.TAKEOFF, LandedState.IN_AIR):
                    self._left_ground.add(s)
                elif s in self._left_ground and (not v.armed or v.landed_state is LandedState.LANDING):
                    # Up and then down again (a failsafe, a pilot, a force-disarm): say so now,
                    # not after the take-off timeout.
                    what = "disarmed" if not v.armed else "landing"
                    self._fail(Failure(FailureKind.FELL_OUT, s, {"role": self.plan.role(s), "what": what,
                                                                 "where": "in the take-off",
                                                                 "said": v.recent_status_text,
                                                                 "leader": s == self.plan.leader},
                                       uncommanded=(s,)), now_s)
                    return
            if s not in self._up and chain is not None and chain.done and is_up(self.obs[s], self._takeoff_alt_m[s]):
                self._up.add(s)
                self._notice(NoticeKind.VEHICLE_UP, s, alt_m=self.obs[s].relative_alt_m)
        if len(self._up) == len(self.plan.sysids):
            self._notice(NoticeKind.ALL_UP, waiting=self.policy.decisions[Decision.AFTER_TAKEOFF] is Phase.AIRBORNE)
            self._fire(Trigger.ALL_UP, now_s)
        elif self.elapsed_s(now_s) > self.plan.takeoff_timeout_s:
            down = sorted(set(self.plan.sysids) - self._up)
            self._fail(Failure(FailureKind.TAKEOFF_TIMEOUT, data={"down": down, "refusals": self._refusals(),
                                                                  "timeout_s": self.plan.takeoff_timeout_s}), now_s)

    def _control(self, now_s: float, t_traj_s: float, trajectory: Trajectory | None = None) -> None:
        assert self.formation_start_s is not None
        for s, at in list(self._velocity_mode_at_s.items()):
            if now_s >= at:
                self.chains[s] = Chain(s, [act.VELOCITY_MODE])
                del self._velocity_mode_at_s[s]
                self._advance_chains([self.chains[s]], now_s)
        settling = set(self._velocity_mode_at_s)
        for s, c in self.chains.items():
            if not c.done or c.done_at_s is None or self.obs[s].last_heartbeat_s <= c.done_at_s:
                settling.add(s)  # the mode was just acknowledged: the next HEARTBEAT shows it (1 Hz)
        close = too_close(self.plan, self.obs)
        if close is not None:
            self._fail(close, now_s)  # never degraded: nobody may fly on into a collision
            return
        out_of_it = fell_out(self.plan, self.obs, settling) or left_mode(self.plan, self.obs, settling)
        if out_of_it is not None:
            if not self._degrade(out_of_it, now_s):
                self._fail(out_of_it, now_s)
            return
        out = control(self.plan, self.obs, trajectory or self.trajectory, t_traj_s, self.law_states,
                      now_s - self.formation_start_s)
        if out is None:
            self._emit(*stop_setpoints(s for s in self.plan.sysids if self.obs[s].autopilot_error is None))
            return
        self.law_states = out.law_states
        self.last_control = out
        self.record.add(now_s - self.formation_start_s, out)
        self._emit(*out.setpoints)

    # -- losing a vehicle in the formation: failover and gaps ---------------------------------------
    def _can_lead(self, sysid: int, failure: Failure) -> bool:
        v = self.obs[sysid]
        return (sysid in self.plan.followers and sysid not in failure.uncommanded and v.connected and v.armed
                and v.in_velocity_control and v.pose is not None and not v.is_down)

    def _degrade(self, failure: Failure, now_s: float) -> bool:
        """In the formation, a lost leader is replaced by its successor and a lost follower leaves
        its slot empty, when the plan says so; False: nothing to do but fail (the fleet holds)."""
        s = failure.sysid
        if self.phase not in ACTIVE_CONTROL or s is None:
            return False
        if s == self.plan.leader:
            successor = next((c for c in self.plan.successors if self._can_lead(c, failure)), None)
            if successor is None:
                return False
            self._failover(s, successor, failure, now_s)
            return True
        if s in self.plan.followers and self.plan.drop_lost_followers and len(self.plan.followers) > 1:
            self.plan = replace(self.plan, followers=tuple(f for f in self.plan.followers if f != s),
                                successors=tuple(c for c in self.plan.successors if c != s))
            self._lost = (*self._lost, s)
            self._notice(NoticeKind.FOLLOWER_DROPPED, s, Severity.WARNING, failure=failure,
                         followers=list(self.plan.followers))
            return True
        return False

    def _failover(self, old: int, new: int, failure: Failure, now_s: float) -> None:
        """The successor leads from where it is: the trajectory is re-anchored on it (nobody flies
        to where the lost leader was, perhaps still hovering) and the slots are recomputed for the
        remaining followers, in their order; the formation forms up again, then flies on."""
        flying = self.phase is Phase.FLY
        traj_t = self._traj_time_s(now_s) if flying else self.trajectory.t0_s - 1.0
        ref = self.trajectory.sample(traj_t)
        pose = self.obs[new].pose
        assert pose is not None
        self.trajectory = _Shifted(self.trajectory, (pose.n_m - ref.pos_ned_m[0], pose.e_m - ref.pos_ned_m[1],
                                                     pose.d_m - ref.pos_ned_m[2]))
        followers = tuple(f for f in self.plan.followers if f != new)
        slots = dict(zip(followers, offsets_for(self.plan.shape, len(followers)), strict=True))
        self.plan = replace(self.plan, leader=new, followers=followers, offsets=slots,
                            successors=tuple(c for c in self.plan.successors if c != new))
        self._lost = (*self._lost, old)
        self._notice(NoticeKind.LEADER_CHANGED, new, Severity.WARNING, old=old, new=new, failure=failure,
                     followers=list(followers))
        self._emit(*stop_setpoints(s for s in self.plan.sysids))  # everyone stops while the slots change
        self._resume = _Pause(traj_t, now_s, flying=flying)
        self._fire(Trigger.FAILOVER, now_s)

    def _tick_form_up(self, now_s: float) -> None:
        if self._resume is not None and self._resume.flying:
            # A resumed flight forms up where its trajectory was, at rest.
            self._control(now_s, 0.0, _AtRest(self.trajectory, self._resume.traj_t_s))
        else:
            # Before t0 every trajectory holds its start pose at rest.
            self._control(now_s, self.trajectory.t0_s - 1.0)
        if self.phase is not Phase.FORM_UP:
            return
        elapsed = self.elapsed_s(now_s)
        errors = self.record.latest_error_m(self.plan.followers)
        in_control = not self._velocity_mode_at_s and all(self.obs[s].in_velocity_control for s in self.plan.sysids)
        if elapsed >= self.plan.form_up_min_s and in_control and formed_up(errors, self.plan.form_up_tolerance_m):
            self._fire(Trigger.FORMED, now_s)
        elif elapsed > self.plan.form_up_timeout_s:
            worst = max(errors.items(), key=lambda kv: kv[1]) if errors else (None, math.nan)
            self._fail(Failure(FailureKind.FORM_UP_TIMEOUT, worst[0], {"error_m": worst[1],
                                                                       "timeout_s": self.plan.form_up_timeout_s}),
                       now_s)

    def _flown_s(self, now_s: float) -> float:
        """Formation flight time so far (held time does not count)."""
        return 0.0 if self.formation_start_s is None else now_s - self.formation_start_s - self._held_s

    def _traj_time_s(self, now_s: float) -> float:
        return self._traj_t0_s + (0.0 if self.fly_start_s is None else now_s - self.fly_start_s)

    def _tick_fly(self, now_s: float) -> None:
        assert self.fly_start_s is not None and self.formation_start_s is not None
        self._control(now_s, self._traj_time_s(now_s))
        if self.phase is Phase.FLY and self._flown_s(now_s) >= self.plan.duration_s:
            self._notice(NoticeKind.FLIGHT_COMPLETE, duration_s=self.plan.duration_s)
            self._hold_why, self._hold_exclude = "the formation holds (land, RTL or start again)", ()
            self._paused = None
            self._fire(Trigger.FLIGHT_COMPLETE, now_s)

    def _tick_land(self, now_s: float) -> None:
        # Down, and every armed vehicle's LAND/RTL taken (an armed one on the ground may be taking off).
        if self._all_down() and all(c.done or not self.obs[c.sysid].armed for c in self.chains.values()):
            if self.policy.decisions[Decision.AFTER_LANDING] is Phase.READY:
                self._notice(NoticeKind.ALL_DOWN, n=len(self.plan.sysids))
            self._fire(Trigger.ALL_DOWN, now_s)
        elif self.elapsed_s(now_s) > self.plan.land_timeout_s:
            airborne = [s for s in self.plan.sysids if not self.obs[s].is_down]
            to_failed = self.policy.decisions[Decision.ON_LAND_TIMEOUT] is Phase.FAILED
            failure = Failure(FailureKind.LAND_TIMEOUT, data={
                "airborne": airborne, "timeout_s": self.plan.land_timeout_s if to_failed else None})
            if to_failed:
                self._fail(failure, now_s)
            else:
                self.result = MissionResult(False, failure, self.interrupted)
                self._fire(Trigger.LAND_TIMEOUT, now_s)

    def _tick_idle(self, now_s: float) -> None:
        pass

    def _tick_hold(self, now_s: float) -> None:
        if self.elapsed_s(now_s) > self.plan.hold_timeout_s and (Phase.HOLD, Trigger.HOLD_TIMEOUT) in TRANSITIONS:
            if self.policy.decisions[Decision.ON_HOLD_TIMEOUT] is Phase.LAND:
                self._land = _Land(self.plan.end_action == "rtl",
                                   Failure(FailureKind.HOLD_TIMEOUT, data={"timeout_s": self.plan.hold_timeout_s}))
                self._notice(NoticeKind.LANDING, severity=Severity.WARNING, what="RTL" if self._land.rtl else "land",
                             reason=f"after {self.plan.hold_timeout_s:.0f} s held with no command")
            self._paused = None
            self._fire(Trigger.HOLD_TIMEOUT, now_s)

    _TICKS: ClassVar[dict[Phase, Callable[[Mission, float], None]]] = {
        Phase.CONNECT: _tick_connect,
        Phase.PREFLIGHT: _tick_preflight,
        Phase.READY: _tick_idle,
        Phase.ARM: _tick_arm,
        Phase.ARMED: _tick_armed,
        Phase.TAKEOFF: _tick_takeoff,
        Phase.AIRBORNE: _tick_idle,
        Phase.FORM_UP: _tick_form_up,
        Phase.FLY: _tick_fly,
        Phase.HOLD: _tick_hold,
        Phase.LAND: _tick_land,
    }

    # -- operator requests ---------------------------------------------------------------------------
    def _reply(self, request_id: int, ok: bool, text: str) -> None:
        if request_id:
            self._emit(Reply(request_id, ok, text))

    def _refuse(self, request_id: int, text: str) -> None:
        self._reply(request_id, False, text)

    def _wait(self, request_id: int, started: str, done: Callable[[], bool], done_text: str,
              fail_on_failed: bool = True) -> None:
        """Reply to ``request_id`` once ``done()``, or with the reason if the mission fails first."""
        if not request_id:
            return

        def check() -> Reply | None:
            if fail_on_failed and self.phase is Phase.FAILED:
                return Reply(request_id, False, self.result.reason if self.result else "the mission failed")
            if done():
                return Reply(request_id, True, f"{started}: {done_text}")
            return None

        self._waiters.append(_Waiter(request_id, check))

    def _answer_waiters(self) -> None:
        keep = []
        for w in self._waiters:
            reply = w.check()
            if reply is None:
                keep.append(w)
            else:
                self._emit(reply)
        self._waiters = keep

    def _gate(self, what: str, trigger: Trigger, request_id: int, *, on_ground: bool = False) -> bool:
        """Refuse a request the policy does not take, or a ground start that is not possible."""
        if not self.policy.takes(trigger, self.phase):
            self._refuse(request_id, f"{what}: the mission runs automatically (headless); "
                                     "start gcs with the TUI for an operator-driven mission")
            return False
        if not on_ground:
            return True
        if self.phase in (Phase.CONNECT, Phase.PREFLIGHT):
            missing = [s for s in self.plan.sysids if not self.obs[s].heard]
            problems = self.preflight_problems()
            from formation.mission.text import problems_text

            why = (f"vehicles {missing} not heard" if missing else problems_text(dict(problems)) or "preflight")
            self._refuse(request_id, f"{what}: not ready ({why})")
            return False
        if self.phase is Phase.FAILED and not self._all_down():
            self._refuse(request_id, f"{what}: the mission failed with vehicles in the air; land or RTL first")
            return False
        return True

    def _on_arm(self, ev: Arm, now_s: float) -> None:
        if not self._gate("arm", Trigger.REQ_ARM, ev.request_id, on_ground=True):
            return
        if self.phase is Phase.ARMED or (self.phase is Phase.ARM and not self._takeoff_after_arm):
            self._reply(ev.request_id, True, "already armed" if self.phase is Phase.ARMED else "arming already")
            return
        if (self.phase, Trigger.REQ_ARM) not in TRANSITIONS:
            self._refuse(ev.request_id, f"arm: not on the ground and ready (phase {self.phase.value})")
            return
        self._takeoff_after_arm = False
        self._fire(Trigger.REQ_ARM, now_s)
        started = f"arming {len(self.plan.sysids)} vehicles"
        self._wait(ev.request_id, started, lambda: self.phase is not Phase.ARM, "all vehicles armed")

    def _on_takeoff(self, ev: Takeoff, now_s: float) -> None:
        if not self._gate("takeoff", Trigger.REQ_TAKEOFF, ev.request_id, on_ground=True):
            return
        if (self.phase, Trigger.REQ_TAKEOFF) not in TRANSITIONS:
            self._refuse(ev.request_id, f"takeoff: the fleet is not on the ground (phase {self.phase.value})")
            return
        self._takeoff_alt_m = (dict(self.plan.takeoff_alt_m) if ev.alt_m is None
                               else dict.fromkeys(self.plan.sysids, ev.alt_m))
        self._takeoff_after_arm = True
        self._fire(Trigger.REQ_TAKEOFF, now_s)
        alts = sorted(set(self._takeoff_alt_m.values()))
        started = f"taking off {len(self.plan.sysids)} vehicles to {'/'.join(f'{a:g}' for a in alts)} m"
        self._wait(ev.request_id, started,
                   lambda: (self.phase is Phase.TAKEOFF and all(c.done for c in self.chains.values()))
                   or self.phase is Phase.AIRBORNE, "NAV_TAKEOFF accepted by every vehicle")

    def _on_start(self, ev: StartFormation, now_s: float) -> None:
        if not self._gate("start_formation", Trigger.REQ_START, ev.request_id):
            return
        if self.phase in ACTIVE_CONTROL:
            self._refuse(ev.request_id, f"start_formation: already flying in formation (phase {self.phase.value})")
            return
        if (self.phase, Trigger.REQ_START) not in TRANSITIONS:
            self._refuse(ev.request_id, f"start_formation: take off first (phase {self.phase.value})")
            return
        down = [s for s in self.plan.sysids if self.obs[s].is_down]
        if down:
            self._refuse(ev.request_id, f"start_formation: vehicles {down} are not flying")
            return
        self._resume, self._paused = (self._paused if self.phase is Phase.HOLD else None), None
        resumed = self._resume is not None
        self._fire(Trigger.REQ_START, now_s)
        what = "formation resumed" if resumed else "formation started"
        self._reply(ev.request_id, True, f"{what}: {len(self.plan.followers)} followers forming up "
                                         f"on leader {self.plan.leader}")

    def _on_hold(self, ev: Hold, now_s: float) -> None:
        if not self._gate("hold", Trigger.REQ_HOLD, ev.request_id):
            return
        if (self.phase, Trigger.REQ_HOLD) not in TRANSITIONS:
            over = self.phase in (Phase.DONE, Phase.FAILED) and self.policy.finishes
            self._refuse(ev.request_id, f"hold: the mission is over (phase {self.phase.value})" if over
                         else f"hold: nothing is flying (phase {self.phase.value})")
            return
        self._hold_why, self._hold_exclude = ev.reason, tuple(ev.exclude)
        self._failure = Failure(FailureKind.OPERATOR_HOLD, data={"reason": ev.reason}, uncommanded=tuple(ev.exclude))
        self._active_before = self.phase in ACTIVE_CONTROL
        if self.phase in ACTIVE_CONTROL:
            self._paused = _Pause(self._traj_time_s(now_s), now_s, flying=self.phase is Phase.FLY)
        target = self.policy.decisions[Decision.ON_HOLD_REQUEST]
        if self.phase is Phase.FAILED and target is Phase.FAILED:
            self._refuse(ev.request_id, f"hold: the mission is over (phase {self.phase.value})")
            return
        self._fire(Trigger.REQ_HOLD, now_s)
        if self.phase is Phase.FAILED:
            self._reply(ev.request_id, True, "the mission stopped; every vehicle holds")
            return
        started = f"holding {len(self.chains)} vehicles"
        self._wait(ev.request_id, started, lambda: all(c.done for c in self.chains.values()), "every vehicle holds")

    def _on_land(self, ev: Land, now_s: float) -> None:
        what = "RTL" if ev.rtl else "land"
        if not self._gate(what, Trigger.REQ_LAND, ev.request_id):
            return
        if (self.phase, Trigger.REQ_LAND) not in TRANSITIONS:
            self._refuse(ev.request_id, f"{what}: nothing to land (phase {self.phase.value})")
            return
        if self.phase is Phase.LAND and self._land.rtl == ev.rtl:
            self._reply(ev.request_id, True, "returning already" if ev.rtl else "landing already")
            return
        cause = None
        if self.policy.finishes:
            cause = Failure(FailureKind.OPERATOR_LAND, data={"what": what, "reason": ev.reason})
        self._land = _Land(ev.rtl, cause)
        self.result = None
        self._notice(NoticeKind.LANDING, what=what, reason=ev.reason)
        self._fire(Trigger.REQ_LAND, now_s)
        started = f"{'returning' if ev.rtl else 'landing'} {len(self.plan.sysids)} vehicles"
        self._wait(ev.request_id, started,
                   lambda: self.phase is not Phase.LAND or all(c.done for c in self.chains.values()),
                   f"{'RTL' if ev.rtl else 'LAND'} accepted by every vehicle")

    def _on_offsets(self, ev: SetOffsets, now_s: float) -> None:
        missing = [s for s in self.plan.followers if s not in ev.offsets]
        if missing:
            self._refuse(ev.request_id, f"set_shape: no offset for followers {missing}")
            return
        offsets: dict[int, Offset] = {s: ev.offsets[s] for s in self.plan.followers}
        problem = slot_problem(list(offsets.values()), self.plan.min_separation_m, self.plan.max_offset_m)
        if problem is not None:
            self._refuse(ev.request_id, f"set_shape: {problem}")
            return
        self.plan = replace(self.plan, offsets=offsets)
        self._notice(NoticeKind.OFFSETS, offsets={s: (o.dx_m, o.dy_m) for s, o in offsets.items()})
        self._reply(ev.request_id, True, "offsets set")

    def _on_readmit(self, ev: Readmit, now_s: float) -> None:
        s, v = ev.sysid, self.obs[ev.sysid]
        if s in self.plan.sysids:
            self._refuse(ev.request_id, f"readmit: vehicle {s} is in the formation")
            return
        if s not in self._lost:
            self._refuse(ev.request_id, f"readmit: vehicle {s} never flew in this formation")
            return
        if self.phase not in ACTIVE_CONTROL and self.phase is not Phase.HOLD:
            self._refuse(ev.request_id, f"readmit: the formation is not flying (phase {self.phase.value})")
            return
        if not v.connected or v.autopilot_error is not None:
            self._refuse(ev.request_id, f"readmit: vehicle {s}: {v.autopilot_error or 'link lost (no HEARTBEAT)'}")
            return
        if v.is_down or v.pose is None:
            self._refuse(ev.request_id, f"readmit: vehicle {s} is not flying (take it off first: takeoff for "
                                        f"vehicle {s})")
            return
        followers = (*self.plan.followers, s)
        offsets = {f: self.plan.offsets[f] for f in self.plan.followers if f in self.plan.offsets}
        if s in self.plan.offsets:
            offsets[s] = self.plan.offsets[s]
        if set(offsets) != set(followers) or slot_problem(list(offsets.values()), self.plan.min_separation_m,
                                                          self.plan.max_offset_m) is not None:
            # Its old slot is gone (the slots were recomputed after a failover) or now too close to
            # another: the shape's slots for the larger set, in the followers' order.
            offsets = dict(zip(followers, offsets_for(self.plan.shape, len(followers)), strict=True))
        problem = slot_problem(list(offsets.values()), self.plan.min_separation_m, self.plan.max_offset_m)
        if problem is not None:
            self._refuse(ev.request_id, f"readmit: vehicle {s}: {problem}")
            return
        self.plan = replace(self.plan, followers=followers, offsets=offsets)
        self._lost = tuple(x for x in self._lost if x != s)
        self.law_states.pop(s, None)
        if self.phase in ACTIVE_CONTROL:  # (a held formation asks for the mode when it resumes)
            self._velocity_mode_at_s[s] = now_s + v.prestream_s
        slot = offsets[s]
        self._notice(NoticeKind.FOLLOWER_READMITTED, s, slot=(slot.dx_m, slot.dy_m), followers=list(followers))
        self._reply(ev.request_id, True,
                    f"vehicle {s} re-admitted: flying to its slot ({slot.dx_m:g}, {slot.dy_m:g}) m")

    def _on_vehicle_commands(self, ev: VehicleCommands, now_s: float) -> None:
        for s in ev.sysids:
            v = self.obs[s]
            if s not in self.plan.sysids:
                known = ", ".join(map(str, self.plan.sysids))
                self._refuse(ev.request_id, f"vehicle {s} is not in this fleet (vehicles {known})")
                return
            if not v.heard:
                self._refuse(ev.request_id, f"vehicle {s}: not heard yet (no HEARTBEAT)")
                return
            if v.autopilot_error is not None:
                self._refuse(ev.request_id, f"vehicle {s}: {v.autopilot_error}")
                return
            if not v.connected:
                self._refuse(ev.request_id, f"vehicle {s}: link lost (no HEARTBEAT)")
                return
        if ev.take_over and self.phase in ACTIVE_CONTROL:
            who = f"vehicle {ev.sysids[0]}" if len(ev.sysids) == 1 else "every vehicle"
            reason = (f"{who} taken over by the operator ({ev.verb})" if len(ev.sysids) == 1
                      else f"{ev.verb} for {who} by the operator")
            self._on_hold(Hold(reason, exclude=ev.sysids), now_s)
        chains = []
        for s in ev.sysids:
            alt = ev.takeoff_alt_m
            steps = ev.actions if alt is None else act.takeoff_steps(alt, armed=self.obs[s].armed)
            chains.append(Chain(s, list(steps)))
        for c in chains:
            self._requests[id(c)] = c
        self._advance_chains(chains, now_s)
        if not ev.request_id:
            return
        request_id = ev.request_id

        def check() -> Reply | None:
            if not all(c.done or c.failed for c in chains):
                return None
            for c in chains:
                self._requests.pop(id(c), None)
            errors = [failure_text(_command_failure(c.error)) for c in chains if c.error is not None]
            if errors:
                return Reply(request_id, False, "; ".join(errors))
            return Reply(request_id, True, ev.done_text)

        self._waiters.append(_Waiter(request_id, check))

    _HANDLERS: ClassVar[dict[type, Callable[[Mission, Any, float], None]]] = {
        Tick: _on_tick,
        CommandResult: _on_result,
        VehicleExited: _on_exited,
        Interrupt: _on_interrupt,
        Arm: _on_arm,
        Takeoff: _on_takeoff,
        StartFormation: _on_start,
        Hold: _on_hold,
        Land: _on_land,
        SetOffsets: _on_offsets,
        Readmit: _on_readmit,
        VehicleCommands: _on_vehicle_commands,
    }


def _command_failure(r: CommandResult) -> Failure:
    return Failure(FailureKind.COMMAND_FAILED, r.sysid, {"command": r.command or str(r.action), "detail": r.detail,
                                                         "action": r.action.kind.value, "result": r.result,
                                                         "said": r.said})


# -- pure predicates ----------------------------------------------------------------------------------
def is_up(v: VehicleObs, alt_m: float) -> bool:
    """Take-off complete: IN_AIR (ArduPilot ends TAKEOFF at the altitude), else by altitude."""
    alt = v.relative_alt_m
    if v.landed_state is not None and v.landed_state is not LandedState.UNDEFINED:
        return v.landed_state is LandedState.IN_AIR and alt is not None and alt > 0.5 * alt_m
    return alt is not None and alt >= UP_FRACTION * alt_m


def formed_up(errors_m: Mapping[int, float], tolerance_m: float) -> bool:
    return bool(errors_m) and all(e < tolerance_m for e in errors_m.values())


__all__ = ["Chain", "Mission", "MissionResult", "Setpoint", "formed_up", "is_up"]
