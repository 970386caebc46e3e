"""The ending phases: hold, land, failed, done.

- hold: every flying vehicle of the formation that can be reached stops (BRAKE / AUTO.LOITER); a
  held formation flight can be resumed where it was; the automatic mission lands after
  ``hold_timeout_s`` with no word;
- land: LAND (or RTL) on every armed vehicle of the formation, sent again until it is down, but
  those left to land by themselves (found landing or returning), which are watched until landed and
  disarmed; in turns when the safety filter is on (``staging``: nobody descends onto a lower
  vehicle, nobody returns across another's way; the others hold meanwhile); then done (or, in the
  operator's mission, ready again);
- failed: every airborne vehicle that can be reached holds (zero-velocity setpoints at once when
  the formation was flying, then BRAKE / AUTO.LOITER); the automatic mission ends once the holds
  are acknowledged (or after ``HOLD_WAIT_S``);
- done: the result.
"""

from __future__ import annotations

from collections.abc import Mapping

from formation.mission import actions as act
from formation.mission import failures as fd
from formation.mission.commands import Retry
from formation.mission.context import Ctx, Entry, Go, LandOrder, MissionResult, Unit
from formation.mission.control import stop_setpoints
from formation.mission.effects import Failure, FailureKind, LandCause, Notice, NoticeKind, Severity
from formation.mission.phases import ACTIVE_CONTROL, Phase, Trigger
from formation.mission.staging import NE, Point, clear_to_land, clear_to_return

HOLD_WAIT_S = 5.0  # after a failure, how long to wait for the holds' acknowledgements


class Hold(Unit):
    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        self.order = entry.hold
        self.paused = entry.pause  # the formation flight to resume (start_formation), if any
        m.commands.set_phase({s: (act.HOLD,) for s in m.flying_reachable(self.order.exclude)}, m.obs, now_s)
        lands = m.target(Trigger.HOLD_TIMEOUT) is Phase.LAND
        m.notice(NoticeKind.HOLD, cause=self.order.cause, **self.order.data,
                 timeout_s=m.plan.hold_timeout_s if lands else None)

    def tick(self, m: Ctx, now_s: float) -> Go | None:
        if m.elapsed_s(now_s) <= m.plan.hold_timeout_s:
            return None
        self.paused = None  # held too long to resume: a start is a new formation
        timeout_s = m.plan.hold_timeout_s
        rtl = m.plan.end_action == "rtl"
        cause = Failure(FailureKind.HOLD_TIMEOUT, None, fd.HoldTimeout(timeout_s))
        announce = Notice(NoticeKind.LANDING, Severity.WARNING, None,
                          {"rtl": rtl, "cause": LandCause.HOLD_TIMEOUT, "timeout_s": timeout_s})
        return Go(Trigger.HOLD_TIMEOUT, Entry(land=LandOrder(rtl, cause), announce=announce))


class Land(Unit):
    retry = Retry.UNTIL_DOWN

    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        self.order = entry.land
        self.action = act.RTL if self.order.rtl else act.LAND
        # Every armed vehicle, on the ground too: one that was told to take off may still be on the
        # ground (a land asked for a moment after NAV_TAKEOFF), and would climb and hover after it
        # (seen in CI: two vehicles at 5 m for the whole land timeout). LAND on the ground lands at once.
        # Not those left to land by themselves (found landing or returning): their autopilot lands them.
        todo = [s for s in m.roster.commanded if m.obs[s].autopilot_error is None and m.obs[s].heard
                and m.obs[s].armed and s not in m.left_to_land]
        # With the safety filter on, in turns (formation.mission.staging): a vehicle lands once nobody
        # below it is within the safety radius, returns once its way home is clear; the others hold.
        self.waiting = set(todo) if m.plan.safety_filter else set()
        self.returning: dict[int, tuple[NE, NE]] = {}  # RTL: sysid -> its leg home (from, home)
        m.commands.set_phase({} if self.waiting else {s: (self.action,) for s in todo}, m.obs, now_s)
        if self.waiting:
            self._release(m, now_s)
            if self.waiting:
                m.notice(NoticeKind.STAGED, what="rtl" if self.order.rtl else "land",
                         waiting=[s for s in m.roster.sysids if s in self.waiting])

    def _release(self, m: Ctx, now_s: float) -> None:
        """LAND (RTL) for each waiting vehicle that may go now; HOLD for those that may not."""
        r = m.plan.safety_radius_m
        where = {s: p.pos_ned_m for s in m.plan.sysids
                 if (p := m.obs[s].pose) is not None and m.obs[s].heard and not m.obs[s].is_down}
        self.returning = {s: leg for s, leg in self.returning.items() if s in where}
        order = [s for s in m.roster.sysids if s in self.waiting]
        for s in order:
            home = m.homes.get(s)
            if s not in where:
                go, action = True, self.action  # on the ground, or not seen: nothing to stage
            elif self.order.rtl:
                go, action = home is not None and clear_to_return(s, where, home, self.returning, r), act.RTL
            else:
                go, action = clear_to_land(s, where, r), act.LAND
            if go:
                self._go(m, s, action, now_s, where, home)
        if self.order.rtl and self.waiting and not self.returning:
            # Nobody returning and nobody can start (each way home crosses another): the first that
            # may descend lands where it is, so that the others' ways clear.
            lander = next((x for x in order if x in self.waiting and x in where and clear_to_land(x, where, r)), None)
            if lander is not None:
                self._go(m, lander, act.LAND, now_s, where, None)
        for s in self.waiting:
            if s not in m.commands.phase:
                m.commands.add_phase(s, (act.HOLD,), m.obs, now_s)

    def _go(self, m: Ctx, s: int, action: act.Action, now_s: float, where: Mapping[int, Point],
            home: NE | None) -> None:
        self.waiting.discard(s)
        m.commands.add_phase(s, (action,), m.obs, now_s)
        if action is act.RTL and s in where and home is not None:
            self.returning[s] = ((where[s][0], where[s][1]), home)

    def tick(self, m: Ctx, now_s: float) -> Go | None:
        if self.waiting:
            self._release(m, now_s)
        # Down, and every armed vehicle's LAND/RTL taken (an armed one on the ground may be taking off);
        # those left to land by themselves, disarmed too (their autopilot has finished).
        if m.all_down() and all(c.done or not m.obs[c.sysid].armed for c in m.commands.phase.values()) and (
                not any(m.obs[s].armed for s in m.left_to_land)):
            if m.target(Trigger.ALL_DOWN) is Phase.READY:
                m.notice(NoticeKind.ALL_DOWN, n=len(m.roster.commanded))
            return Go(Trigger.ALL_DOWN, Entry(land=self.order))
        if m.elapsed_s(now_s) > m.plan.land_timeout_s:
            airborne = [s for s in m.roster.commanded if not m.obs[s].is_down]
            stays = m.target(Trigger.LAND_TIMEOUT) is Phase.FAILED  # the operator's: held, not over
            return Go(Trigger.LAND_TIMEOUT, Entry(failure=Failure(FailureKind.LAND_TIMEOUT, None, fd.LandTimeout(
                tuple(airborne), m.plan.land_timeout_s if stays else None))))
        return None


class Failed(Unit):
    ticks = False

    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        failure = entry.failure
        assert failure is not None
        holders = m.flying_reachable(failure.uncommanded, need_down_check=False)
        m.emit(Notice(NoticeKind.FAILED, Severity.ERROR, failure.sysid, {"holding": holders}, failure=failure))
        m.result = MissionResult(False, failure, m.interrupted)
        m.commands.set_phase({s: (act.HOLD,) for s in holders}, m.obs, now_s)
        if entry.previous in ACTIVE_CONTROL:
            # Stop at once (the hold modes follow when acknowledged): zero velocity and yaw rate.
            m.emit_setpoints(stop_setpoints(s for s in holders if m.obs[s].in_velocity_control), now_s)
        self.hold_until_s = now_s + HOLD_WAIT_S


class Done(Unit):
    ticks = False

    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        m.commands.set_phase({}, m.obs, now_s)
        if entry.failure is not None:  # a land timeout, an interrupt before anything flew
            m.result = MissionResult(False, entry.failure, m.interrupted)
        elif m.result is None:
            cause = entry.land.cause
            m.result = MissionResult(cause is None, cause, m.interrupted, landed=len(m.roster.commanded),
                                     left_to_land=len(m.left_to_land))
        r = m.result
        m.emit(Notice(NoticeKind.FINISHED, Severity.INFO if r.ok else Severity.WARNING, None,
                      {"ok": r.ok, "landed": r.landed, "left_to_land": r.left_to_land}, failure=r.failure))
