"""The ground phases: connect, preflight (and reacquiring a fleet already flying), ready, arm,
armed, take-off, airborne. Each is a ``context.Unit``: made on entering its phase, dropped on
leaving it, its data its own.

- connect: every configured vehicle heard, with an autopilot the shell can speak;
- preflight: every vehicle ready to arm (``observation.NotReady``) and the formation frame
  known; then the frame is frozen (``LockFrame``). A fleet found already flying (the ground station
  restarted) is taken over as it is: nothing is armed, taken off or moved;
- arm: take-off mode and ARM, per vehicle (a ``commands.Chain`` each);
- takeoff: take off to each vehicle's altitude after its stagger delay; a vehicle is up when it
  says IN_AIR (ArduPilot ends its take-off at the altitude) or, without a landed state, at 95 % of
  the altitude. No setpoint goes to anybody before everyone is up: on ArduPilot a setpoint during
  the take-off abandons it;
- ready / armed / airborne: the operator's mission waits there for a request.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from formation.mission import actions as act
from formation.mission import failures as fd
from formation.mission.commands import Retry
from formation.mission.context import Ctx, Entry, Go, HoldOrder, LandOrder, Unit, failed
from formation.mission.effects import (
    Failure,
    FailureKind,
    FellOut,
    HoldCause,
    LandCause,
    LockFrame,
    Notice,
    NoticeKind,
    Severity,
)
from formation.mission.observation import LandedState, NotReady, VehicleObs
from formation.mission.phases import Phase, Trigger
from formation.mission.staging import layer_released, takeoff_layers
from formation.mission.supervision import fell_out_failure

UP_FRACTION = 0.95  # take-off done at this fraction of the altitude when there is no landed state
WAITING_EVERY_S = 1.0  # preflight says what it waits for at most this often


def is_up(v: VehicleObs, alt_m: float) -> bool:
    """Take-off complete: IN_AIR (ArduPilot ends TAKEOFF at the altitude), else by altitude."""
    alt = v.relative_alt_m
    if v.landed_state is not None and v.landed_state is not LandedState.UNDEFINED:
        return v.landed_state is LandedState.IN_AIR and alt is not None and alt > 0.5 * alt_m
    return alt is not None and alt >= UP_FRACTION * alt_m


# What the mission needs of a leader it does not command (kind "external"): to see it, not to arm it.
_SEEING = frozenset({NotReady.NOT_HEARD, NotReady.UNKNOWN_AUTOPILOT, NotReady.NO_POSITION, NotReady.NO_ATTITUDE})


def preflight_problems(m: Ctx) -> dict[int, tuple[NotReady, ...]]:
    """Vehicles that are not ready, with why; empty when all are. An external leader need only be
    seen (heard, with a position and an attitude): it is not armed by the mission."""
    out = {s: m.obs[s].not_ready if m.obs[s].heard else (NotReady.NOT_HEARD,) for s in m.roster.sysids}
    if m.roster.external_leader:
        out[m.roster.leader] = tuple(w for w in out[m.roster.leader] if w in _SEEING)
    if not m.obs.frame_known:
        out[m.roster.leader] = (*out[m.roster.leader], NotReady.NO_FRAME)
    return {s: why for s, why in out.items() if why}


class Connect(Unit):
    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        pass

    def tick(self, m: Ctx, now_s: float) -> Go | None:
        missing = [s for s in m.roster.sysids if not m.obs[s].heard]
        unsupported = [v for v in m.obs if v.heard and v.autopilot_error is not None]
        if unsupported:
            v = unsupported[0]
            return failed(Failure(FailureKind.UNSUPPORTED_AUTOPILOT, v.sysid,
                                  fd.UnsupportedAutopilot(v.autopilot_error or "")))
        if not missing:
            m.notice(NoticeKind.ALL_HEARD, n=len(m.roster.sysids))
            return Go(Trigger.ALL_HEARD)
        if m.elapsed_s(now_s) > m.plan.connect_timeout_s:
            return failed(Failure(FailureKind.NOT_HEARD, None, fd.NotHeard(tuple(missing), m.plan.connect_timeout_s)))
        return None


class Preflight(Unit):
    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        self.waiting_for: dict[int, tuple[NotReady, ...]] = {}  # what was said last
        self.said_s = -math.inf

    def tick(self, m: Ctx, now_s: float) -> Go | None:
        problems = preflight_problems(m)
        airborne = [s for s in m.roster.commanded if m.obs[s].heard and not m.obs[s].is_down]
        if airborne and all(m.obs[s].heard for s in m.roster.sysids) and m.obs.frame_known:
            return _reacquire(m, airborne)
        if not problems:
            aligned = _align(m, now_s)
            if aligned is not True:
                return aligned or None
            if m.roster.external_leader and m.obs[m.roster.leader].is_down:
                problems = {m.roster.leader: (NotReady.NOT_AIRBORNE,)}  # its flyer takes it off; then ours
        if not problems:
            m.emit(LockFrame())
            m.homes = {s: (p.n_m, p.e_m) for s in m.roster.sysids if (p := m.obs[s].pose) is not None}
            m.notice(NoticeKind.PREFLIGHT_PASSED, waiting=m.target(Trigger.PREFLIGHT_PASSED) is Phase.READY)
            return Go(Trigger.PREFLIGHT_PASSED)
        if m.started_s is not None and now_s - m.started_s > m.plan.preflight_timeout_s:
            return failed(Failure(FailureKind.PREFLIGHT_TIMEOUT, None,
                                  fd.PreflightTimeout(problems, m.plan.preflight_timeout_s)))
        if problems != self.waiting_for and now_s - self.said_s >= WAITING_EVERY_S:
            # Say what the fleet is waiting for when it changes (a cold start takes ~40 s); at most
            # once a second, so vehicles a tick apart do not print the same line twice.
            m.notice(NoticeKind.WAITING, problems=problems)
            self.waiting_for, self.said_s = problems, now_s
        return None


def _align(m: Ctx, now_s: float) -> Go | bool:
    """The fleet's frames measured on the ground (``datum``): True when done (and said), False while
    the window fills, or the failure of a vehicle whose position disagrees beyond the limits."""
    d = m.datum
    if d.settled:
        return True
    if m.roster.external_leader and not m.obs[m.roster.leader].is_down and d.plan is not None:
        d.settled = True  # the leader already flies: nothing on the ground to measure it against
        m.notice(NoticeKind.FRAMES_NOT_ALIGNED, severity=Severity.WARNING, why="leader_airborne")
        return True
    outcome = d.settle(m.roster.leader, now_s)
    if isinstance(outcome, Failure):
        return failed(outcome)
    if outcome and d.plan is not None:
        if d.plan.align:
            m.notice(NoticeKind.FRAMES_ALIGNED, corrections=dict(d.applied), measured=dict(d.measured or {}),
                     window_s=d.plan.window_s, samples=len(d.samples))
        else:
            m.notice(NoticeKind.FRAMES_NOT_ALIGNED, why="off", measured=dict(d.measured or {}))
    return outcome


def _reacquire(m: Ctx, airborne: list[int]) -> Go:
    """A fleet already in the air (the ground station restarted): a vehicle its autopilot lands or
    returns (a failsafe, a pilot, another station) is left to finish, not commanded, and watched until
    down; for the rest the plan says what then (hold, land, or fly the formation when every vehicle
    hovers); with nobody else in the air the mission lands (it watches them land). The operator's
    mission waits airborne."""
    if not m.datum.settled and m.datum.plan is not None:
        m.datum.settled = True   # nothing on the ground to measure: each flies on its own datum
        m.notice(NoticeKind.FRAMES_NOT_ALIGNED, severity=Severity.WARNING, why="airborne")
    m.emit(LockFrame())
    landing = [s for s in airborne if m.obs[s].in_landing_mode]
    m.left_to_land = frozenset(landing)
    hovering = [s for s in airborne if s not in m.left_to_land]
    if not hovering:
        trigger = Trigger.FOUND_AIRBORNE_LAND
    else:
        trigger = {"land": Trigger.FOUND_AIRBORNE_LAND, "hold": Trigger.FOUND_AIRBORNE}.get(m.plan.reacquire) or (
            Trigger.FOUND_AIRBORNE_FLY if len(hovering) == len(m.roster.commanded) else Trigger.FOUND_AIRBORNE)
    then = m.target(trigger)
    m.notice(NoticeKind.REACQUIRED, severity=Severity.WARNING, airborne=airborne, then=then,
             landing={s: m.obs[s].mode_name for s in landing})
    land = LandOrder(False, Failure(FailureKind.OPERATOR_LAND, None, fd.OperatorLand(False, LandCause.REACQUIRED)))
    if not hovering:
        land = LandOrder(False)  # nothing the station decides: the vehicles land as they were landing
    announce = Notice(NoticeKind.LANDING, Severity.INFO, None, {"rtl": False, "cause": LandCause.REACQUIRED})
    return Go(trigger, Entry(hold=HoldOrder(HoldCause.REACQUIRED), land=land,
                             announce=announce if then is Phase.LAND and hovering else None))


def takeoff_layers_of(m: Ctx) -> dict[int, int]:
    """Each vehicle's take-off layer (``staging.takeoff_layers``) from where it stands now; empty when
    the safety filter is off (the paper's common start: everyone at one point) or the homes are
    unknown."""
    homes = {s: (p.n_m, p.e_m) for s in m.roster.commanded if (p := m.obs[s].pose) is not None}
    if not m.plan.safety_filter or len(homes) != len(m.roster.commanded):
        return {}
    return takeoff_layers(homes, m.plan.safety_radius_m)


class Waiting(Unit):
    """Ready, armed or airborne: the operator's mission waits for a request; no command pending."""

    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        m.commands.set_phase({}, m.obs, now_s)


class Ready(Waiting):
    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        super().__init__(m, entry, now_s)
        m.result = None


class Armed(Waiting):
    def tick(self, m: Ctx, now_s: float) -> Go | None:
        disarmed = [s for s in m.roster.commanded if not m.obs[s].armed]
        if disarmed:
            m.notice(NoticeKind.DISARMED_ON_GROUND, sysids=disarmed)
            return Go(Trigger.DISARMED)
        return None


class Arm(Unit):
    retry = Retry.STARTING_UP

    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        self.then_takeoff = entry.then_takeoff  # the operator asked to take off: go on once armed
        self.takeoff_alt_m = entry.takeoff_alt_m
        m.result = None
        m.commands.set_phase({s: act.ARM_STEPS for s in m.roster.commanded}, m.obs, now_s)

    def tick(self, m: Ctx, now_s: float) -> Go | None:
        if m.commands.all_done() and all(m.obs[s].armed for s in m.roster.commanded):
            m.notice(NoticeKind.ALL_ARMED, n=len(m.roster.commanded))
            return Go(Trigger.ARMED_FOR_TAKEOFF if self.then_takeoff else Trigger.ARMED,
                      Entry(takeoff_alt_m=self.takeoff_alt_m))
        if m.elapsed_s(now_s) > m.plan.takeoff_timeout_s:
            return failed(Failure(FailureKind.ARM_TIMEOUT, None,
                                  fd.ArmTimeout(m.plan.takeoff_timeout_s, tuple(m.commands.refusals()))))
        return None


class Takeoff(Unit):
    retry = Retry.STARTING_UP

    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        alt_m = dict(entry.takeoff_alt_m or m.plan.takeoff_alt_m)
        self.up: set[int] = set()
        self.left_ground: set[int] = set()  # seen taking off
        # Homes closer than the safety radius: take off in layers, the highest first (staging).
        self.layers = takeoff_layers_of(m)
        layer_m = m.plan.safety_radius_m
        self.alt_m: Mapping[int, float] = {s: a + self.layers.get(s, 0) * layer_m for s, a in alt_m.items()}
        self.waiting = set(self.layers)  # layers not yet released
        if any(self.layers.values()):
            m.notice(NoticeKind.STAGED, what="takeoff", layers=dict(self.layers), layer_m=layer_m)
        # Armed, in the take-off mode (ARM_STEPS). ARM again right before NAV_TAKEOFF (accepted at
        # once when still armed): with a long stagger a vehicle may have auto-disarmed meanwhile
        # (DISARM_DELAY, 10 s on ArduCopter), and its take-off would be refused.
        m.commands.set_phase({}, m.obs, now_s)
        self._release(m, now_s)

    def _release(self, m: Ctx, now_s: float) -> None:
        """Take-off for every vehicle whose layer may go now (all of them without layers); each after
        its own delay from the phase's start."""
        start = m.phase_started_s if m.phase_started_s is not None else now_s
        up = {s: m.obs[s].relative_alt_m for s in self.layers}
        for s in m.roster.commanded:
            if s in self.waiting and not layer_released(self.layers[s], self.layers, up, m.plan.safety_radius_m):
                continue
            if s in self.waiting or s not in self.layers:
                self.waiting.discard(s)
                if s not in m.commands.phase:
                    m.commands.add_phase(s, (act.ARM, act.takeoff(self.alt_m[s])), m.obs, now_s,
                                         start + m.plan.takeoff_delay_s.get(s, 0.0))

    def tick(self, m: Ctx, now_s: float) -> Go | None:
        if self.waiting:
            self._release(m, now_s)
        for s in m.roster.commanded:
            chain = m.commands.phase.get(s)
            v = m.obs[s]
            if chain is None or not chain.done:
                continue
            if v.armed and v.landed_state in (LandedState.TAKEOFF, LandedState.IN_AIR):
                self.left_ground.add(s)
            elif s in self.left_ground and (not v.armed or v.landed_state is LandedState.LANDING):
                # Up and then down again (a failsafe, a pilot, a force-disarm): say so now, not
                # after the take-off timeout.
                how = FellOut.DISARMED if not v.armed else FellOut.LANDING
                return failed(fell_out_failure(m.roster, s, how, m.obs, in_takeoff=True))
            if s not in self.up and is_up(v, self.alt_m[s]):
                self.up.add(s)
                m.notice(NoticeKind.VEHICLE_UP, s, alt_m=v.relative_alt_m)
        if len(self.up) == len(m.roster.commanded):
            m.notice(NoticeKind.ALL_UP, waiting=m.target(Trigger.ALL_UP) is Phase.AIRBORNE)
            return Go(Trigger.ALL_UP)
        if m.elapsed_s(now_s) > m.plan.takeoff_timeout_s:
            down = sorted(set(m.roster.commanded) - self.up)
            return failed(Failure(FailureKind.TAKEOFF_TIMEOUT, None, fd.TakeoffTimeout(
                tuple(down), tuple(m.commands.refusals()), m.plan.takeoff_timeout_s)))
        return None
