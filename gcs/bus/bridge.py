"""The fleet bus over the real ground station: a ``StateSource`` and a ``CommandSink``.

``StationBridge`` sits between ``gcs.bus.GcsBus`` and the ground station's ``Fleet`` and
``Mission`` (it runs on the station's event loop, as the bus calls the sink there):

* state: every configured vehicle as a ``VehicleState`` in the formation frame (NED about
  the leader's home, extrapolated to now) with its link statistics (message rate and age per
  wall second, loss from sequence gaps, TIMESYNC round trip); the mission as a
  ``FormationStatus`` (phase, each follower's ex, ey, eψ, convergence, RMS so far and desired
  slot); STATUSTEXT, the mission log and warnings as ``Event``\\ s;
* commands: THIS is where a bus command enters the ground station. Every verb becomes a request
  of the mission (``formation.mission.events``): fleet-wide verbs the mission's own (arm,
  takeoff, start_formation, hold, land, RTL, set_shape), per-vehicle verbs (``sysid`` given)
  ``VehicleCommands``; the station hands them to its core (``gcs.core.station.StationCore``),
  whose mission runs them as commands through the one command path and answers with a
  ``Reply``, which the bridge awaits (a future, no polling). A vehicle taken over while the
  formation flies makes the mission hold the others first (so the formation law does not fight
  the operator). Replies carry the result or a clear error such as
  ``vehicle 3: MAV_CMD_NAV_TAKEOFF failed: MAV_RESULT_FAILED``.

The formatting pieces (``vehicle_state``, ``formation_status``, ``shape_offsets``) are plain
functions of the fleet and mission.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Mapping, Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.kinematics import body_to_ned
from formation.metrics import RunningRms
from formation.mission import actions as act
from formation.mission import events as mev
from formation.mission.effects import Notice, NoticeKind, Reply, Severity
from formation.mission.effects import ReplyKind as Answer
from formation.mission.machine import Mission
from formation.mission.phases import ACTIVE_CONTROL, Phase
from formation.mission.text import describe, reply_text
from formation.separation import Closest, SeparationMonitor
from formation.shapes import GENERATED_SHAPES, SHAPE_ALIASES, Offset, ShapeConfig, offsets_for, shape_kind
from gcs.bus.schema import (
    SEVERITY_INFO,
    SEVERITY_NOTICE,
    AssignCause,
    Autopilot,
    ClosestPair,
    CommandReply,
    CommandRequest,
    Event,
    EventKind,
    FollowerStatus,
    FormationStatus,
    LandedState,
    LeaderEstimate,
    LinkInfo,
    MissionPhase,
    ReplyKind,
    SlotAssignment,
    SlotsAssigned,
    VehicleState,
)
from gcs.core.station import StationCore
from gcs.mavlink.actions import UnknownModeError, mode_spec
from gcs.mavlink.adapters import ArduPilotAdapter
from gcs.mavlink.disarm import AutoDisarmWatch
from gcs.mavlink.fleet import Fleet, VehicleProxy
from gcs.mavlink.observe import is_airborne, landed_state

NAN = math.nan
COMMAND_WAIT_S = 8.0  # wall seconds a fleet-wide command waits for its ACKs before replying "in progress"
SHAPE_KINDS = GENERATED_SHAPES  # the names set_shape takes, with formation.shapes.SHAPE_ALIASES (one vocabulary)
FAILSAFE_STATES = {mavlink2.MAV_STATE_CRITICAL: "critical", mavlink2.MAV_STATE_EMERGENCY: "emergency"}
TAKEOVER_VERBS = ("land", "rtl", "hold", "set_mode", "disarm")


class BridgeError(Exception):
    """A command the bridge refuses before anything is sent (the text says why)."""


# -- pure pieces ---------------------------------------------------------------------------------
def autopilot_name(proxy: VehicleProxy) -> Autopilot:
    if proxy.adapter is None:
        return Autopilot.UNKNOWN
    return Autopilot.ARDUPILOT if isinstance(proxy.adapter, ArduPilotAdapter) else Autopilot.PX4


def bus_landed_state(proxy: VehicleProxy) -> LandedState:
    landed = landed_state(proxy)
    return LandedState.UNDEFINED if landed is None else LandedState[landed.name]


def vehicle_state(fleet: Fleet, sysid: int, now_s: float, speedup: float = 1.0,
                  rate_window_s: float = 2.0, auto_disarm_in_s: float | None = None,
                  correction: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> VehicleState:
    """One vehicle's bus state at ``now_s`` (sim seconds); link times and rates per wall second.
    ``auto_disarm_in_s``: the station's countdown (``AutoDisarmWatch``), sim seconds; ``correction``:
    what the fleet's alignment removes from its position (``formation.mission.datum``), NED m."""
    p = fleet[sysid]
    cn, ce, cd = correction
    st = fleet.state(sysid, now_s)
    att = p.attitude
    yaw = fleet.yaw(sysid, now_s)
    stats = fleet.link_stats(sysid)
    link = LinkInfo()
    if stats is not None:
        heard = stats.last_heard_s
        rtt = stats.rtt_smoothed_s
        link = LinkInfo(
            rate_hz=stats.message_rate_hz(now_s, rate_window_s) * speedup,
            loss_pct=100.0 * stats.loss_ratio,
            last_heard_s=None if math.isinf(heard) else max(0.0, (now_s - heard) / speedup),
            rtt_ms=None if rtt is None else 1000.0 * rtt / speedup,
            rtf=None if (rate := p.clock_rate.rate()) is None else rate * speedup,
        )
    system_status = p.heartbeat.system_status if p.heartbeat is not None else None
    return VehicleState(
        sysid=sysid,
        t_s=now_s,
        autopilot=autopilot_name(p),
        mode=p.mode_name if p.heard else "",
        armed=p.armed,
        landed_state=bus_landed_state(p),
        airborne=is_airborne(p),
        n_m=st.north_m - cn if st else NAN,
        e_m=st.east_m - ce if st else NAN,
        d_m=st.down_m - cd if st else NAN,
        vn_m_s=st.vn_m_s if st else NAN,
        ve_m_s=st.ve_m_s if st else NAN,
        vd_m_s=st.vd_m_s if st else NAN,
        roll_rad=att.roll_rad if att else NAN,
        pitch_rad=att.pitch_rad if att else NAN,
        yaw_rad=yaw if yaw is not None else NAN,
        gps_fix=p.gps_fix_type or 0,
        gps_sats=p.satellites or 0,
        battery_v=p.battery_voltage_v,
        battery_pct=None if p.battery_remaining_pct is None else float(p.battery_remaining_pct),
        prearm_ok=p.prearm_ok,
        failsafe=FAILSAFE_STATES.get(system_status, "") if system_status is not None else "",
        link=link,
        auto_disarm_in_s=auto_disarm_in_s,
        auto_disarm_delay_s=None if p.adapter is None else p.adapter.auto_disarm_delay_s,
        estimate=leader_estimate(fleet, sysid, now_s, correction),
    )


def leader_estimate(fleet: Fleet, sysid: int, now_s: float,
                    correction: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> LeaderEstimate | None:
    """The tracked (external) leader's estimate at ``now_s`` as the law sees it; None for the others."""
    est = fleet.leader_estimate(now_s) if sysid == fleet.leader_sysid else None
    if est is None:
        return None
    (n, e, d), (vn, ve, vd), (an, ae, ad) = est.pos_ned_m, est.vel_ned_m_s, est.acc_ned_m_s2
    cn, ce, cd = correction
    return LeaderEstimate(n - cn, e - ce, d - cd, vn, ve, vd, an, ae, ad, est.yaw_rad, est.yaw_rate_rad_s, est.age_s)


def slot_ne(leader_ne: tuple[float, float], leader_yaw_rad: float, offset: Offset) -> tuple[float, float]:
    """A follower's desired position: the leader plus its body-frame offset rotated by the leader's yaw."""
    dn, de = body_to_ned(offset.dx_m, offset.dy_m, leader_yaw_rad)
    return (leader_ne[0] + dn, leader_ne[1] + de)


def _fleet_rms(rms: dict[int, float]) -> float | None:
    return math.sqrt(sum(r * r for r in rms.values()) / len(rms)) if rms else None


def fly_elapsed_s(mission: Mission, now_s: float) -> float:
    """Seconds of formation flight: counts while the fly phase runs, then stays at the last
    control tick (it does not go on counting through a hold or the landing)."""
    if mission.fly_start_s is None:
        return 0.0
    if mission.phase is Phase.FLY:
        return max(0.0, now_s - mission.fly_start_s)
    rec = mission.record
    if not rec.t_s or mission.formation_start_s is None:
        return 0.0
    return max(0.0, mission.formation_start_s + rec.t_s[-1] - mission.fly_start_s)


def formation_status(mission: Mission, fleet: Fleet, now_s: float, shape: str,
                     rms: dict[int, float], rms_settled: dict[int, float] | None = None,
                     separation: SeparationMonitor | None = None,
                     interventions: Mapping[int, int] | None = None) -> FormationStatus:
    """The mission as a FormationStatus. ``rms``: per follower since formation start;
    ``rms_settled``: after the plan's ``settle_s`` (``formation.metrics.RunningRms.settled``);
    ``separation``: the station's (closest pair now and in the run); ``interventions``: the
    safety filter's per-vehicle counts."""
    plan, roster = mission.plan, mission.roster
    settled = rms_settled or {}
    active = mission.phase in ACTIVE_CONTROL or mission.phase is Phase.HOLD
    leader_st = fleet.state(roster.leader, now_s)
    leader_yaw = fleet.yaw(roster.leader, now_s)
    followers = []
    for s in roster.followers:
        errs = mission.record.errors.get(s)
        ex, ey, epsi = errs[-1] if errs and active else (NAN, NAN, NAN)
        slot: tuple[float | None, float | None] = (None, None)
        if leader_st is not None and leader_yaw is not None:
            slot = slot_ne((leader_st.north_m, leader_st.east_m), leader_yaw, roster.offsets[s])
        err = math.hypot(ex, ey)
        followers.append(FollowerStatus(
            sysid=s, ex_m=ex, ey_m=ey, epsi_rad=epsi, converged=err < plan.converge_threshold_m,
            rms_m=rms.get(s, 0.0), slot_n_m=slot[0], slot_e_m=slot[1], rms_settled_m=settled.get(s),
        ))
    return FormationStatus(
        t_s=now_s,
        phase=MissionPhase(mission.phase.value),
        leader=roster.leader,
        shape=shape,
        elapsed_s=fly_elapsed_s(mission, now_s),
        converged=active and bool(followers) and all(f.converged for f in followers),
        rms_m=_fleet_rms(rms) or 0.0,
        followers=followers,
        settle_s=plan.settle_s,
        rms_settled_m=_fleet_rms(settled),
        closest=_pair(separation.now if separation is not None else None),
        closest_run=_pair(separation.closest if separation is not None else None),
        safety_radius_m=plan.safety_radius_m,
        interventions={str(s): n for s, n in sorted((interventions or {}).items())},
    )


def _pair(c: Closest | None) -> ClosestPair | None:
    return None if c is None else ClosestPair(c.a, c.b, c.distance_m, c.t_s)


def slots_assigned(n: Notice) -> SlotsAssigned:
    """The bus's typed form of a ``SLOTS_ASSIGNED`` notice."""
    d = n.data
    moved = set(d["moved"])
    return SlotsAssigned(AssignCause(d["cause"].value),
                         [SlotAssignment(s, dx, dy, dalt, s in moved)
                          for s, (dx, dy, dalt) in sorted(d["slots"].items())],
                         d["cost_m2"], d["given_cost_m2"])


def shape_offsets(request: CommandRequest, base: ShapeConfig, n_followers: int,
                  current: list[Offset]) -> tuple[str, list[Offset]]:
    """(shape label, offsets per follower slot) for a set_shape request."""
    if request.offsets:
        if len(request.offsets) != n_followers:
            raise BridgeError(f"set_shape: {len(request.offsets)} offsets for {n_followers} followers")
        offs = [Offset(x, y, cur.dalt_m) for (x, y), cur in zip(request.offsets, current, strict=True)]
        if any(o.dx_m == 0.0 and o.dy_m == 0.0 for o in offs):
            raise BridgeError("set_shape: an offset of (0, 0) puts a follower on the leader")
        return "explicit", offs
    try:
        kind = shape_kind(request.shape or "", allow_explicit=False)
    except ValueError as exc:
        raise BridgeError(f"set_shape: {exc} (or offsets x,y per follower)") from None
    cfg = ShapeConfig(kind=kind, spacing_m=base.spacing_m, dalt_m=base.dalt_m)
    return kind, offsets_for(cfg, n_followers)


# -- the bridge ----------------------------------------------------------------------------------
class StationBridge:
    """StateSource + CommandSink over one ground station (see the module docstring)."""

    def __init__(
        self,
        core: StationCore,
        clock: Callable[[], float],
        *,
        request: Callable[[Callable[[int], mev.Request], float, Callable[[Reply], None]], None],
        speedup: float = 1.0,
        shape: ShapeConfig | None = None,
        command_wait_s: float = COMMAND_WAIT_S,
        rate_window_s: float = 2.0,
    ) -> None:
        self.core = core
        self.request = request  # hands a request to the core and sends what it commands at once
        self.fleet: Fleet = core.fleet
        self.clock = clock
        self.speedup = speedup
        self.base_shape = shape or ShapeConfig()
        self.shape: str = self.base_shape.kind
        self.command_wait_s = command_wait_s
        self.rate_window_s = rate_window_s
        self._rms = RunningRms()
        self._disarms = AutoDisarmWatch()
        self._mission_events_seen = 0
        self._texts_seen: dict[int, int] = {}
        self._pending: list[Event] = []

    @property
    def mission(self) -> Mission:
        return self.core.mission

    # StateSource -----------------------------------------------------------------------------
    def vehicle_states(self) -> list[VehicleState]:
        now = self.clock()
        out = []
        for s in self.fleet.sysids:
            p = self.fleet[s]
            delay_s = None if p.adapter is None else p.adapter.auto_disarm_delay_s
            on_ground = bus_landed_state(p) is LandedState.ON_GROUND
            countdown = self._disarms.update(s, now, armed=p.armed, on_ground=on_ground, delay_s=delay_s)
            if countdown.auto_disarmed:
                self._pending.append(Event(t_s=now, kind=EventKind.AUTO_DISARM, severity=SEVERITY_NOTICE, sysid=s,
                                           text=f"disarmed itself on the ground (auto-disarm after {delay_s:g} s)"))
            out.append(vehicle_state(self.fleet, s, now, self.speedup, self.rate_window_s, countdown.remaining_s,
                                     self.mission.datum.applied.get(s, (0.0, 0.0, 0.0))))
        return out

    def formation_status(self) -> FormationStatus:
        rec = self.mission.record
        rms = self._rms.update(rec, rec.t_s, rec.errors, self.mission.plan.settle_s)
        scheduled = self.mission.roster.shape  # the plan's schedule changed it last (None: the operator or the plan)
        shape = self.shape if scheduled is None else scheduled.kind
        return formation_status(self.mission, self.fleet, self.clock(), shape, rms, self._rms.settled,
                                self.core.separation, self.mission.safety.interventions)

    def drain_events(self) -> list[Event]:
        out, self._pending = self._pending, []
        events = self.core.events
        for e in events[self._mission_events_seen:]:
            n = e.notice
            warn = n.severity <= Severity.WARNING
            out.append(Event(t_s=e.t_s, kind=EventKind.WARNING if warn else EventKind.INFO, text=describe(n),
                             severity=int(n.severity), sysid=n.sysid, notice=n.kind.value,
                             assignment=slots_assigned(n) if n.kind is NoticeKind.SLOTS_ASSIGNED else None))
        self._mission_events_seen = len(events)
        for p in self.fleet:
            new = p.status_text_count - self._texts_seen.get(p.sysid, 0)
            if new > 0:
                for t, severity, text in list(p.status_texts)[-min(new, len(p.status_texts)):]:
                    out.append(Event(t_s=t, kind=EventKind.STATUSTEXT, text=text,
                                     severity=min(max(int(severity), 0), 7), sysid=p.sysid))
            self._texts_seen[p.sysid] = p.status_text_count
        return out

    def note(self, text: str, severity: int = SEVERITY_INFO, sysid: int | None = None) -> None:
        kind = EventKind.INFO if severity >= SEVERITY_INFO else EventKind.WARNING
        self._pending.append(Event(t_s=self.clock(), kind=kind, text=text, severity=severity, sysid=sysid))

    # CommandSink -----------------------------------------------------------------------------
    async def __call__(self, request: CommandRequest) -> CommandReply:
        try:
            event = self._event(request)
        except BridgeError as exc:
            return CommandReply.failure(request, str(exc), kind=ReplyKind.REFUSED)
        if isinstance(event, str):
            return CommandReply(ok=True, verb=request.verb, sysid=request.sysid, message=event)
        reply = await self._ask(event, request.verb)
        if not reply.ok:
            # The mission refused it (nothing sent), or what it sent failed.
            tried = reply.kind in (Answer.COMMAND_FAILED, Answer.MISSION_FAILED)
            kind = ReplyKind.FAILED if tried else ReplyKind.REFUSED
            return CommandReply.failure(request, reply_text(reply), kind=kind)
        return CommandReply(ok=True, verb=request.verb, sysid=request.sysid, message=self._message(request, reply))

    async def _ask(self, make: Callable[[int], mev.Request], verb: str) -> Reply:
        """Hand the request to the mission and await its reply (or say it is still in progress)."""
        fut: asyncio.Future[Reply] = asyncio.get_running_loop().create_future()

        def answered(reply: Reply) -> None:
            if not fut.done():
                fut.set_result(reply)

        self.request(make, self.clock(), answered)
        try:
            return await asyncio.wait_for(asyncio.shield(fut), self.command_wait_s)
        except TimeoutError:
            return Reply(0, True, Answer.STARTED, {"request": verb})

    def _message(self, req: CommandRequest, reply: Reply) -> str:
        if req.verb == "set_shape":
            m = self.mission
            r = m.roster
            return f"shape {self.shape}: " + ", ".join(f"{s}→({r.offsets[s].dx_m:g}, {r.offsets[s].dy_m:g})"
                                                       for s in r.followers)
        if reply.kind is Answer.DONE and reply.data.get("request") == "vehicle_commands":
            return self._done_text(req, reply.data["sysids"])
        return reply_text(reply)

    def _done_text(self, req: CommandRequest, sysids: Sequence[int]) -> str:
        """What the operator's per-vehicle command did, said the way the bus says it."""
        if req.sysid is None:
            return f"{req.verb} accepted by vehicles {', '.join(map(str, sysids))}"
        if req.verb == "takeoff":
            alt = req.alt_m if req.alt_m is not None else self.mission.plan.takeoff_alt_m.get(req.sysid, 5.0)
            return f"taking off to {alt:g} m"
        if req.verb == "set_mode":
            return f"mode {(req.mode or '').upper()}"
        return {"arm": "armed", "disarm": "disarmed", "hold": "holding", "land": "landing",
                "rtl": "returning to launch"}[req.verb]

    def _proxy(self, sysid: int) -> VehicleProxy:
        if sysid not in self.fleet.proxies:
            known = ", ".join(map(str, self.fleet.sysids))
            raise BridgeError(f"vehicle {sysid} is not in this fleet (vehicles {known})")
        p = self.fleet[sysid]
        if not p.heard:
            raise BridgeError(f"vehicle {sysid}: not heard yet (no HEARTBEAT)")
        if p.adapter is None:
            raise BridgeError(f"vehicle {sysid}: {p.adapter_error or 'unknown autopilot'}")
        if not self.fleet.is_connected(sysid, self.clock()):
            raise BridgeError(f"vehicle {sysid}: link lost (no HEARTBEAT)")
        return p

    def _event(self, req: CommandRequest) -> Callable[[int], mev.Request] | str:
        """The mission request for ``req`` (or the reply text when nothing needs the mission)."""
        if req.sysid is not None:
            return self._vehicle_event(req)
        m = self.mission
        verb = req.verb
        if verb == "arm":
            return lambda rid: mev.Arm(request_id=rid)
        if verb == "takeoff":
            return lambda rid: mev.Takeoff(req.alt_m, request_id=rid)
        if verb == "start_formation":
            return lambda rid: mev.StartFormation(request_id=rid)
        if verb == "hold":
            return lambda rid: mev.Hold(request_id=rid)
        if verb in ("land", "rtl"):
            return lambda rid: mev.Land(rtl=verb == "rtl", request_id=rid)
        if verb == "set_shape":
            current = [m.roster.offsets[s] for s in m.roster.followers]
            label, offsets = shape_offsets(req, self.base_shape, len(m.roster.followers), current)
            self.shape = label
            table = dict(zip(m.roster.followers, offsets, strict=True))
            return lambda rid: mev.SetOffsets(table, request_id=rid)
        if verb == "nudge":
            assert req.stick is not None
            fwd, right, up, yaw_deg_s = req.stick
            return lambda rid: mev.Nudge(fwd, right, up, math.radians(yaw_deg_s), request_id=rid)
        if verb in ("disarm", "set_mode"):
            heard = [p.sysid for p in self.fleet if p.heard]
            if not heard:
                raise BridgeError(f"{verb}: no vehicle heard yet")
            return self._vehicle_commands(req, heard)
        raise BridgeError(f"verb {verb!r} not handled")  # pragma: no cover

    def _vehicle_event(self, req: CommandRequest) -> Callable[[int], mev.Request]:
        assert req.sysid is not None
        if req.verb in ("start_formation", "set_shape"):
            raise BridgeError(f"{req.verb} is fleet-wide: send it without a sysid")
        p = self._proxy(req.sysid)
        if req.verb == "readmit":
            return lambda rid: mev.Readmit(p.sysid, request_id=rid)
        if req.verb == "takeoff":
            alt = req.alt_m if req.alt_m is not None else self.mission.plan.takeoff_alt_m.get(p.sysid, 5.0)
            return self._vehicle_commands(req, [p.sysid], alt_m=alt)
        return self._vehicle_commands(req, [p.sysid])

    def _vehicle_commands(self, req: CommandRequest, sysids: list[int],
                          alt_m: float | None = None) -> Callable[[int], mev.Request]:
        verb = req.verb
        actions: tuple[act.Action, ...] = ()
        if verb == "arm":
            actions = act.ARM_STEPS
        elif verb == "takeoff":
            assert alt_m is not None  # the mission builds the steps per vehicle (armed or not)
        elif verb == "set_mode":
            assert req.mode is not None
            for s in sysids:  # an unknown mode name is refused before anything is sent
                adapter = self.fleet[s].adapter
                if adapter is not None:
                    try:
                        mode_spec(adapter, req.mode)
                    except UnknownModeError as exc:
                        raise BridgeError(str(exc)) from None
            actions = (act.set_mode(req.mode.strip().upper()),)
        else:
            actions = ({"disarm": act.DISARM, "hold": act.HOLD, "land": act.LAND, "rtl": act.RTL}[verb],)
        take_over = verb in TAKEOVER_VERBS
        return lambda rid: mev.VehicleCommands(tuple(sysids), actions, take_over=take_over, request_id=rid,
                                               takeoff_alt_m=alt_m)


__all__ = ["SHAPE_ALIASES", "SHAPE_KINDS", "BridgeError", "StationBridge", "autopilot_name",
           "fly_elapsed_s", "formation_status", "shape_offsets", "slot_ne", "slots_assigned",
           "vehicle_state"]
