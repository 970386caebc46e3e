"""The formation phases: form-up and fly, the control step both run, and what happens when a
vehicle of the formation is lost (failover and empty slots).

- form_up: the followers run the law while the leader holds the trajectory's start at rest (a
  resumed flight: where its trajectory was, at rest); PX4: setpoints stream ``prestream_s`` before
  OFFBOARD is asked for; fly starts when every follower is within ``form_up_tolerance_m`` of its slot;
- fly: the leader tracks the trajectory; ends ``duration_s`` of formation flight after its start;
- the control step (``step``): ask for the velocity mode when due, then supervision (separation,
  fell out, left the mode), then ``control.control``: setpoints out, the flight recorded;
- a lost leader is replaced by the next successor that can lead, a lost follower leaves its slot
  empty, when the plan says so (``degrade``); otherwise the fleet holds.

THE place between the law and the wire is ``step``: what ``control.control`` returns passes the
safety filter (``avoidance``, ``Ctx.emit_setpoints``) and is what the vehicles are sent.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from formation.mission import actions as act
from formation.mission import failures as fd
from formation.mission.commands import Retry
from formation.mission.context import Ctx, Entry, Flight, Go, HoldOrder, LandOrder, Pause, Unit, failed
from formation.mission.control import control, stop_setpoints
from formation.mission.effects import (
    AssignCause,
    Failure,
    FailureKind,
    FellOut,
    HoldCause,
    LandCause,
    Notice,
    NoticeKind,
    Severity,
)
from formation.mission.observation import Pose
from formation.mission.phases import ACTIVE_CONTROL, Phase, Trigger
from formation.mission.record import FlightRecord
from formation.mission.slots import current_shape, fly_due_changes, reassign
from formation.mission.stick import Stick, leader_velocity
from formation.mission.supervision import fell_out, left_mode, too_close
from formation.trajectory import Trajectory, TrajectorySample


def formed_up(errors_m: Mapping[int, float], tolerance_m: float) -> bool:
    return bool(errors_m) and all(e < tolerance_m for e in errors_m.values())


class Shifted:
    """A trajectory moved by a fixed NED offset (a failover re-anchors it on the new leader)."""

    def __init__(self, inner: Trajectory, shift_ned_m: tuple[float, float, float]) -> None:
        self.t0_s = inner.t0_s
        self._inner, self._shift = inner, shift_ned_m

    def sample(self, t_s: float) -> TrajectorySample:
        s = self._inner.sample(t_s)
        p, d = s.pos_ned_m, self._shift
        return TrajectorySample((p[0] + d[0], p[1] + d[1], p[2] + d[2]), s.vel_ned_m_s, s.acc_ned_m_s2, s.yaw_rad,
                                s.yaw_rate_rad_s)


def anchored(trajectory: Trajectory, t_s: float, pose: Pose) -> Shifted:
    """``trajectory`` moved so that its point at ``t_s`` is where ``pose`` is (a failover's new
    leader, the leader the virtual stick let go): nobody flies back to where it was."""
    ref = trajectory.sample(t_s).pos_ned_m
    return Shifted(trajectory, (pose.n_m - ref[0], pose.e_m - ref[1], pose.d_m - ref[2]))


class AtRest:
    """A trajectory frozen at one instant, at rest: a resumed flight forms up on this."""

    def __init__(self, inner: Trajectory, t_s: float) -> None:
        self.t0_s = inner.t0_s
        s = inner.sample(t_s)
        self._sample = TrajectorySample(s.pos_ned_m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), s.yaw_rad, 0.0)

    def sample(self, t_s: float) -> TrajectorySample:
        return self._sample


class FormUp(Unit):
    retry = Retry.UNANSWERED

    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        m.commands.set_phase({}, m.obs, now_s)
        self.resume = entry.pause  # the flight this form-up resumes (None: a new formation)
        f = m.flight
        if self.resume is not None:  # the same flight goes on: same record, same clock, the held time not counted
            f.held_s += now_s - self.resume.since_s
            f.traj_t0_s = self.resume.traj_t_s
        else:
            f = m.flight = Flight(f.trajectory, formation_start_s=now_s, record=FlightRecord(m.roster.followers))
            reassign(m, AssignCause.FORM_UP, _leader_start(m))
        f.fly_start_s = None
        f.law_states = {}
        f.last_control = None
        f.stick = None
        f.velocity_mode_at_s = {s: now_s + m.obs[s].prestream_s for s in m.roster.commanded
                                if not m.obs[s].in_velocity_control}

    def tick(self, m: Ctx, now_s: float) -> Go | None:
        f = m.flight
        _stick(m, now_s)
        if self.resume is not None and self.resume.flying:
            # A resumed flight forms up where its trajectory was, at rest.
            go = step(m, now_s, 0.0, AtRest(f.trajectory, self.resume.traj_t_s))
        else:
            # Before t0 every trajectory holds its start pose at rest.
            go = step(m, now_s, f.trajectory.t0_s - 1.0)
        if go is not None:
            return go
        elapsed = m.elapsed_s(now_s)
        errors = f.record.latest_error_m(m.roster.followers)
        in_control = not f.velocity_mode_at_s and all(m.obs[s].in_velocity_control for s in m.roster.commanded)
        if elapsed >= m.plan.form_up_min_s and in_control and formed_up(errors, m.plan.form_up_tolerance_m):
            return Go(Trigger.FORMED, Entry(pause=self.resume))
        if elapsed > m.plan.form_up_timeout_s:
            worst = max(errors.items(), key=lambda kv: kv[1]) if errors else (None, math.nan)
            return failed(Failure(FailureKind.FORM_UP_TIMEOUT, worst[0],
                                  fd.FormUpTimeout(worst[1], m.plan.form_up_timeout_s)))
        return None


def _leader_start(m: Ctx) -> tuple[float, float, float, float]:
    """Where the leader is during the form-up (north, east, down m; yaw rad): the trajectory's start,
    or an external leader's pose now (it flies on: the slots are given from where it is)."""
    pose = m.obs[m.roster.leader].pose
    if m.roster.external_leader and pose is not None:
        return (pose.n_m, pose.e_m, pose.d_m, pose.yaw_rad)
    start = m.flight.trajectory.sample(m.flight.trajectory.t0_s - 1.0)
    return (*start.pos_ned_m, start.yaw_rad)


class Fly(Unit):
    retry = Retry.UNANSWERED

    def __init__(self, m: Ctx, entry: Entry, now_s: float) -> None:
        m.flight.fly_start_s = now_s
        if entry.pause is not None and not entry.pause.flying:
            m.flight.traj_t0_s = 0.0  # held during the first form-up: the trajectory starts now

    def tick(self, m: Ctx, now_s: float) -> Go | None:
        fly_due_changes(m, now_s)
        stick = _stick(m, now_s)
        go = step(m, now_s, m.flight.traj_time_s(now_s) if stick is None else stick.traj_t_s)
        if go is not None or stick is not None:   # (the stick's time is not formation flight)
            return go
        # A route ends where it ends: its duration counts on the trajectory's clock (the form-up
        # before it does not shorten it); other kinds count formation flight time.
        route = m.plan.trajectory.kind == "waypoints"
        flown = m.flight.traj_time_s(now_s) - m.flight.trajectory.t0_s if route else m.flight.flown_s(now_s)
        if flown >= m.plan.duration_s:
            m.notice(NoticeKind.FLIGHT_COMPLETE, duration_s=m.plan.duration_s)
            return Go(Trigger.FLIGHT_COMPLETE, Entry(hold=HoldOrder(HoldCause.FLIGHT_COMPLETE)))
        return None


def step(m: Ctx, now_s: float, t_traj_s: float, trajectory: Trajectory | None = None) -> Go | None:
    """One control step of the formation at trajectory time ``t_traj_s``: setpoints out, or the
    transition a failure makes (None: go on)."""
    f = m.flight
    assert f.formation_start_s is not None
    for s, at in list(f.velocity_mode_at_s.items()):
        if now_s >= at:
            del f.velocity_mode_at_s[s]
            m.commands.add_phase(s, [act.VELOCITY_MODE], m.obs, now_s)
    settling = set(f.velocity_mode_at_s)
    for s, c in m.commands.phase.items():
        if not c.done or c.done_at_s is None or m.obs[s].last_heartbeat_s <= c.done_at_s:
            settling.add(s)  # the mode was just acknowledged: the next HEARTBEAT shows it (1 Hz)
    close = too_close(m.plan, m.roster, m.obs)
    if close is not None:
        return failed(close)  # never degraded: nobody may fly on into a collision
    out_of_it = fell_out(m.roster, m.obs, settling) or left_mode(m.roster, m.obs, settling)
    if out_of_it is not None:
        return _leader_down(m, out_of_it) or degrade(m, out_of_it, now_s)
    lp = m.obs[m.roster.leader].pose
    override = leader_velocity(f.stick, lp.yaw_rad) if f.stick is not None and lp is not None else None
    out = control(m.plan, m.roster, m.obs, trajectory or f.trajectory, t_traj_s, f.law_states,
                  now_s - f.formation_start_s, override)
    if out is None:
        m.emit_setpoints(stop_setpoints(s for s in m.roster.commanded if m.obs[s].autopilot_error is None), now_s)
        return None
    f.law_states = out.law_states
    f.last_control = out
    f.record.add(now_s - f.formation_start_s, out)
    m.emit_setpoints(out.setpoints, now_s)  # through the safety filter, to the vehicles' frames
    return None


def _stick(m: Ctx, now_s: float) -> Stick | None:
    """The virtual stick in force (``stick``), or None; once its last nudge lapses the trajectory
    is re-anchored on where the leader is, at the time it paused at, and resumes from there."""
    f = m.flight
    st = f.stick
    if st is None or now_s < st.until_s:
        return st
    f.stick = None
    pose = m.obs[m.roster.leader].pose
    if pose is not None:
        f.trajectory = anchored(f.trajectory, st.traj_t_s, pose)
    if f.fly_start_s is not None:
        f.traj_t0_s, f.fly_start_s = st.traj_t_s, now_s
    f.held_s += now_s - st.since_s
    m.notice(NoticeKind.STICK, m.roster.leader, taken=False)
    return None


def _leader_down(m: Ctx, failure: Failure) -> Go | None:
    """An external leader that lands, is on the ground or disarmed (its mission ended, its pilot landed
    it): the followers land when the plan says so (a normal end); None: handled as any fall-out."""
    r = m.roster
    down = isinstance(failure.data, fd.FellOutOf) and failure.data.what is not FellOut.FALLING
    if not (r.external_leader and failure.sysid == r.leader and down and m.plan.leader_landed == "land"):
        return None
    announce = Notice(NoticeKind.LANDING, Severity.INFO, None, {"rtl": False, "cause": LandCause.LEADER_LANDED})
    return Go(Trigger.LEADER_LANDED, Entry(land=LandOrder(False), announce=announce))


# -- losing a vehicle in the formation: failover and gaps ------------------------------------------
def _can_lead(m: Ctx, sysid: int, failure: Failure) -> bool:
    v = m.obs[sysid]
    return (sysid in m.roster.followers and sysid not in failure.uncommanded and v.connected and v.armed
            and v.in_velocity_control and v.pose is not None and not v.is_down)


def degrade(m: Ctx, failure: Failure, now_s: float) -> Go | None:
    """In the formation, a lost leader is replaced by its successor and a lost follower leaves
    its slot empty (None: fly on), when the plan says so; otherwise the failure (the fleet holds)."""
    s = failure.sysid
    if m.phase not in ACTIVE_CONTROL or s is None:
        return failed(failure)
    r = m.roster
    if s == r.leader:
        successor = next((c for c in r.successors if _can_lead(m, c, failure)), None)
        return failed(failure) if successor is None else _failover(m, successor, failure, now_s)
    if s in r.followers and m.plan.drop_lost_followers and len(r.followers) > 1:
        m.roster = r.without_follower(s)
        m.notice(NoticeKind.FOLLOWER_DROPPED, s, Severity.WARNING, failure=failure,
                 followers=list(m.roster.followers))
        return None
    return failed(failure)


def _failover(m: Ctx, new: int, failure: Failure, now_s: float) -> Go:
    """The successor leads from where it is: the trajectory is re-anchored on it (nobody flies
    to where the lost leader was, perhaps still hovering) and the slots are recomputed for the
    remaining followers, in their order; the formation forms up again, then flies on."""
    f, old = m.flight, m.roster.leader
    flying = m.phase is Phase.FLY
    traj_t = f.traj_time_s(now_s) if flying else f.trajectory.t0_s - 1.0
    pose = m.obs[new].pose
    assert pose is not None
    f.trajectory = anchored(f.trajectory, traj_t, pose)
    m.roster = m.roster.led_by(new, current_shape(m))
    reassign(m, AssignCause.FAILOVER, (pose.n_m, pose.e_m, pose.d_m, pose.yaw_rad))
    m.notice(NoticeKind.LEADER_CHANGED, new, Severity.WARNING, old=old, new=new, failure=failure,
             followers=list(m.roster.followers))
    m.emit_setpoints(stop_setpoints(m.roster.sysids), now_s)  # everyone stops while the slots change
    return Go(Trigger.FAILOVER, Entry(pause=Pause(traj_t, now_s, flying=flying)))
