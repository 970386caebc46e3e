"""The offline formation simulator: the ground station's own mission, flown in-process.

``simulate(scenario)`` flies the pure mission (``formation.mission``: connect → preflight →
arm → takeoff → form_up → fly → land, the same machine, plan and rules as ``gcs``) against N
simulated ArduCopters (vehicle_sim's model and autopilot) in one process, deterministic and
faster than real time. ``InProcessLink`` is its shell: it observes each vehicle as its
telemetry would report it (the *estimated* state: noisy with ``[sim]`` noise) and turns the
mission's effects into calls on the vehicles: actions into mode changes / arm / takeoff (with
the MAV_RESULT each returns), setpoints into GUIDED velocity + yaw-rate targets
(SET_POSITION_TARGET_LOCAL_NED type_mask 1479 decoded by ``vehicle_sim.setpoint``).

Between the law and the vehicles, setpoints can be delayed (a FIFO delivering each one
`command_delay_s` later, at physics-step resolution) and dropped (seeded Bernoulli); commands
are not. Physics runs at the vehicles' own rate (SIM_RATE_HZ, 400 Hz), all vehicles in
lockstep; the mission ticks at the control rate (20 Hz) like the gcs.

Frames: the formation frame is NED about the leader's home (as in the gcs); each vehicle's
local NED is about its own home, which sits at a known offset in it (offline, this is exact).
Recorded series (``VehicleSeries``, ``FollowerSeries``) are in the fleet-origin frame of the
scenario (``home_ne_m``), times in seconds since boot.

Recorded: the true state of every vehicle at `record_rate_hz` until the formation flight ends,
and per follower at every control tick of the formation the true and the measured formation
errors (ex, ey, eψ) and the commands. Metrics use the true errors.
"""

from __future__ import annotations

import logging
import math
import random
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.kinematics import body_to_ned, formation_error
from formation.metrics import FollowerMetrics, follower_metrics
from formation.mission import AUTOMATIC, Mission, Phase
from formation.mission.actions import Action, ActionKind
from formation.mission.effects import Command, Effect, Notice, Setpoint, SetpointFrame, TimedNotice
from formation.mission.events import RETRYABLE_RESULTS, CommandResult, Tick
from formation.mission.observation import STATUS_TEXT_RECENT_S, FleetObs, LandedState, NotReady, Pose, VehicleObs
from formation.mission.text import describe, result_text
from formation.offline_leader import LeaderFlyer, OfflineLeaderError
from formation.offline_setup import home as _home
from formation.offline_setup import mission_plan, vehicle_params
from formation.report import ErrorSeries, FlightReport, Track, report_events
from formation.scenario import Scenario
from formation.separation import separation_of
from vehicle_sim import kernels
from vehicle_sim.gpsbias import ZERO
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import GuidedCommand, Stop, decode_local_ned
from vehicle_sim.vehicle import Vehicle

logger = logging.getLogger(__name__)

__all__ = ["FollowerSeries", "InProcessLink", "OfflineError", "OfflineResult", "VehicleSeries", "mission_plan",
           "offline_report", "simulate", "vehicle_params"]

TYPE_MASK_VEL_YAW_RATE = 1479  # velocity + yaw rate, as the gcs sends (ignore pos, accel, yaw)
FRAME = mavlink2.MAV_FRAME_LOCAL_NED

Progress = Callable[[float, float], None]

_ACTION_MODE = {
    ActionKind.TAKEOFF_MODE: Mode.GUIDED,
    ActionKind.VELOCITY_MODE: Mode.GUIDED,
    ActionKind.HOLD: Mode.BRAKE,
    ActionKind.LAND: Mode.LAND,
    ActionKind.RTL: Mode.RTL,
}
_ACTION_COMMAND = {
    ActionKind.ARM: "MAV_CMD_COMPONENT_ARM_DISARM",
    ActionKind.DISARM: "MAV_CMD_COMPONENT_ARM_DISARM",
    ActionKind.TAKEOFF: "MAV_CMD_NAV_TAKEOFF",
}


_LANDED = {int(s): s for s in LandedState}   # MAV_LANDED_STATE_* -> LandedState without the enum call
_MODE_NAME = {m: m.name for m in Mode}   # without the enum's name property, every tick
_LANDING_MODES = frozenset({Mode.LAND, Mode.RTL})  # VehicleObs.in_landing_mode: the autopilot lands it
_NO_POSITION = (NotReady.NO_GPS_FIX, NotReady.NO_POSITION)
_PREARM_FAILING = (NotReady.PREARM_FAILING,)
_tuple_new = tuple.__new__   # a NamedTuple without its Python-level __new__ (per vehicle per tick)
# The fields _observe gives, in this order (the rest keep their defaults).
_OBS_FIELDS = ("sysid", "heard", "connected", "autopilot_error", "armed", "mode_name", "in_velocity_control",
               "velocity_mode_name", "prestream_s", "landed_state", "relative_alt_m", "pose", "not_ready",
               "last_heartbeat_s", "position_rx_s", "recent_status_text", "latency_s", "in_landing_mode",
               "accel_ned_m_s2")
assert VehicleObs._fields == _OBS_FIELDS, "formation.offline._observe builds VehicleObs by position: update it"


class OfflineError(RuntimeError):
    """The scenario could not be flown (a command refused, a phase timed out)."""


@dataclass(frozen=True)
class VehicleSeries:
    """True state of one vehicle: time (s since boot), NED in the common frame (m), yaw (rad)."""

    t_s: np.ndarray
    n_m: np.ndarray
    e_m: np.ndarray
    d_m: np.ndarray
    yaw_rad: np.ndarray


@dataclass(frozen=True)
class FollowerSeries:
    """One follower at every control tick from formation start (time in s since boot).

    ex/ey/epsi: true formation error (from the true states); *_meas: the law's own error (from
    the estimates); vx/vy body-frame commanded velocity (m/s), wz yaw rate (rad/s), vz NED.
    """

    t_s: np.ndarray
    ex_m: np.ndarray
    ey_m: np.ndarray
    epsi_rad: np.ndarray
    ex_meas_m: np.ndarray
    ey_meas_m: np.ndarray
    epsi_meas_rad: np.ndarray
    vx_cmd_m_s: np.ndarray
    vy_cmd_m_s: np.ndarray
    wz_cmd_rad_s: np.ndarray
    vz_cmd_m_s: np.ndarray

    @property
    def cmd_vel_body_m_s(self) -> np.ndarray:
        return np.column_stack((self.vx_cmd_m_s, self.vy_cmd_m_s))


@dataclass(frozen=True)
class OfflineResult:
    scenario: Scenario
    formation_start_s: float  # law switched on (sim s since boot)
    fly_start_s: float  # trajectory clock started
    end_s: float  # the formation flight ended
    vehicles: dict[int, VehicleSeries]
    followers: dict[int, FollowerSeries]
    setpoints_sent: int = 0
    setpoints_dropped: int = 0
    mission: Mission | None = field(default=None, repr=False, compare=False)  # the mission as flown
    events: tuple[TimedNotice, ...] = field(default=(), repr=False, compare=False)  # its notices
    sim_time_s: float = 0.0  # simulated in all (boot to the end of the mission)

    def metrics(self, *, settle_s: float | None = None) -> dict[int, FollowerMetrics]:
        """Per follower sysid, from formation start (`settle_s` defaults to the scenario's)."""
        f = self.scenario.formation
        settle = f.settle_s if settle_s is None else settle_s
        return {
            sysid: follower_metrics(
                s.t_s, s.ex_m, s.ey_m, s.epsi_rad, start_s=self.formation_start_s,
                threshold_m=f.converge_threshold_m, settle_s=settle, cmd_vel_body_m_s=s.cmd_vel_body_m_s,
            )
            for sysid, s in self.followers.items()
        }


class _Sim:
    """The lockstep physics of all vehicles plus the setpoint link (delay FIFO, drops)."""

    def __init__(self, sc: Scenario) -> None:
        self.sc = sc
        sim = sc.sim
        self.cfgs = list(sc.fleet.vehicles)
        self.homes = {v.sysid: sc.home_ne_of(v) for v in self.cfgs}
        # Compiled physics and autopilot where numba is installed (SKEIN_JIT=0: pure Python; same flight).
        k = kernels.select(True)
        self.vehicles = {
            v.sysid: Vehicle(v.sysid, _home(sc, self.homes[v.sysid], v.home_hdg_deg), ParamStore(vehicle_params(sc, v)),
                             sim.seed, kernels=k)
            for v in self.cfgs
        }
        self._order = [self.vehicles[v.sysid] for v in self.cfgs]
        self.dt_s = self._order[0].dt_s
        self.steps = 0
        self.delay_steps = round(sim.command_delay_s / self.dt_s)
        self.fifos: dict[int, deque[tuple[int, GuidedCommand | Stop]]] = {s: deque() for s in self.vehicles}
        self._pending = 0
        self.link_rng = random.Random(f"{sim.seed}:link")
        self.sent = 0
        self.dropped = 0
        self.recording = True
        self.record_every = max(1, round(1.0 / (sim.record_rate_hz * self.dt_s)))
        self.truth: dict[int, list[tuple[float, float, float, float, float]]] = {s: [] for s in self.vehicles}

    @property
    def time_s(self) -> float:
        return self.steps * self.dt_s

    def send(self, sysid: int, vel_ned: tuple[float, float, float], yaw_rate: float) -> None:
        """One setpoint from the ground station to `sysid` (maybe lost, maybe late)."""
        self.sent += 1
        p = self.sc.sim.drop_probability
        if p > 0.0 and self.link_rng.random() < p:
            self.dropped += 1
            return
        v = self.vehicles[sysid]
        est = v.estimate
        cmd = decode_local_ned(FRAME, TYPE_MASK_VEL_YAW_RATE, (0.0, 0.0, 0.0), vel_ned, (0.0, 0.0, 0.0), 0.0,
                               yaw_rate, (est.n_m, est.e_m, est.d_m), est.yaw_rad)
        if self.delay_steps == 0:
            v.guided_setpoint(cmd)
        else:
            self.fifos[sysid].append((self.steps + self.delay_steps, cmd))
            self._pending += 1

    def _deliver(self) -> None:
        now = self.steps
        for sysid, q in self.fifos.items():
            while q and q[0][0] <= now:
                self.vehicles[sysid].guided_setpoint(q.popleft()[1])
                self._pending -= 1

    def advance(self, n: int) -> None:
        """Step every vehicle `n` physics steps, delivering due setpoints and recording truth.

        Vehicles do not interact between events (a setpoint delivery or a recording), so each
        is advanced to the next event in one call: the same result as stepping them in turn.
        """
        order = self._order
        every = self.record_every
        while n > 0:
            if self._pending:
                self._deliver()
            k = min(n, every - self.steps % every)
            if self._pending:
                k = min(k, max(1, min(q[0][0] for q in self.fifos.values() if q) - self.steps))
            for v in order:
                v.advance(k)
            self.steps += k
            n -= k
            if self.recording and self.steps % every == 0:
                self._record()

    def _record(self) -> None:
        t = self.time_s
        for sysid, v in self.vehicles.items():
            s = v.truth
            hn, he = self.homes[sysid]
            self.truth[sysid].append((t, s.n_m + hn, s.e_m + he, s.d_m, s.yaw_rad))

    def true_pose(self, sysid: int) -> tuple[float, ...]:
        """(n, e, d, yaw) now: common frame m, rad (the row recorded now, if one was)."""
        rows = self.truth[sysid]
        if rows and rows[-1][0] == self.time_s:
            return rows[-1][1:]
        s = self.vehicles[sysid].truth
        hn, he = self.homes[sysid]
        return s.n_m + hn, s.e_m + he, s.d_m, s.yaw_rad


class InProcessLink:
    """The offline shell of the mission: observations from in-process vehicles, effects into calls.

    Command results are held until the next tick (as the gcs feeds its ACKs), so both shells
    present the mission with the same sequence of events."""

    def __init__(self, sim: _Sim, leader: int) -> None:
        self.sim = sim
        self.origin = sim.homes[leader]  # the formation frame: NED about the leader's home
        self._leader = sim.vehicles[leader]   # whose reported home (a GPS bias moves it) the gcs's frame is about
        self.results: list[CommandResult] = []
        cfg = sim.sc.sim
        self.telemetry_delay_s = cfg.telemetry_delay_s
        # What a ground station would measure as the round trip (TIMESYNC): up + down.
        self.latency_s = cfg.telemetry_delay_s + cfg.command_delay_s
        self._seen: deque[tuple[float, FleetObs]] = deque()
        self._texts: dict[int, deque[tuple[float, str]]] = {s: deque(maxlen=8) for s in sim.vehicles}

    def observe(self, now_s: float) -> FleetObs:
        """The fleet as the ground station sees it now: ``telemetry_delay_s`` late (a sample of
        the control ticks, so the delay is resolved to the control period), received now."""
        fresh = FleetObs({s: self._observe(s, v, now_s) for s, v in self.sim.vehicles.items()})
        if self.telemetry_delay_s <= 0.0:
            return fresh
        self._seen.append((now_s, fresh))
        while len(self._seen) > 1 and self._seen[1][0] <= now_s - self.telemetry_delay_s + 1e-9:
            self._seen.popleft()
        late = self._seen[0][1]
        return FleetObs({s: v._replace(last_heartbeat_s=now_s, position_rx_s=now_s if v.pose is not None
                                    else v.position_rx_s) for s, v in late.vehicles.items()})

    def _observe(self, sysid: int, v: Vehicle, now_s: float) -> VehicleObs:
        texts = self._texts[sysid]   # in time order: the newest recent one is the last, if recent
        for _sev, text in v.pop_status_texts():
            texts.append((now_s, text))
        recent = texts[-1][1] if texts and now_s - texts[-1][0] <= STATUS_TEXT_RECENT_S else None
        ready = v.position_ok
        if ready or v.gps_origin_fixed:   # a position from the EKF origin on, as GLOBAL_POSITION_INT
            est = v.estimate
            hn, he = self.sim.homes[sysid]
            on, oe = self.origin
            n, e, d = est.n_m + hn - on, est.e_m + he - oe, est.d_m
            b, lb = v.home_offset_ned_m, self._leader.home_offset_ned_m
            if b is not ZERO or lb is not ZERO:   # a GPS bias: where it says it is, about the leader's reported home
                n, e, d = n + b[0] - lb[0], e + b[1] - lb[1], d + b[2] - lb[2]
            pose: Pose | None = _tuple_new(Pose, (n, e, d, est.vn_m_s, est.ve_m_s, est.vd_m_s, est.yaw_rad,
                                                  est.r_rad_s))
            alt_m: float | None = -est.d_m
            position_rx_s = now_s
        else:
            pose = alt_m = None
            position_rx_s = -math.inf
        if ready:
            not_ready: tuple[NotReady, ...] = _PREARM_FAILING if v.prearm_failures() else ()
        else:
            not_ready = _NO_POSITION
        mode = v.mode
        return _tuple_new(VehicleObs, (sysid, True, True, None, v.armed, _MODE_NAME[mode], mode == Mode.GUIDED,
                                       "GUIDED", 0.0, _LANDED[v.landed_state()], alt_m, pose, not_ready, now_s,
                                       position_rx_s, recent, self.latency_s, mode in _LANDING_MODES, None))

    def apply(self, effects: list[Effect]) -> None:
        for e in effects:
            if isinstance(e, Setpoint):
                self._setpoint(e)
            elif isinstance(e, Command):
                self._command(e)

    def _setpoint(self, sp: Setpoint) -> None:
        if sp.frame is SetpointFrame.NED:
            vel = (sp.vx_m_s, sp.vy_m_s, sp.vz_m_s)
        else:  # body → NED by the measured yaw, as the gcs's LOCAL_NED setpoints
            vel = (*body_to_ned(sp.vx_m_s, sp.vy_m_s, sp.yaw_rad), sp.vz_m_s)
        self.sim.send(sp.sysid, vel, sp.yaw_rate_rad_s)

    def _command(self, cmd: Command) -> None:
        v = self.sim.vehicles[cmd.sysid]
        a: Action = cmd.action
        k = a.kind
        if k in _ACTION_MODE:
            result, name = v.set_mode(_ACTION_MODE[k]), "MAV_CMD_DO_SET_MODE"
        elif k is ActionKind.SET_MODE:
            assert a.mode is not None
            try:
                result, name = v.set_mode(Mode[a.mode.upper()]), "MAV_CMD_DO_SET_MODE"
            except KeyError:
                result, name = mavlink2.MAV_RESULT_DENIED, "MAV_CMD_DO_SET_MODE"
        elif k is ActionKind.ARM:
            result, name = v.arm(), _ACTION_COMMAND[k]
        elif k is ActionKind.DISARM:
            result, name = v.disarm(), _ACTION_COMMAND[k]
        else:
            assert k is ActionKind.TAKEOFF and a.alt_m is not None
            result, name = v.takeoff(a.alt_m), _ACTION_COMMAND[k]
        entry = mavlink2.enums["MAV_RESULT"].get(result)
        detail = entry.name if entry is not None else f"MAV_RESULT({result})"
        accepted = result == mavlink2.MAV_RESULT_ACCEPTED
        said = self._said(cmd.sysid, v)
        self.results.append(CommandResult(
            cmd.cmd_id, cmd.sysid, a, accepted, name, "" if accepted else detail, result,
            said=None if accepted else said,
            retryable=result in RETRYABLE_RESULTS))

    def _said(self, sysid: int, v: Vehicle) -> str | None:
        """What the vehicle just said (its reason for a refusal), kept for the observations too."""
        texts = v.pop_status_texts()
        for _sev, text in texts:
            self._texts[sysid].append((self.sim.time_s, text))
        return min(texts)[1] if texts else None


def simulate(sc: Scenario, *, duration_s: float | None = None, progress: Progress | None = None,
             progress_every_s: float = 10.0, land: bool = True, record_landing: bool = False) -> OfflineResult:
    """Fly scenario `sc` offline through the gcs's mission; `duration_s` overrides the formation
    flight time. With ``land=False`` the run stops when the formation flight ends (no landing);
    ``record_landing``: the vehicles' true states are recorded through the landing too."""
    plan = mission_plan(sc, duration_s)
    mission = Mission(plan, AUTOMATIC)
    sim = _Sim(sc)
    link = InProcessLink(sim, plan.leader)
    flyer = _leader_flyer(sc, sim, plan.leader) if plan.external_leader else None
    n_ctrl = max(1, round(1.0 / (sc.timing.control_rate_hz * sim.dt_s)))
    rows: dict[int, list[tuple[float, ...]]] = {s: [] for s in plan.followers}
    next_progress = progress_every_s
    end_s: float | None = None
    recorded = 0
    notices: list[TimedNotice] = []
    while not mission.finished:
        now = sim.time_s
        if flyer is not None:
            flyer.tick(now)
        results, link.results = link.results, []
        effects = [e for r in results for e in mission.handle(r, now)]
        effects += mission.handle(Tick(link.observe(now)), now)
        link.apply(effects)
        for e in effects:
            if isinstance(e, Notice):
                notices.append(TimedNotice(now, e))
                logger.info("t=%.2fs %s", now, describe(e))
        if len(mission.record.t_s) > recorded and mission.last_control is not None:
            recorded = len(mission.record.t_s)
            _record_tick(rows, sim, mission, now)
            assert mission.formation_start_s is not None
            elapsed = now - mission.formation_start_s
            if progress is not None and elapsed >= next_progress:
                progress(elapsed, plan.duration_s)
                next_progress += progress_every_s
        if end_s is None and mission.formation_start_s is not None and mission.phase not in (Phase.FORM_UP,
                                                                                              Phase.FLY):
            end_s = now
            sim.recording = record_landing
            if not land:
                break
        sim.advance(n_ctrl)
    result = mission.result
    if result is not None and not result.ok:
        raise OfflineError(result_text(result))
    if mission.formation_start_s is None or mission.fly_start_s is None:
        raise OfflineError("the formation never started")  # pragma: no cover - a failure says why first
    vehicles = {}
    for sysid, rec in sim.truth.items():
        a = np.asarray(rec, dtype=float).reshape(-1, 5)
        vehicles[sysid] = VehicleSeries(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4])
    followers = {}
    for sysid, frows in rows.items():
        a = np.asarray(frows, dtype=float).reshape(-1, 11)
        followers[sysid] = FollowerSeries(*(a[:, i] for i in range(11)))
    return OfflineResult(
        scenario=sc, formation_start_s=mission.formation_start_s, fly_start_s=mission.fly_start_s,
        end_s=sim.time_s if end_s is None else end_s, vehicles=vehicles, followers=followers,
        setpoints_sent=sim.sent, setpoints_dropped=sim.dropped, mission=mission, events=tuple(notices),
        sim_time_s=sim.time_s,
    )


def _leader_flyer(sc: Scenario, sim: _Sim, leader: int) -> LeaderFlyer:
    """The leader's own ground station (kind "external"): its ``[sim] leader_mission``, started."""
    path = sc.sim.leader_mission
    if path is None:
        raise OfflineError(f"{sc.source}: [trajectory] kind = \"external\": the offline simulator flies the leader's "
                           "own mission: set [sim] leader_mission (a .plan or .waypoints file)")
    try:
        return LeaderFlyer(sim.vehicles[leader], path)
    except OfflineLeaderError as exc:
        raise OfflineError(f"{sc.source}: sim.leader_mission: {exc}") from None


def _record_tick(rows: dict[int, list[tuple[float, ...]]], sim: _Sim, mission: Mission, now: float) -> None:
    """The true errors at this control tick, beside what the law measured and commanded."""
    out = mission.last_control
    assert out is not None
    tl = sim.true_pose(mission.roster.leader)
    sps = {sp.sysid: sp for sp in out.setpoints}
    for sysid, (mx, my, mpsi) in out.errors.items():
        tf = sim.true_pose(sysid)
        ex, ey, ep = formation_error((tl[0], tl[1]), tl[3], (tf[0], tf[1]), tf[3], mission.roster.offsets[sysid].xy)
        sp = sps[sysid]
        rows[sysid].append((now, ex, ey, ep, mx, my, mpsi, sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, sp.vz_m_s))


def offline_report(r: OfflineResult) -> FlightReport:
    """The run as ``formation.report`` writes it: true states from formation start, formation frame."""
    sc = r.scenario
    lid = sc.fleet.leader.sysid
    on, oe = sc.home_ne_of(sc.fleet.leader)
    t0 = r.formation_start_s
    tracks = {}
    for s, v in r.vehicles.items():
        keep = v.t_s >= t0 - 1e-9
        tracks[s] = Track(v.t_s[keep] - t0, v.n_m[keep] - on, v.e_m[keep] - oe, v.d_m[keep], v.yaw_rad[keep])
    errors = {s: ErrorSeries(f.t_s - t0, f.ex_m, f.ey_m, f.epsi_rad, f.vx_cmd_m_s, f.vy_cmd_m_s,
                             measured=(f.ex_meas_m, f.ey_meas_m, f.epsi_meas_rad))
              for s, f in r.followers.items()}
    m = r.mission
    events = report_events(r.events, m.started_s if m is not None else 0.0)
    return FlightReport(
        leader=lid, followers=tuple(v.sysid for v in sc.fleet.followers), ok=True,
        reason=result_text(m.result) if m is not None and m.result is not None else "flown",
        interrupted=False, final_phase=m.phase.value if m is not None else "done",
        formation_start_s=r.formation_start_s, fly_start_s=r.fly_start_s, end_s=r.end_s,
        metrics=r.metrics(), tracks=tracks, errors=errors, law=sc.formation.law.switching, events=events,
        extras={"setpoints_sent": r.setpoints_sent, "setpoints_dropped": r.setpoints_dropped,
                "settle_s": sc.formation.settle_s, "source": sc.source,
                "frame_alignment": m.datum.summary() if m is not None else None,
                "safety_filter": m.safety.summary() if m is not None else None},
        # The whole recorded run (from boot, true states; every vehicle recorded at the same instants).
        separation=separation_of(r.vehicles[lid].t_s, {s: (v.n_m, v.e_m, v.d_m) for s, v in r.vehicles.items()},
                                 sc.formation.safety_radius_m),
        min_separation_m=sc.formation.min_separation_m,
    )
