"""The formation mission as a state machine with named phases. Sans-IO: fed ``now_s``.

    connect → preflight → arm → takeoff → form_up → fly → land → done
                    any failure → failed (every airborne vehicle holds: BRAKE / AUTO.LOITER)

- connect: every configured sysid heard (HEARTBEAT from compid 1, known autopilot);
- preflight: GPS 3D fix, pre-arm checks healthy (SYS_STATUS PREARM_CHECK), home and
  position known on every vehicle; then the formation frame (leader's home) is frozen;
- arm: velocity-control-capable takeoff mode (ArduPilot GUIDED) and ARM, per vehicle;
- takeoff: NAV_TAKEOFF to each vehicle's altitude, each after its stagger delay; a vehicle
  is up when EXTENDED_SYS_STATE says IN_AIR (or, without it, at 95 % of the altitude). No
  velocity setpoint goes to anybody before everyone is up: on ArduPilot a setpoint during
  the takeoff abandons it;
- form_up: the formation starts: the followers run the sliding-mode law while the leader
  holds the trajectory's start pose (PX4: setpoints are pre-streamed, then OFFBOARD);
  fly starts when every follower is within ``form_up_tolerance_m`` of its slot;
- fly: the leader tracks the trajectory (``formation.leader``), the followers run
  ``formation.sliding_mode`` fed with the leader's MEASURED position, velocity (rotated to
  its body frame), yaw and yaw rate, as in the paper; ends ``duration`` after formation start;
- land: LAND (or RTL) on every vehicle; done when all are on the ground or disarmed.

Losing a vehicle (the checks run in every phase after connect, and in form_up/fly for modes):

- the leader's link is lost (no HEARTBEAT for the link's ``heartbeat_timeout_s``): the run
  fails with "leader N lost" and every follower holds: zero-velocity setpoints at once, then
  BRAKE (ArduPilot) / AUTO.LOITER (PX4). The followers' law is fed the leader's telemetry, so
  without it there is nothing to follow;
- the leader leaves GUIDED/OFFBOARD during the formation ("leader N left GUIDED (now LAND)"):
  the same; the leader itself is not commanded, since a mode change the mission did not ask
  for is a pilot's or an autopilot failsafe's decision (RC takeover, battery LAND, PX4's
  offboard-loss hold) and the ground station must not fight it;
- a follower's link is lost: the whole fleet holds (our choice, and the safe default). A
  real operator cannot see or command that follower, which keeps its last setpoint until
  GUID_TIMEOUT (ArduPilot, 3 s) or COM_OF_LOSS_T (PX4, 1 s) stops it somewhere near its slot;
  flying the formation on next to it is how collisions happen. The operator then decides
  (land, RTL, or restart the formation once the link is back). Holding only that follower
  would mean holding nothing at all: it cannot be reached;
- a vehicle's position telemetry stops while its HEARTBEAT goes on (a stream the autopilot
  no longer sends, a saturated radio): in form_up/fly, once no GLOBAL_POSITION_INT has arrived
  for ``position_stale_s`` the fleet holds ("leader 1 position telemetry stale ..."), and a
  vehicle silent altogether is reported lost without waiting for the HEARTBEAT timeout;
  the link re-requests a stopped stream long before that, so only a real outage trips it.
  The law would otherwise steer the followers toward where the leader was;
- a follower leaves GUIDED/OFFBOARD (e.g. PX4's COM_OF_LOSS_T failsafe): the fleet holds and
  the reason names the follower, its new mode and its latest STATUSTEXT; that follower is
  not commanded (as for the leader).

Operator-driven mode (``Mission(..., operator=True)``, the TUI's): connect and preflight still
run by themselves, then the mission waits in ``ready`` and advances only on the ``operator_*``
requests: ``operator_arm`` (ready → arm → armed), ``operator_takeoff`` (arms if needed →
takeoff → airborne: hovering, no setpoints), ``operator_start_formation`` (airborne/hold →
form_up → fly; when the flight time is over the formation holds), ``operator_hold`` (→ hold:
BRAKE / AUTO.LOITER), ``operator_land`` (LAND or RTL → land → ready again). A refused request
raises ``MissionRequestError`` saying why. Failures hold the fleet as in the automatic mode;
from ``failed`` the operator can land, RTL or hold, or arm again once everyone is down. The
operator mission never finishes by itself (the operator quits). In the automatic mode
``operator_land`` lands early and ``operator_hold`` fails the mission (the fleet holds).

Time is the caller's control clock (sim seconds: the vehicles' time or a clock scaled by
``--speedup``), never raw wall time. Commands go through ``submit`` (``LinkManager.submit_command``
with bound options) as ``CommandTransaction``s, polled here; setpoints are returned by ``step``.
The pure pieces (``preflight_problems``, ``is_up``, ``is_down``, ``formed_up``, ``control``) are
plain functions of telemetry.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.leader import LeaderParams, leader_command
from formation.metrics import FollowerMetrics, follower_metrics
from formation.shapes import Offset
from formation.sliding_mode import FollowerInput, LawState, LeaderInput, SlidingModeParams, follower_command
from formation.trajectory import Trajectory, TrajectoryConfig, make_trajectory
from gcs.config import GcsConfig
from gcs.mavlink.codec import Message
from gcs.mavlink.commands import CommandSpec, CommandTransaction
from gcs.mavlink.fleet import Fleet, VehicleProxy, hold_spec, takeoff_spec

Submit = Callable[[int, CommandSpec, float], CommandTransaction]
Setpoint = tuple[int, Message]

UP_FRACTION = 0.95  # takeoff done at this fraction of the altitude when no landed state
HOLD_WAIT_S = 5.0  # after a failure, how long to wait for the hold commands' ACKs
POSITION_STALE_S = 1.0  # default MissionPlan.position_stale_s (sim s)
HEARTBEAT_SILENT_S = 2.0  # two missed 1 Hz HEARTBEATs: the vehicle is silent, not just its position stream
STATUS_TEXT_RECENT_S = 5.0  # a STATUSTEXT this recent is quoted when a vehicle leaves its mode


class Phase(enum.Enum):
    CONNECT = "connect"
    PREFLIGHT = "preflight"
    ARM = "arm"
    TAKEOFF = "takeoff"
    FORM_UP = "form_up"
    FLY = "fly"
    LAND = "land"
    DONE = "done"
    FAILED = "failed"
    # operator-driven mode only: waiting for the operator
    READY = "ready"  # preflight passed, on the ground
    ARMED = "armed"  # armed on the ground
    AIRBORNE = "airborne"  # everyone up, hovering (GUIDED holds position), no setpoints
    HOLD = "hold"  # told to hold (BRAKE / AUTO.LOITER)


ACTIVE_CONTROL = (Phase.FORM_UP, Phase.FLY)
ALTITUDE_PHASES = (Phase.ARM, Phase.TAKEOFF, Phase.LAND, Phase.AIRBORNE, Phase.HOLD, Phase.FAILED)
OPERATOR_WAITING = (Phase.READY, Phase.ARMED, Phase.AIRBORNE, Phase.HOLD)
LANDABLE = (Phase.ARM, Phase.ARMED, Phase.TAKEOFF, Phase.AIRBORNE, Phase.FORM_UP, Phase.FLY, Phase.HOLD,
            Phase.FAILED, Phase.LAND)


class MissionRequestError(Exception):
    """An operator request the mission cannot carry out now (the text says why)."""


@dataclass(frozen=True)
class MissionPlan:
    """Everything the mission needs from the configuration, flattened."""

    leader: int
    followers: tuple[int, ...]
    offsets: dict[int, Offset]
    takeoff_alt_m: dict[int, float]
    takeoff_delay_s: dict[int, float]
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    law: SlidingModeParams = field(default_factory=SlidingModeParams)
    leader_params: LeaderParams = field(default_factory=LeaderParams)
    duration_s: float = 60.0
    end_action: str = "land"
    connect_timeout_s: float = 30.0
    takeoff_timeout_s: float = 60.0
    land_timeout_s: float = 120.0
    form_up_tolerance_m: float = 0.3
    form_up_min_s: float = 0.0
    form_up_timeout_s: float = 30.0
    converge_threshold_m: float = 0.1
    settle_s: float = 5.0
    # form_up/fly: no GLOBAL_POSITION_INT *received* for this long holds the fleet. The runner
    # scales it with --speedup like the link timeout (it is a property of the radio link, and a
    # loaded machine delays simulated vehicles in wall time).
    position_stale_s: float = POSITION_STALE_S

    @property
    def sysids(self) -> tuple[int, ...]:
        return (self.leader, *self.followers)

    @classmethod
    def from_config(cls, cfg: GcsConfig) -> MissionPlan:
        fleet, form, g = cfg.fleet, cfg.formation, cfg.gcs
        return cls(
            leader=fleet.leader.sysid,
            followers=tuple(v.sysid for v in fleet.followers),
            offsets=cfg.offsets,
            takeoff_alt_m={v.sysid: fleet.takeoff_alt_of(v) for v in fleet.vehicles},
            takeoff_delay_s={v.sysid: fleet.takeoff_delay_of(v) for v in fleet.vehicles},
            trajectory=cfg.trajectory,
            law=form.law,
            leader_params=cfg.leader,
            duration_s=cfg.flight_duration_s(),
            end_action=g.end_action,
            connect_timeout_s=g.connect_timeout_s,
            takeoff_timeout_s=g.takeoff_timeout_s,
            land_timeout_s=g.land_timeout_s,
            form_up_tolerance_m=form.form_up_tolerance_m,
            form_up_min_s=form.form_up_min_s,
            form_up_timeout_s=form.form_up_timeout_s,
            converge_threshold_m=form.converge_threshold_m,
            settle_s=form.settle_s,
        )


@dataclass(frozen=True)
class MissionResult:
    ok: bool
    reason: str
    interrupted: bool = False


# -- pure phase predicates ----------------------------------------------------------------------
def preflight_problems(fleet: Fleet) -> dict[int, list[str]]:
    """Vehicles that are not ready, with why; empty when all are."""
    out = {p.sysid: p.preflight_problems() for p in fleet}
    if fleet.plane is None:
        out.setdefault(fleet.leader_sysid, []).append("formation frame unknown (leader home)")
    return {s: why for s, why in out.items() if why}


def is_up(proxy: VehicleProxy, alt_m: float) -> bool:
    """Takeoff complete: IN_AIR (ArduPilot ends TAKEOFF at the altitude), else by altitude."""
    alt = proxy.relative_alt_m
    if proxy.landed_state is not None and proxy.landed_state != mavlink2.MAV_LANDED_STATE_UNDEFINED:
        return proxy.landed_state == mavlink2.MAV_LANDED_STATE_IN_AIR and alt is not None and alt > 0.5 * alt_m
    return alt is not None and alt >= UP_FRACTION * alt_m


def is_down(proxy: VehicleProxy) -> bool:
    return (not proxy.armed) or proxy.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND


def formed_up(errors_m: dict[int, float], tolerance_m: float) -> bool:
    return bool(errors_m) and all(e < tolerance_m for e in errors_m.values())


@dataclass
class ControlOutput:
    setpoints: list[Setpoint]
    law_states: dict[int, LawState]
    errors: dict[int, tuple[float, float, float]]  # follower → (ex, ey, eψ)
    cmd_body: dict[int, tuple[float, float]]  # follower → commanded (forward, right)
    positions: dict[int, tuple[float, float, float, float]]  # sysid → (n, e, d, yaw)
    reference: tuple[float, float, float]


def control(
    plan: MissionPlan,
    fleet: Fleet,
    trajectory: Trajectory,
    t_traj_s: float,
    law_states: dict[int, LawState],
    law_time_s: float,
    now_s: float,
) -> ControlOutput | None:
    """One control tick: leader tracking + the followers' law, from telemetry. None if data is missing."""
    lead = fleet.leader
    ls = fleet.state(plan.leader, now_s)
    lyaw = fleet.yaw(plan.leader, now_s)
    if ls is None or lyaw is None or lead.adapter is None or lead.attitude is None:
        return None
    ref = trajectory.sample(t_traj_s)
    lpos = (ls.north_m, ls.east_m, ls.down_m)
    lc = leader_command(ref, lpos, lyaw, plan.leader_params)
    setpoints: list[Setpoint] = [
        (plan.leader, lead.adapter.velocity_setpoint_ned(plan.leader, lead.time_boot_ms, *lc.vel_ned_m_s,
                                                         lc.yaw_rate_rad_s))
    ]
    # The paper's law is fed the leader's measured velocity and yaw rate.
    leader_in = LeaderInput.from_ned(lpos, (ls.vn_m_s, ls.ve_m_s, ls.vd_m_s), lyaw, lead.attitude.yaw_rate_rad_s)
    new_states = dict(law_states)
    errors: dict[int, tuple[float, float, float]] = {}
    cmd_body: dict[int, tuple[float, float]] = {}
    positions = {plan.leader: (*lpos, lyaw)}
    for sysid in plan.followers:
        proxy = fleet[sysid]
        fs = fleet.state(sysid, now_s)
        fyaw = fleet.yaw(sysid, now_s)
        if fs is None or fyaw is None or proxy.adapter is None:
            return None
        fpos = (fs.north_m, fs.east_m, fs.down_m)
        cmd, new_states[sysid] = follower_command(
            law_states.get(sysid, LawState()), leader_in, FollowerInput(fpos, fyaw), plan.offsets[sysid],
            plan.law, law_time_s,
        )  # fmt: skip
        setpoints.append((sysid, proxy.adapter.velocity_setpoint(
            sysid, proxy.time_boot_ms, cmd.vx_body_m_s, cmd.vy_body_m_s, cmd.vz_ned_m_s, cmd.yaw_rate_rad_s, fyaw)))
        errors[sysid] = (cmd.ex_m, cmd.ey_m, cmd.epsi_rad)
        cmd_body[sysid] = (cmd.vx_body_m_s, cmd.vy_body_m_s)
        positions[sysid] = (*fpos, fyaw)
    return ControlOutput(setpoints, new_states, errors, cmd_body, positions, ref.pos_ned_m)


def hold_setpoints(fleet: Fleet, sysids: Sequence[int]) -> list[Setpoint]:
    """Zero velocity and yaw rate (PX4 proof of life before OFFBOARD; a stop on ArduPilot)."""
    out: list[Setpoint] = []
    for s in sysids:
        p = fleet[s]
        if p.adapter is not None:
            out.append((s, p.adapter.velocity_setpoint_ned(s, p.time_boot_ms, 0.0, 0.0, 0.0, 0.0)))
    return out


def altitudes_text(fleet: Fleet, sysids: Sequence[int]) -> str:
    """Per-vehicle altitude above home for progress lines: ``v1 3.2m v2 3.0m v3 -``."""
    out = []
    for s in sysids:
        alt = fleet[s].relative_alt_m
        out.append(f"v{s} -" if alt is None else f"v{s} {max(alt, 0.0) + 0.0:.1f}m")
    return " ".join(out)


# -- the recorded flight ------------------------------------------------------------------------
@dataclass
class FlightRecord:
    """Formation time series from telemetry, sampled at every control tick after formation start."""

    followers: tuple[int, ...]
    t_s: list[float] = field(default_factory=list)  # seconds since formation start
    errors: dict[int, list[tuple[float, float, float]]] = field(default_factory=dict)
    cmd_body: dict[int, list[tuple[float, float]]] = field(default_factory=dict)
    positions: dict[int, list[tuple[float, float, float, float]]] = field(default_factory=dict)
    reference: list[tuple[float, float, float]] = field(default_factory=list)

    def add(self, t_s: float, out: ControlOutput) -> None:
        if self.t_s and t_s <= self.t_s[-1]:
            return
        self.t_s.append(t_s)
        for s, e in out.errors.items():
            self.errors.setdefault(s, []).append(e)
            self.cmd_body.setdefault(s, []).append(out.cmd_body[s])
        for s, p in out.positions.items():
            self.positions.setdefault(s, []).append(p)
        self.reference.append(out.reference)

    def metrics(self, *, threshold_m: float = 0.1, settle_s: float = 5.0) -> dict[int, FollowerMetrics]:
        out = {}
        for s in self.followers:
            e = self.errors.get(s, [])
            if len(e) != len(self.t_s) or not e:
                continue
            out[s] = follower_metrics(
                self.t_s, [x[0] for x in e], [x[1] for x in e], [x[2] for x in e],
                start_s=0.0, threshold_m=threshold_m, settle_s=settle_s, cmd_vel_body_m_s=self.cmd_body[s],
            )  # fmt: skip
        return out

    def latest_error_m(self) -> dict[int, float]:
        return {s: math.hypot(e[-1][0], e[-1][1]) for s, e in self.errors.items() if e}


# -- per-vehicle command chains -----------------------------------------------------------------
class CommandChain:
    """Commands to one vehicle, one after another; the first refusal stops the chain."""

    def __init__(self, sysid: int, specs: Sequence[CommandSpec], not_before_s: float = -math.inf) -> None:
        self.sysid = sysid
        self.pending = list(specs)
        self.not_before_s = not_before_s
        self.current: CommandTransaction | None = None
        self.error: Exception | None = None
        self.done_at_s: float | None = None  # when ``poll`` first saw the last command accepted

    @property
    def done(self) -> bool:
        return self.error is None and not self.pending and (self.current is None or self.current.accepted)

    @property
    def failed(self) -> bool:
        return self.error is not None

    def poll(self, submit: Submit, now_s: float) -> None:
        if self.error is not None or now_s < self.not_before_s:
            return
        if self.current is not None:
            if not self.current.done:
                return
            if self.current.error is not None:
                self.error = self.current.error
                return
            if not self.pending and self.done_at_s is None:
                self.done_at_s = now_s
        if self.pending:
            spec = self.pending.pop(0)
            try:
                self.current = submit(self.sysid, spec, now_s)
            except Exception as exc:  # e.g. UnknownVehicleError: the chain fails, the mission holds
                self.error = exc


# -- the mission ----------------------------------------------------------------------------------
class Mission:
    def __init__(self, plan: MissionPlan, fleet: Fleet, submit: Submit, *, operator: bool = False) -> None:
        self.plan = plan
        self.operator = operator
        self.fleet = fleet
        self.submit = submit
        self.trajectory = make_trajectory(plan.trajectory)
        self.phase = Phase.CONNECT
        self.phase_started_s: float | None = None
        self.started_s: float | None = None
        self.formation_start_s: float | None = None
        self.fly_start_s: float | None = None
        self.result: MissionResult | None = None
        self.interrupted = False
        self.events: list[tuple[float, str]] = []
        self.record = FlightRecord(plan.followers)
        self.law_states: dict[int, LawState] = {}
        self.last_control: ControlOutput | None = None
        self._chains: dict[int, CommandChain] = {}
        self._up: set[int] = set()
        self._velocity_mode_at_s: dict[int, float] = {}  # when to ask for GUIDED/OFFBOARD
        self._hold_until_s = math.inf
        self._stop_setpoints: list[Setpoint] = []  # sent once by the next step after a failure
        self._pending_failure: str | None = None
        self._land_commanded = False
        self._now_s = -math.inf
        self._end_action = plan.end_action
        self._takeoff_alt_m = dict(plan.takeoff_alt_m)
        self._takeoff_requested = False

    # -- public ---------------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        if self.operator:
            return False  # the operator decides when to stop
        return self.result is not None and (self.phase is Phase.DONE or self._holds_settled())

    def request_land(self, reason: str, now_s: float) -> None:
        """Ctrl-C: land the fleet (or stop if nothing has left the ground yet)."""
        self.interrupted = True
        if self.phase in (Phase.CONNECT, Phase.PREFLIGHT):
            self._finish(MissionResult(False, reason, interrupted=True), now_s, Phase.DONE)
        elif self.phase is not Phase.LAND and self.phase is not Phase.DONE:
            self.result = None
            self._log(now_s, f"{reason}: landing the fleet")
            self._enter(Phase.LAND, now_s)
            self._pending_failure = reason

    def fail(self, reason: str, now_s: float, exclude: Sequence[int] = ()) -> None:
        """Stop: every airborne vehicle (but ``exclude``, e.g. one the operator took over) holds."""
        if self.phase in (Phase.FAILED, Phase.DONE):
            return
        self._log(now_s, f"FAILED: {reason}" + ("" if "hold" in reason else "; every vehicle holds"))
        was_controlling = self.phase in ACTIVE_CONTROL
        self._enter(Phase.FAILED, now_s)
        self.result = MissionResult(False, reason, self.interrupted)
        holders = [
            p for p in self.fleet
            if p.adapter is not None and p.armed and p.sysid not in exclude
            and self.fleet.link.is_connected(p.sysid, now_s)
        ]  # fmt: skip
        self._chains = {p.sysid: CommandChain(p.sysid, [hold_spec(p.adapter)]) for p in holders}
        if was_controlling:
            # Stop at once (the hold modes follow when acknowledged): zero velocity and yaw rate.
            self._stop_setpoints = hold_setpoints(self.fleet, [p.sysid for p in holders if p.in_velocity_control])
        self._velocity_mode_at_s = {}
        self._hold_until_s = now_s + HOLD_WAIT_S

    def step(self, now_s: float) -> list[Setpoint]:
        """Advance the mission to ``now_s``; return the setpoints to send now."""
        self._now_s = now_s
        if self.started_s is None:
            self.started_s = now_s
            self._enter(Phase.CONNECT, now_s)
        for chain in self._chains.values():
            chain.poll(self.submit, now_s)
        handler = {
            Phase.CONNECT: self._connect,
            Phase.PREFLIGHT: self._preflight,
            Phase.ARM: self._arm,
            Phase.TAKEOFF: self._takeoff,
            Phase.FORM_UP: self._form_up,
            Phase.FLY: self._fly,
            Phase.LAND: self._land,
            Phase.READY: self._ready,
            Phase.ARMED: self._armed,
            Phase.AIRBORNE: self._idle,
            Phase.HOLD: self._idle,
        }.get(self.phase)
        if handler is None:
            return self._take_stop_setpoints()
        if self.phase not in (Phase.CONNECT, Phase.LAND):
            lost = [s for s in self.plan.sysids if not self.fleet.link.is_connected(s, now_s)]
            if lost and self.phase is Phase.READY:
                self._log(now_s, f"vehicle {lost[0]}: link lost (no HEARTBEAT); waiting for the fleet")
                self._enter(Phase.CONNECT, now_s)
                return []
            if lost:
                self.fail(self._link_lost_reason(lost), now_s, exclude=lost)
                return self._take_stop_setpoints()
        if self.phase in ACTIVE_CONTROL:
            limit = self.plan.position_stale_s
            # Receipt time, not time_boot_ms: a vehicle whose clock runs late is not silent.
            stale = [s for s in self.plan.sysids if now_s - self.fleet[s].global_position_rx_s > limit]
            if stale:
                s = stale[0]
                age = now_s - self.fleet[s].global_position_rx_s
                link = self.fleet.link.vehicle(s)
                heard = link.last_heartbeat_s if link is not None else None
                if heard is None or now_s - heard > max(limit, HEARTBEAT_SILENT_S):
                    # Silent altogether: the link is gone; say so (and do not command it).
                    self.fail(self._link_lost_reason([s], f"no HEARTBEAT or position for {age:.1f} s"), now_s,
                              exclude=[s])
                else:
                    # HEARTBEATs come at 1 Hz: too soon to tell a dead link from a dead stream, so
                    # report what is known and hold now rather than wait for the link timeout.
                    who = "every follower holds" if s == self.plan.leader else "the fleet holds"
                    hb = f"last HEARTBEAT {now_s - heard:.1f} s ago" if heard is not None else "no HEARTBEAT"
                    self.fail(f"{self._role(s)} {s} position telemetry stale (no GLOBAL_POSITION_INT for "
                              f"{age:.1f} s, {hb}); {who}", now_s)
                return self._take_stop_setpoints()
        failed = next((c for c in self._chains.values() if c.failed), None)
        if failed is not None:
            self.fail(str(failed.error), now_s)
            return self._take_stop_setpoints()
        return handler(now_s) + self._take_stop_setpoints()

    def elapsed_s(self, now_s: float) -> float:
        return 0.0 if self.phase_started_s is None else now_s - self.phase_started_s

    def status_line(self, now_s: float) -> str:
        t = 0.0 if self.started_s is None else now_s - self.started_s
        parts = [f"t={t:7.1f}s", f"{self.phase.value:<9}"]
        if self.formation_start_s is not None and self.phase in ACTIVE_CONTROL:
            parts.append(f"formation {now_s - self.formation_start_s:6.1f}s")
        for s, e in sorted(self.record.latest_error_m().items()) if self.phase in ACTIVE_CONTROL else ():
            parts.append(f"f{s} |e|={e:6.3f}m")
        if self.phase in ALTITUDE_PHASES:
            parts.append(altitudes_text(self.fleet, self.plan.sysids))
        return "  ".join(parts)

    # -- internals -------------------------------------------------------------------------------
    def _take_stop_setpoints(self) -> list[Setpoint]:
        out, self._stop_setpoints = self._stop_setpoints, []
        return out

    def _role(self, sysid: int) -> str:
        return "leader" if sysid == self.plan.leader else "follower"

    def _link_lost_reason(self, lost: Sequence[int], why: str | None = None) -> str:
        why = why or f"no HEARTBEAT for {self.fleet.link.config.heartbeat_timeout_s:.1f} s"
        if self.plan.leader in lost:
            return f"leader {self.plan.leader} lost ({why}); every follower holds"
        s = lost[0]
        return (f"vehicle {s}: link lost ({why}); "
                f"follower {s} cannot be commanded, the whole fleet holds")  # fmt: skip

    def _left_mode_reason(self, proxy: VehicleProxy, now_s: float) -> str:
        s = proxy.sysid
        wanted = proxy.adapter.velocity_mode_name if proxy.adapter is not None else "velocity control"
        who = "every follower holds" if s == self.plan.leader else "the fleet holds"
        text = f"{self._role(s)} {s} left {wanted} (now {proxy.mode_name}); {who}"
        recent = [t for t in proxy.status_texts if now_s - t[0] <= STATUS_TEXT_RECENT_S]
        if recent:
            text += f'; vehicle {s} said "{recent[-1][2]}"'
        return text

    def _log(self, now_s: float, text: str) -> None:
        self.events.append((now_s, text))

    def _enter(self, phase: Phase, now_s: float) -> None:
        self.phase = phase
        self.phase_started_s = now_s
        self._log(now_s, f"phase {phase.value}")

    def _finish(self, result: MissionResult, now_s: float, phase: Phase) -> None:
        self.result = result
        self._chains = {}
        self._enter(phase, now_s)
        self._log(now_s, ("OK: " if result.ok else "stopped: ") + result.reason)

    def _holds_settled(self) -> bool:
        if self.phase is not Phase.FAILED:
            return False
        settled = all(c.done or c.failed for c in self._chains.values())
        return settled or self._now_s >= self._hold_until_s

    def _connect(self, now_s: float) -> list[Setpoint]:
        missing = [s for s in self.plan.sysids if not self.fleet[s].heard]
        unsupported = [p for p in self.fleet if p.heard and p.adapter is None]
        if unsupported:
            p = unsupported[0]
            self.fail(f"vehicle {p.sysid}: {p.adapter_error}", now_s)
        elif not missing:
            self._log(now_s, f"all {len(self.plan.sysids)} vehicles heard")
            self._enter(Phase.PREFLIGHT, now_s)
        elif self.elapsed_s(now_s) > self.plan.connect_timeout_s:
            self.fail(f"vehicles {missing} not heard within {self.plan.connect_timeout_s:.0f} s", now_s)
        return []

    def _preflight(self, now_s: float) -> list[Setpoint]:
        problems = preflight_problems(self.fleet)
        if not problems:
            self.fleet.lock_reference()
            if self.operator:
                self._log(now_s, "preflight passed: ready (arm, take off)")
                self._enter(Phase.READY, now_s)
            else:
                self._begin_arm(now_s)
        elif self.started_s is not None and now_s - self.started_s > self.plan.connect_timeout_s:
            why = "; ".join(f"vehicle {s}: {', '.join(w)}" for s, w in sorted(problems.items()))
            self.fail(f"preflight not passed within {self.plan.connect_timeout_s:.0f} s: {why}", now_s)
        return []

    def _begin_arm(self, now_s: float) -> None:
        self._chains = {}
        for s in self.plan.sysids:
            adapter = self.fleet[s].adapter
            assert adapter is not None
            mode = adapter.takeoff_mode()
            self._chains[s] = CommandChain(s, ([mode] if mode is not None else []) + [adapter.arm()])
        self._enter(Phase.ARM, now_s)

    def _begin_takeoff(self, now_s: float) -> None:
        self._chains = {}
        for s in self.plan.sysids:
            p = self.fleet[s]
            assert p.adapter is not None
            spec = takeoff_spec(p.adapter, self._takeoff_alt_m[s], p.home)
            self._chains[s] = CommandChain(s, [spec], not_before_s=now_s + self.plan.takeoff_delay_s.get(s, 0.0))
        self._up = set()
        self._takeoff_requested = False
        self._enter(Phase.TAKEOFF, now_s)

    def _arm(self, now_s: float) -> list[Setpoint]:
        if all(c.done for c in self._chains.values()) and all(self.fleet[s].armed for s in self.plan.sysids):
            if self.operator and not self._takeoff_requested:
                self._chains = {}
                self._log(now_s, f"all {len(self.plan.sysids)} vehicles armed")
                self._enter(Phase.ARMED, now_s)
            else:
                self._begin_takeoff(now_s)
        elif self.elapsed_s(now_s) > self.plan.takeoff_timeout_s:
            self.fail("arming did not complete", now_s)
        return []

    def _takeoff(self, now_s: float) -> list[Setpoint]:
        for s in self.plan.sysids:
            if s not in self._up and self._chains[s].done and is_up(self.fleet[s], self._takeoff_alt_m[s]):
                self._up.add(s)
                self._log(now_s, f"vehicle {s} up at {self.fleet[s].relative_alt_m:.1f} m")
        if len(self._up) == len(self.plan.sysids):
            self._chains = {}
            if self.operator:
                self._log(now_s, "all vehicles up: airborne (start formation, hold, land)")
                self._enter(Phase.AIRBORNE, now_s)
            else:
                self._start_formation(now_s)
        elif self.elapsed_s(now_s) > self.plan.takeoff_timeout_s:
            down = sorted(set(self.plan.sysids) - self._up)
            self.fail(f"takeoff not complete within {self.plan.takeoff_timeout_s:.0f} s: vehicles {down}", now_s)
        return []

    def _start_formation(self, now_s: float) -> None:
        self.formation_start_s = now_s
        self.law_states = {}
        for s in self.plan.sysids:
            p = self.fleet[s]
            if not p.in_velocity_control:
                assert p.adapter is not None
                self._velocity_mode_at_s[s] = now_s + p.adapter.setpoint_prestream.duration_s
        self._enter(Phase.FORM_UP, now_s)

    def _velocity_mode(self, now_s: float) -> None:
        for s, at in list(self._velocity_mode_at_s.items()):
            if now_s >= at:
                adapter = self.fleet[s].adapter
                assert adapter is not None
                self._chains[s] = CommandChain(s, [adapter.velocity_control_mode()])
                del self._velocity_mode_at_s[s]

    def _check_modes(self, now_s: float) -> bool:
        for s in self.plan.sysids:
            if s in self._velocity_mode_at_s:
                continue
            p = self.fleet[s]
            chain = self._chains.get(s)
            if chain is not None and (not chain.done or chain.done_at_s is None
                                      or p.last_heartbeat_s <= chain.done_at_s):
                continue  # the mode was just acknowledged: the next HEARTBEAT shows it (1 Hz)
            if not p.in_velocity_control:
                self.fail(self._left_mode_reason(p, now_s), now_s, exclude=[s])
                return False
        return True

    def _control(self, now_s: float, t_traj_s: float) -> list[Setpoint]:
        assert self.formation_start_s is not None
        self._velocity_mode(now_s)
        if not self._check_modes(now_s):
            return []
        out = control(self.plan, self.fleet, self.trajectory, t_traj_s, self.law_states,
                      now_s - self.formation_start_s, now_s)  # fmt: skip
        if out is None:
            return hold_setpoints(self.fleet, self.plan.sysids)
        self.law_states = out.law_states
        self.last_control = out
        self.record.add(now_s - self.formation_start_s, out)
        return out.setpoints

    def _form_up(self, now_s: float) -> list[Setpoint]:
        # Before t0 every trajectory holds its start pose at rest.
        setpoints = self._control(now_s, self.trajectory.t0_s - 1.0)
        if self.phase is not Phase.FORM_UP:
            return setpoints
        elapsed = self.elapsed_s(now_s)
        errors = self.record.latest_error_m()
        in_control = not self._velocity_mode_at_s and all(self.fleet[s].in_velocity_control for s in self.plan.sysids)
        if elapsed >= self.plan.form_up_min_s and in_control and formed_up(errors, self.plan.form_up_tolerance_m):
            self.fly_start_s = now_s
            self._enter(Phase.FLY, now_s)
        elif elapsed > self.plan.form_up_timeout_s:
            worst = max(errors.items(), key=lambda kv: kv[1]) if errors else (None, math.nan)
            self.fail(f"form-up not reached within {self.plan.form_up_timeout_s:.0f} s "
                      f"(vehicle {worst[0]} |e|={worst[1]:.2f} m)", now_s)  # fmt: skip
        return setpoints

    def _fly(self, now_s: float) -> list[Setpoint]:
        assert self.fly_start_s is not None and self.formation_start_s is not None
        setpoints = self._control(now_s, now_s - self.fly_start_s)
        if self.phase is Phase.FLY and now_s - self.formation_start_s >= self.plan.duration_s:
            self._log(now_s, f"formation flight of {self.plan.duration_s:.0f} s complete")
            if self.operator:
                self._begin_hold(now_s, "the formation holds (land, RTL or start again)")
            else:
                self._enter(Phase.LAND, now_s)
        return setpoints

    def _land(self, now_s: float) -> list[Setpoint]:
        if not self._land_commanded:
            self._land_commanded = True
            self._chains = {}
            for s in self.plan.sysids:
                p = self.fleet[s]
                if p.adapter is None or is_down(p):
                    continue
                spec = p.adapter.land() if self._end_action == "land" else p.adapter.return_to_launch()
                self._chains[s] = CommandChain(s, [spec])
        if all(is_down(self.fleet[s]) for s in self.plan.sysids) and self.operator:
            self._log(now_s, f"all {len(self.plan.sysids)} vehicles down: ready")
            self._chains = {}
            self._land_commanded = False
            self._pending_failure = None
            self.result = None
            self._enter(Phase.READY, now_s)
        elif self.operator and self.elapsed_s(now_s) > self.plan.land_timeout_s:
            airborne = [s for s in self.plan.sysids if not is_down(self.fleet[s])]
            self._land_commanded = False
            self.fail(f"landing not complete within {self.plan.land_timeout_s:.0f} s: vehicles {airborne}", now_s)
        elif all(is_down(self.fleet[s]) for s in self.plan.sysids):
            reason = self._pending_failure or f"formation flown, {len(self.plan.sysids)} vehicles landed"
            self._finish(MissionResult(self._pending_failure is None, reason, self.interrupted), now_s, Phase.DONE)
        elif self.elapsed_s(now_s) > self.plan.land_timeout_s:
            # Do not hold in the air after a slow landing: report and stop.
            airborne = [s for s in self.plan.sysids if not is_down(self.fleet[s])]
            self._finish(MissionResult(False, f"landing not complete: vehicles {airborne}", self.interrupted),
                         now_s, Phase.DONE)  # fmt: skip
        return []

    # -- operator mode ---------------------------------------------------------------------------
    def _ready(self, now_s: float) -> list[Setpoint]:
        return []

    def _armed(self, now_s: float) -> list[Setpoint]:
        disarmed = [s for s in self.plan.sysids if not self.fleet[s].armed]
        if disarmed:
            self._log(now_s, f"vehicles {disarmed} disarmed on the ground: ready")
            self._enter(Phase.READY, now_s)
        return []

    def _idle(self, now_s: float) -> list[Setpoint]:
        return []

    def _all_down(self) -> bool:
        return all(is_down(self.fleet[s]) for s in self.plan.sysids)

    def _begin_hold(self, now_s: float, why: str, exclude: Sequence[int] = ()) -> None:
        self._chains = {
            p.sysid: CommandChain(p.sysid, [hold_spec(p.adapter)])
            for p in self.fleet
            if p.adapter is not None and p.armed and p.sysid not in exclude and not is_down(p)
            and self.fleet.link.is_connected(p.sysid, now_s)
        }  # fmt: skip
        self._velocity_mode_at_s = {}
        self._log(now_s, f"hold: {why}")
        self._enter(Phase.HOLD, now_s)

    def _check_ground_start(self, what: str) -> None:
        if not self.operator:
            raise MissionRequestError(f"{what}: the mission runs automatically (headless); "
                                      "start gcs with the TUI for an operator-driven mission")  # fmt: skip
        if self.phase in (Phase.CONNECT, Phase.PREFLIGHT):
            problems = preflight_problems(self.fleet)
            missing = [s for s in self.plan.sysids if not self.fleet[s].heard]
            why = (f"vehicles {missing} not heard" if missing else
                   "; ".join(f"vehicle {s}: {', '.join(w)}" for s, w in sorted(problems.items())) or "preflight")
            raise MissionRequestError(f"{what}: not ready ({why})")
        if self.phase is Phase.FAILED and not self._all_down():
            raise MissionRequestError(f"{what}: the mission failed with vehicles in the air; land or RTL first")

    def operator_arm(self, now_s: float) -> str:
        """Arm every vehicle (in its takeoff mode); the mission waits in ``armed``."""
        self._check_ground_start("arm")
        if self.phase is Phase.ARMED or (self.phase is Phase.ARM and not self._takeoff_requested):
            return "already armed" if self.phase is Phase.ARMED else "arming already"
        if self.phase not in (Phase.READY, Phase.FAILED):
            raise MissionRequestError(f"arm: not on the ground and ready (phase {self.phase.value})")
        self.result = None
        self._begin_arm(now_s)
        return f"arming {len(self.plan.sysids)} vehicles"

    def operator_takeoff(self, now_s: float, alt_m: float | None = None) -> str:
        """Take off every vehicle (arming first if needed) to ``alt_m`` (default: the config's)."""
        self._check_ground_start("takeoff")
        if self.phase not in (Phase.READY, Phase.FAILED, Phase.ARM, Phase.ARMED):
            raise MissionRequestError(f"takeoff: the fleet is not on the ground (phase {self.phase.value})")
        self._takeoff_alt_m = dict(self.plan.takeoff_alt_m) if alt_m is None else dict.fromkeys(self.plan.sysids, alt_m)
        self._takeoff_requested = True
        self.result = None
        if self.phase in (Phase.READY, Phase.FAILED):
            self._begin_arm(now_s)
        elif self.phase is Phase.ARMED:
            self._begin_takeoff(now_s)
        alts = sorted(set(self._takeoff_alt_m.values()))
        return f"taking off {len(self.plan.sysids)} vehicles to {'/'.join(f'{a:g}' for a in alts)} m"

    def operator_start_formation(self, now_s: float) -> str:
        """Start the formation (form_up, then fly) from the hover."""
        if not self.operator:
            raise MissionRequestError("start_formation: the mission runs automatically (headless)")
        if self.phase in ACTIVE_CONTROL:
            raise MissionRequestError(f"start_formation: already flying in formation (phase {self.phase.value})")
        if self.phase not in (Phase.AIRBORNE, Phase.HOLD):
            raise MissionRequestError(f"start_formation: take off first (phase {self.phase.value})")
        down = [s for s in self.plan.sysids if is_down(self.fleet[s])]
        if down:
            raise MissionRequestError(f"start_formation: vehicles {down} are not flying")
        self._chains = {}
        self.record = FlightRecord(self.plan.followers)
        self.fly_start_s = None
        self.last_control = None
        self._start_formation(now_s)
        return f"formation started: {len(self.plan.followers)} followers forming up on leader {self.plan.leader}"

    def operator_hold(
        self, now_s: float, reason: str = "requested by the operator", exclude: Sequence[int] = ()
    ) -> str:
        """Every flying vehicle (but ``exclude``) holds where it is."""
        if not self.operator:
            if self.phase in (Phase.DONE, Phase.FAILED):
                raise MissionRequestError(f"hold: the mission is over (phase {self.phase.value})")
            self.fail(f"hold {reason}", now_s, exclude)
            return "the mission stopped; every vehicle holds"
        if self.phase not in (Phase.TAKEOFF, Phase.AIRBORNE, Phase.FORM_UP, Phase.FLY, Phase.LAND, Phase.HOLD,
                              Phase.FAILED):  # fmt: skip
            raise MissionRequestError(f"hold: nothing is flying (phase {self.phase.value})")
        self._begin_hold(now_s, reason, exclude)
        return f"holding {len(self._chains)} vehicles"

    def operator_land(self, now_s: float, *, rtl: bool = False, reason: str = "requested by the operator") -> str:
        """LAND (or RTL) every vehicle; the operator mission is ``ready`` again when all are down."""
        what = "RTL" if rtl else "land"
        if self.phase not in LANDABLE:
            raise MissionRequestError(f"{what}: nothing to land (phase {self.phase.value})")
        action = "rtl" if rtl else "land"
        if self.phase is Phase.LAND and self._land_commanded and action == self._end_action:
            return "landing already" if not rtl else "returning already"
        self._end_action = action
        self._land_commanded = False
        self._velocity_mode_at_s = {}
        if not self.operator:
            self._pending_failure = f"{what} {reason} before the formation flight ended"
        self.result = None
        self._log(now_s, f"{what} {reason}")
        self._enter(Phase.LAND, now_s)
        return f"{'returning' if rtl else 'landing'} {len(self.plan.sysids)} vehicles"

    def set_offsets(self, offsets: dict[int, Offset], now_s: float) -> None:
        """Change the followers' desired offsets (in flight too); every follower needs one."""
        missing = [s for s in self.plan.followers if s not in offsets]
        if missing:
            raise MissionRequestError(f"set_shape: no offset for followers {missing}")
        from dataclasses import replace

        self.plan = replace(self.plan, offsets={s: offsets[s] for s in self.plan.followers})
        self._log(now_s, "offsets now " + ", ".join(f"{s}: ({o.dx_m:g}, {o.dy_m:g})" for s, o in
                                                    sorted(self.plan.offsets.items())))  # fmt: skip

    @property
    def land_commanded(self) -> bool:
        return self._land_commanded

    @property
    def chains(self) -> dict[int, CommandChain]:
        """The commands the mission has in progress, per vehicle (read-only use)."""
        return self._chains

    def metrics(self) -> dict[int, FollowerMetrics]:
        return self.record.metrics(threshold_m=self.plan.converge_threshold_m, settle_s=self.plan.settle_s)
