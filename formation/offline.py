"""The offline formation simulator: N simulated ArduCopters and the formation law in one process.

It flies a `Scenario` exactly as the ground station would, but in-process and deterministic:

1. preflight — wait for every vehicle's position estimate (GPS lock), GUIDED, arm;
2. takeoff — NAV_TAKEOFF to the fleet's takeoff altitude (per-vehicle delay), wait until done;
3. formation — every control tick (default 20 Hz) read each vehicle's *estimated* state (what
   its telemetry reports; noisy with `[sim]` noise), command the leader along the trajectory
   with `leader_command` and each follower with `follower_command` from the leader's measured
   position, body-frame velocity, yaw and yaw rate, and send each vehicle the same velocity +
   yaw-rate setpoint the gcs sends (SET_POSITION_TARGET_LOCAL_NED, type_mask 1479, decoded by
   `vehicle_sim.setpoint.decode_local_ned`). The trajectory clock is held at 0 during form-up
   and runs once every follower is within `form_up_tolerance_m` (the gcs's rule).

Between the law and the vehicles, setpoints can be delayed (a FIFO delivering each one
`command_delay_s` later, at physics-step resolution) and dropped (seeded Bernoulli).
Physics runs at the vehicles' own rate (SIM_RATE_HZ, 400 Hz), all vehicles in lockstep.

Frames: the common formation frame is NED about the fleet origin; each vehicle's local NED is
about its home, which sits at a known `home_ne_m` offset in it (offline, this is exact).

Recorded: the true state of every vehicle at `record_rate_hz`, and per follower at every
control tick the true and the measured formation errors (ex, ey, eψ) and the commands.
Metrics use the true errors.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.config import ConfigError
from formation.kinematics import formation_error
from formation.leader import leader_command
from formation.metrics import FollowerMetrics, follower_metrics
from formation.scenario import Scenario
from formation.sliding_mode import FollowerInput, LawState, LeaderInput, follower_command
from formation.trajectory import TrajectorySample, make_trajectory
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import decode_local_ned
from vehicle_sim.telemetry import Home
from vehicle_sim.vehicle import Vehicle

__all__ = ["FollowerSeries", "OfflineError", "OfflineResult", "VehicleSeries", "simulate"]

TYPE_MASK_VEL_YAW_RATE = 1479  # velocity + yaw rate, as the gcs sends (ignore pos, accel, yaw)
FRAME = mavlink2.MAV_FRAME_LOCAL_NED
PREFLIGHT_TIMEOUT_S = 30.0
TAKEOFF_TIMEOUT_S = 60.0
EARTH_RADIUS_M = 6378137.0

Progress = Callable[[float, float], None]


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
    end_s: float
    vehicles: dict[int, VehicleSeries]
    followers: dict[int, FollowerSeries]
    setpoints_sent: int = 0
    setpoints_dropped: int = 0
    extras: dict[str, float] = field(default_factory=dict)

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


def vehicle_params(sc: Scenario) -> dict[str, float]:
    """Parameter overrides for every simulated vehicle: ``[fleet.params]`` plus the SIM_*
    noise/wind settings of ``[sim]``, checked against vehicle_sim's parameter table.
    Raises ConfigError naming the key and the scenario file."""
    out = dict(sc.fleet.params)
    for name, value in sc.sim.sim_params().items():
        if name in out:
            raise ConfigError(f"{sc.source}: fleet.params.{name}: set it with the [sim] key instead")
        out[name] = value
    store = ParamStore()
    for name, value in out.items():
        try:
            store.force(name, value)
        except KeyError:
            raise ConfigError(f"{sc.source}: fleet.params.{name}: unknown vehicle parameter") from None
        except ValueError as exc:
            raise ConfigError(f"{sc.source}: fleet.params.{name}: {exc}") from None
    return out


def _home(sc: Scenario, ne: tuple[float, float], hdg_deg: float) -> Home:
    f = sc.fleet
    lat0 = math.radians(f.origin_lat_deg)
    lat = f.origin_lat_deg + math.degrees(ne[0] / EARTH_RADIUS_M)
    lon = f.origin_lon_deg + math.degrees(ne[1] / (EARTH_RADIUS_M * math.cos(lat0)))
    return Home(lat, lon, f.origin_alt_m, hdg_deg)


def _euler_yaw_rate(roll: float, pitch: float, q: float, r: float) -> float:
    """ψ̇ from body rates: (q sin φ + r cos φ) / cos θ."""
    return (q * math.sin(roll) + r * math.cos(roll)) / math.cos(pitch)


class _Sim:
    """The lockstep physics of all vehicles plus the command link (delay FIFO, drops)."""

    def __init__(self, sc: Scenario) -> None:
        self.sc = sc
        sim = sc.sim
        overrides = vehicle_params(sc)
        self.cfgs = list(sc.fleet.vehicles)
        self.homes = {v.sysid: sc.home_ne_of(v) for v in self.cfgs}
        self.vehicles = {
            v.sysid: Vehicle(v.sysid, _home(sc, self.homes[v.sysid], v.home_hdg_deg), ParamStore(overrides), sim.seed)
            for v in self.cfgs
        }
        self._order = [self.vehicles[v.sysid] for v in self.cfgs]
        self.dt_s = self._order[0].dt_s
        self.steps = 0
        self.delay_steps = round(sim.command_delay_s / self.dt_s)
        self.fifos: dict[int, deque] = {s: deque() for s in self.vehicles}
        self._pending = 0
        self.link_rng = random.Random(f"{sim.seed}:link")
        self.sent = 0
        self.dropped = 0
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
            if self.steps % every == 0:
                self._record()

    def _record(self) -> None:
        t = self.time_s
        for sysid, v in self.vehicles.items():
            s = v.truth
            hn, he = self.homes[sysid]
            self.truth[sysid].append((t, s.n_m + hn, s.e_m + he, s.d_m, s.euler_rad[2]))

    def measured(self, sysid: int) -> tuple[tuple[float, float, float], tuple[float, float, float], float, float]:
        """(NED position in the common frame, NED velocity, yaw, yaw rate) as telemetry reports."""
        est = self.vehicles[sysid].estimate
        hn, he = self.homes[sysid]
        rate = _euler_yaw_rate(est.roll_rad, est.pitch_rad, est.q_rad_s, est.r_rad_s)
        return (est.n_m + hn, est.e_m + he, est.d_m), (est.vn_m_s, est.ve_m_s, est.vd_m_s), est.yaw_rad, rate

    def true_pose(self, sysid: int) -> tuple[float, float, float, float]:
        s = self.vehicles[sysid].truth
        hn, he = self.homes[sysid]
        return s.n_m + hn, s.e_m + he, s.d_m, s.euler_rad[2]


def _check(result: int, what: str, sysid: int) -> None:
    if result != mavlink2.MAV_RESULT_ACCEPTED:
        raise OfflineError(f"vehicle {sysid}: {what} refused (MAV_RESULT {result})")


def _shift(ref: TrajectorySample, ne: tuple[float, float]) -> TrajectorySample:
    p = ref.pos_ned_m
    return TrajectorySample((p[0] + ne[0], p[1] + ne[1], p[2]), ref.vel_ned_m_s, ref.acc_ned_m_s2, ref.yaw_rad,
                            ref.yaw_rate_rad_s)


def simulate(sc: Scenario, *, duration_s: float | None = None, progress: Progress | None = None,
             progress_every_s: float = 10.0) -> OfflineResult:
    """Fly scenario `sc` offline; `duration_s` overrides the formation flight time."""
    sim = _Sim(sc)
    fleet = sc.fleet
    leader_cfg = fleet.leader
    lid = leader_cfg.sysid
    offsets = sc.offsets
    law = sc.formation.law
    traj = make_trajectory(sc.trajectory)
    lhome = sim.homes[lid]
    flight_s = sc.flight_duration_s() if duration_s is None else duration_s

    # 1. preflight: GPS lock, GUIDED, arm.
    while not all(v.position_ok for v in sim.vehicles.values()):
        if sim.time_s > PREFLIGHT_TIMEOUT_S:
            raise OfflineError("no position estimate (GPS lock) within the preflight timeout")
        sim.advance(1)
    for sysid, v in sim.vehicles.items():
        _check(v.set_mode(Mode.GUIDED), "GUIDED", sysid)
        _check(v.arm(), "arm", sysid)

    # 2. takeoff, each vehicle after its delay; done when none is still taking off.
    t_pre = sim.time_s
    pending = {v.sysid: t_pre + fleet.takeoff_delay_of(v) for v in fleet.vehicles}
    while True:
        for sysid, t_go in list(pending.items()):
            if sim.time_s >= t_go:
                cfg = next(c for c in fleet.vehicles if c.sysid == sysid)
                _check(sim.vehicles[sysid].takeoff(fleet.takeoff_alt_of(cfg)), "takeoff", sysid)
                del pending[sysid]
        if not pending and all(not v.taking_off and not v.landed for v in sim.vehicles.values()):
            break
        if sim.time_s - t_pre > TAKEOFF_TIMEOUT_S:
            raise OfflineError("takeoff did not complete within the takeoff timeout")
        sim.advance(1)

    # 3. formation: form-up (trajectory clock held at 0), then fly.
    n_ctrl = max(1, round(1.0 / (sc.timing.control_rate_hz * sim.dt_s)))
    t_form = sim.time_s
    t_fly: float | None = None
    states = {s: LawState() for s in offsets}
    rows: dict[int, list[tuple[float, ...]]] = {s: [] for s in offsets}
    next_progress = progress_every_s
    f_cfg = sc.formation
    while True:
        now = sim.time_s
        elapsed = now - t_form
        if elapsed >= flight_s - 1e-9:
            break
        if t_fly is None and elapsed > f_cfg.form_up_timeout_s:
            raise OfflineError(f"form-up did not complete within {f_cfg.form_up_timeout_s:g} s")
        ref = _shift(traj.sample(0.0 if t_fly is None else now - t_fly), lhome)
        lpos, lvel, lyaw, lrate = sim.measured(lid)
        lcmd = leader_command(ref, lpos, lyaw, sc.leader)
        leader_in = LeaderInput.from_ned(lpos, lvel, lyaw, lrate)
        tl = sim.true_pose(lid)
        worst = 0.0
        for sysid, off in offsets.items():
            fpos, _fvel, fyaw, _ = sim.measured(sysid)
            cmd, states[sysid] = follower_command(states[sysid], leader_in, FollowerInput(fpos, fyaw), off, law, now)
            sim.send(sysid, cmd.vel_ned_m_s(fyaw), cmd.yaw_rate_rad_s)
            tf = sim.true_pose(sysid)
            ex, ey, ep = formation_error((tl[0], tl[1]), tl[3], (tf[0], tf[1]), tf[3], off.xy)
            rows[sysid].append((now, ex, ey, ep, cmd.ex_m, cmd.ey_m, cmd.epsi_rad, cmd.vx_body_m_s,
                                cmd.vy_body_m_s, cmd.yaw_rate_rad_s, cmd.vz_ned_m_s))
            worst = max(worst, math.hypot(cmd.ex_m, cmd.ey_m))
        sim.send(lid, lcmd.vel_ned_m_s, lcmd.yaw_rate_rad_s)
        if t_fly is None and worst <= f_cfg.form_up_tolerance_m and elapsed >= f_cfg.form_up_min_s:
            t_fly = now  # the trajectory starts at the next tick
        if progress is not None and elapsed >= next_progress:
            progress(elapsed, flight_s)
            next_progress += progress_every_s
        sim.advance(n_ctrl)

    vehicles = {}
    for sysid, rec in sim.truth.items():
        a = np.asarray(rec, dtype=float).reshape(-1, 5)
        vehicles[sysid] = VehicleSeries(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4])
    followers = {}
    for sysid, rec in rows.items():
        a = np.asarray(rec, dtype=float).reshape(-1, 11)
        followers[sysid] = FollowerSeries(*(a[:, i] for i in range(11)))
    return OfflineResult(
        scenario=sc, formation_start_s=t_form, fly_start_s=t_form if t_fly is None else t_fly, end_s=sim.time_s,
        vehicles=vehicles, followers=followers, setpoints_sent=sim.sent, setpoints_dropped=sim.dropped,
    )
