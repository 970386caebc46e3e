"""A formation scenario as frozen dataclasses, loaded strictly from the ground station's TOML.

The offline simulator (:mod:`formation.offline`) reads the SAME files as the ground station
(`configs/paper.toml`, ...). Tables:

- ``[fleet]`` with ``[[fleet.vehicles]]`` (sysid, role, home offset and heading, takeoff
  altitude/delay), ``[formation]`` (shape, law, form-up and metric thresholds), ``[leader]``
  and ``[trajectory]``;
- ``[gcs]`` and ``[link]`` belong to the ground station and are validated by its loader; here
  only ``gcs.control_rate_hz`` (default 20 Hz) and ``gcs.duration_s`` are read (type-checked);
  every other key in them is ignored;
- ``[sim]`` (offline only, optional): seed, GPS-like noise, wind, command delay and drops,
  the paper's common start point, recording rate. Vehicle parameter overrides are
  ``[fleet.params]`` and, per vehicle, ``[[fleet.vehicles]] params``, shared with the gcs (it passes
  them to the vehicles it spawns).

The fleet and formation dataclasses here are THE definition: ``gcs/config.py`` imports them.

Frames: the common formation frame is NED about the fleet origin; a vehicle's home is at
``home_ne_m`` in it (its own LOCAL_POSITION_NED is about that home); the trajectory is NED
about the leader's home; the trajectory clock starts when the fly phase starts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from formation.config import ConfigError, from_mapping, load_toml
from formation.geodesy import LocalTangentPlane
from formation.leader import LeaderParams
from formation.route.config import build_from_spec
from formation.route.feasible import fleet_limits, lowest, route_problem
from formation.shapes import Offset, ShapeConfig, offsets_for
from formation.shapes import min_separation_m as min_separation_m_of
from formation.sliding_mode import SlidingModeParams
from formation.trajectory import TrajectoryConfig, make_trajectory, resolve_route_file

__all__ = [
    "ConfigError",
    "FleetConfig",
    "FormationConfig",
    "Scenario",
    "ShapeChange",
    "SimConfig",
    "TimingConfig",
    "VehicleConfig",
    "changes_problem",
    "load_scenario",
    "placed_trajectory",
    "route_warnings",
    "scenario_from_mapping",
]


@dataclass(frozen=True)
class VehicleConfig:
    """One ``[[fleet.vehicles]]`` entry (same keys as the gcs)."""

    sysid: int
    role: Literal["leader", "follower"]
    home_ne_m: tuple[float, float] = (0.0, 0.0)  # home in the common frame (fleet origin), m
    home_hdg_deg: float = 0.0
    takeoff_alt_m: float | None = None  # default: fleet.takeoff_alt_m
    takeoff_delay_s: float | None = None  # default: index × fleet.takeoff_stagger_s
    # This vehicle's parameter overrides, over [fleet.params] (a simulated vehicle only: e.g. a slower
    # airframe, SIM_SPEED_MAX = 1.0); checked and passed like [fleet.params].
    params: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 250:
            raise ValueError(f"sysid must be 1..250, got {self.sysid}")
        if self.takeoff_alt_m is not None and not self.takeoff_alt_m > 0.0:
            raise ValueError(f"takeoff_alt_m must be > 0, got {self.takeoff_alt_m}")
        if self.takeoff_delay_s is not None and self.takeoff_delay_s < 0.0:
            raise ValueError("takeoff_delay_s must be >= 0")
        if not 0.0 <= self.home_hdg_deg < 360.0:
            raise ValueError(f"home_hdg_deg must be in [0, 360), got {self.home_hdg_deg}")


@dataclass(frozen=True)
class FleetConfig:
    """``[fleet]`` (same keys as the gcs). Follower k (in config order) takes shape slot k."""

    vehicles: tuple[VehicleConfig, ...]
    origin_lat_deg: float = -35.363262  # ArduPilot SITL's CMAC
    origin_lon_deg: float = 149.165237
    origin_alt_m: float = 584.0
    takeoff_alt_m: float = 5.0
    takeoff_stagger_s: float = 0.0
    min_spawn_separation_m: float = 2.0
    # Which autopilot gcs --spawn's vehicle_sim processes speak as (vehicle_sim --autopilot): the
    # same airframe either way; [fleet.params] then uses that personality's parameter names
    # (PX4's, e.g. MPC_ACC_HOR, NAV_DLL_ACT). The offline simulator flies "ardupilot" only.
    autopilot: Literal["ardupilot", "px4"] = "ardupilot"
    # gcs --spawn runs its follower vehicle_sim processes this much nicer (lower CPU priority, as
    # nice(1)) than itself, 0..19: on a machine the fleet fills, the station's control loop stays
    # on time. The vehicles' physics is paced in sim time and only needs its share; a station held
    # up is late for every vehicle at once. The leader keeps the gcs's priority: its telemetry
    # triggers every control tick. 100 vehicles on 2 cores (the gcs waiting for a CPU / worst
    # setpoint gap p99): 0: 34 % / 76 ms; 10: 14 % / 66 ms; 19: 7 % / 53-55 ms (configs/line100.toml).
    # Unset: gcs.shell.spawn.spawn_increment decides, 10 only for a fleet that would take half the
    # machine, else 0 (a nicer vehicle waits tens of ms for a CPU whenever the gcs runs, which at
    # --speedup 8 is a half-second hole in its telemetry).
    spawn_nice: int | None = None
    # [fleet.params]: vehicle parameter overrides for every simulated vehicle (ArduPilot names,
    # e.g. WPNAV_ACCEL). The gcs passes them to the vehicle_sim processes it spawns
    # (--param NAME=VALUE), the offline simulator to its in-process vehicles; real vehicles
    # keep their own parameters.
    params: dict[str, float] = field(default_factory=dict)
    # One datum for the fleet (formation.mission.datum): before take-off, on the ground at their
    # homes, each vehicle's position against the leader's is measured over align_window_s and the
    # difference from the configured homes removed from what the gcs sees of it (false: not aligned);
    # a vertical disagreement above max_altitude_disagreement_m, or a horizontal one above
    # max_home_disagreement_m (not standing at its home?), is refused before anything takes off.
    align_frames: bool = True
    align_window_s: float = 1.0
    max_altitude_disagreement_m: float = 3.0
    max_home_disagreement_m: float = 3.0

    def __post_init__(self) -> None:
        if not -90.0 <= self.origin_lat_deg <= 90.0 or not -180.0 <= self.origin_lon_deg <= 180.0:
            raise ValueError("origin_lat_deg/origin_lon_deg out of range")
        if not self.takeoff_alt_m > 0.0:
            raise ValueError("takeoff_alt_m must be > 0")
        if self.takeoff_stagger_s < 0.0:
            raise ValueError("takeoff_stagger_s must be >= 0")
        if not self.align_window_s > 0.0:
            raise ValueError(f"align_window_s must be > 0, got {self.align_window_s}")
        if not (self.max_altitude_disagreement_m > 0.0 and self.max_home_disagreement_m > 0.0):
            raise ValueError("max_altitude_disagreement_m and max_home_disagreement_m must be > 0")
        if self.spawn_nice is not None and not 0 <= self.spawn_nice <= 19:
            raise ValueError(f"spawn_nice must be 0..19, got {self.spawn_nice}")
        sysids = [v.sysid for v in self.vehicles]
        if len(set(sysids)) != len(sysids):
            raise ValueError(f"vehicles: duplicate sysid in {sysids}")
        leaders = [v.sysid for v in self.vehicles if v.role == "leader"]
        if len(leaders) != 1:
            raise ValueError(f"vehicles: exactly one leader needed, got {len(leaders)}")
        if len(self.vehicles) < 2:
            raise ValueError("vehicles: a formation needs a leader and at least one follower")
        for i, a in enumerate(self.vehicles):
            for b in self.vehicles[i + 1 :]:
                d = math.dist(a.home_ne_m, b.home_ne_m)
                if d < self.min_spawn_separation_m:
                    raise ValueError(
                        f"vehicles {a.sysid} and {b.sysid} start {d:.1f} m apart"
                        f" (< min_spawn_separation_m {self.min_spawn_separation_m})"
                    )

    @property
    def leader(self) -> VehicleConfig:
        return next(v for v in self.vehicles if v.role == "leader")

    @property
    def followers(self) -> tuple[VehicleConfig, ...]:
        return tuple(v for v in self.vehicles if v.role == "follower")

    def params_of(self, v: VehicleConfig) -> dict[str, float]:
        """Vehicle ``v``'s parameter overrides: ``[fleet.params]`` with its own ``params`` over them."""
        return {**self.params, **v.params}

    def takeoff_alt_of(self, v: VehicleConfig) -> float:
        return self.takeoff_alt_m if v.takeoff_alt_m is None else v.takeoff_alt_m

    def takeoff_delay_of(self, v: VehicleConfig) -> float:
        if v.takeoff_delay_s is not None:
            return v.takeoff_delay_s
        return self.vehicles.index(v) * self.takeoff_stagger_s

    def home_lat_lon(self, home_ne_m: tuple[float, float]) -> tuple[float, float]:
        """(lat deg, lon deg) of the point ``home_ne_m`` (north, east m) about the fleet origin, on
        the WGS-84 tangent plane at the origin's height (where gcs --spawn and the offline
        simulator put a vehicle's home; its altitude is the origin's)."""
        plane = LocalTangentPlane(self.origin_lat_deg, self.origin_lon_deg, self.origin_alt_m)
        lat, lon, _ = plane.to_geodetic(home_ne_m[0], home_ne_m[1], 0.0)
        return lat, lon


@dataclass(frozen=True)
class ShapeChange:
    """One ``[[formation.changes]]`` entry: at ``at_s`` the formation takes ``shape`` (the same
    table as ``[formation.shape]``, explicit offsets included), as if the operator had asked for it
    (``set_shape``), without one. ``at_s`` is the flight's own clock: seconds since the fly phase
    started (the leader's path clock; time held does not count), so a change comes at the same
    point of the path however long the form-up took."""

    at_s: float
    shape: ShapeConfig

    def __post_init__(self) -> None:
        if self.at_s < 0.0:
            raise ValueError(f"at_s must be >= 0, got {self.at_s}")


@dataclass(frozen=True)
class FormationConfig:
    """``[formation]`` (same keys as the gcs)."""

    shape: ShapeConfig = field(default_factory=ShapeConfig)
    law: SlidingModeParams = field(default_factory=SlidingModeParams)
    converge_threshold_m: float = 0.1  # metrics: |(ex, ey)| below this counts as converged
    settle_s: float = 5.0  # metrics: RMS/max from formation start + settle_s
    form_up_tolerance_m: float = 0.3  # fly starts once every follower is this close ...
    form_up_min_s: float = 0.0  # ... and at least this long after formation start ...
    form_up_timeout_s: float = 30.0  # ... or fails after this long
    # The law sees the vehicles late (telemetry) and acts late (setpoints): predict each vehicle's
    # pose to when its setpoint will act, by the link's measured latency (round trip), up to this.
    latency_compensation: bool = True
    latency_max_s: float = 0.5
    # With each velocity setpoint, the reference point (where the vehicle should be: the leader's
    # trajectory point, a follower's slot) and the laws' acceleration (formation.feedforward), for
    # autopilots whose own position loop takes them (PX4: SET_POSITION_TARGET_GLOBAL_INT; its
    # velocity-only offboard control is a plain PID, ~0.5 s behind a changing command). ArduPilot
    # flies the velocity alone either way. false: velocity only, to every autopilot.
    reference_setpoints: bool = True
    # A slow link (a follower's measured round trip at least slow_link_rtt_s) flies that follower
    # with the law's boundary layer widened to slow_link_boundary_phi: the fast gains that meet the
    # paper's 5 s convergence on a good link fall into a ~4 s, ±1–2 m limit cycle once delay
    # (≥ ~60 ms each way), noise and loss add up (the vehicle's jerk limit is the rate limit).
    # Measured offline (paper, homes, 5 cm / 5 cm/s noise, 20 % drops, 120 ms each way): Φxy = 1
    # RMS 1.1–1.3 m in 6 of 6 seeds, Φxy = 2 0.08–0.10 m. 0 turns the schedule off.
    slow_link_rtt_s: float = 0.1
    slow_link_boundary_phi: tuple[float, float, float] = (2.0, 2.0, 0.5)
    # Leader failover: when the leader is lost in the formation, the first of these still flying
    # leads and the formation re-forms around it (slots recomputed); empty: the fleet holds.
    successors: tuple[int, ...] = ()
    # A follower lost in the formation leaves its slot empty and the others fly on (else: hold).
    drop_lost_followers: bool = False
    # No two vehicles closer than this (3-D), ever: slots closer are refused, and in the formation
    # two vehicles getting this close (or about to) hold the fleet. 0 turns the guard off.
    min_separation_m: float = 1.5
    max_offset_m: float = 100.0  # a slot farther than this from the leader is refused
    # The collision-avoidance filter between the law and the wire (formation.safety): every
    # velocity setpoint is changed as little as needed to keep every pair of vehicles at least
    # safety_radius_m apart (3-D, the latency-predicted poses); the min_separation_m guard stays
    # behind it as the last line, so the radius must be larger. false: setpoints go out as made.
    safety_radius_m: float = 2.0
    safety_filter: bool = True
    # A schedule of shape changes in flight, in order of at_s (see ShapeChange).
    changes: tuple[ShapeChange, ...] = ()
    # Who flies to which slot, at form-up, at every shape change (schedule or operator), after a
    # failover and on a readmit: "optimal" gives the followers the slots that make the total
    # squared distance from where they are least (formation.assignment; paths then do not cross
    # when they need not); "fixed": follower k (in config order) takes slot k, always.
    assign_slots: Literal["optimal", "fixed"] = "optimal"
    # A leader the gcs does not command ([trajectory] kind = "external") that lands, is landing or
    # disarms: "land": the followers land too (the end of the flight, as its own mission ends);
    # "hold": as any vehicle that falls out of the formation: the next of successors leads, else the
    # fleet holds.
    leader_landed: Literal["land", "hold"] = "land"
    # An external leader's turn fed forward to the followers' slots (the paper's ω×δ swing): true
    # (the paper) suits a leader that turns steadily (a pilot's bends); false feeds forward its
    # velocity alone, as ArduCopter's FOLLOW does, for a leader whose nose swings round a corner
    # faster than the followers can fly the swing (an AUTO mission's 90° corners at 60°/s: the
    # outer slot 5.7 m out is carried metres outward; measured in configs/external_square.toml).
    external_turn_feedforward: bool = True

    def __post_init__(self) -> None:
        for i in range(1, len(self.changes)):
            a, b = self.changes[i - 1].at_s, self.changes[i].at_s
            if not b > a:
                raise ValueError(f"changes[{i}].at_s: {b:g} s is not after changes[{i - 1}].at_s ({a:g} s)")
        if not 0.0 <= self.min_separation_m <= 50.0:
            raise ValueError(f"min_separation_m must be in [0, 50], got {self.min_separation_m}")
        if not 0.0 < self.safety_radius_m <= 50.0:
            raise ValueError(f"safety_radius_m must be in (0, 50], got {self.safety_radius_m}")
        if self.min_separation_m > 0.0 and not self.safety_radius_m > self.min_separation_m:
            raise ValueError(f"safety_radius_m ({self.safety_radius_m:g}) must be > min_separation_m"
                             f" ({self.min_separation_m:g}): the guard is the filter's last line")
        if not 0.0 < self.max_offset_m <= 1000.0:
            raise ValueError(f"max_offset_m must be in (0, 1000], got {self.max_offset_m}")
        if not 0.0 <= self.latency_max_s <= 2.0:
            raise ValueError(f"latency_max_s must be in [0, 2], got {self.latency_max_s}")
        if not 0.0 <= self.slow_link_rtt_s <= 5.0:
            raise ValueError(f"slow_link_rtt_s must be in [0, 5], got {self.slow_link_rtt_s}")
        if not all(math.isfinite(x) and x > 0.0 for x in self.slow_link_boundary_phi):
            raise ValueError(f"slow_link_boundary_phi must be three numbers > 0, got {self.slow_link_boundary_phi}")
        if not self.converge_threshold_m > 0.0 or not self.form_up_tolerance_m > 0.0:
            raise ValueError("converge_threshold_m and form_up_tolerance_m must be > 0")
        if self.settle_s < 0.0 or self.form_up_min_s < 0.0 or not self.form_up_timeout_s > 0.0:
            raise ValueError("settle_s, form_up_min_s must be >= 0 and form_up_timeout_s > 0")


@dataclass(frozen=True)
class TimingConfig:
    """The two ``[gcs]`` keys the offline simulator uses (the gcs's loader owns the table)."""

    control_rate_hz: float = 20.0
    duration_s: float | None = None  # formation flight time; default: the trajectory's

    def __post_init__(self) -> None:
        if not 1.0 <= self.control_rate_hz <= 100.0:
            raise ValueError(f"control_rate_hz must be in [1, 100], got {self.control_rate_hz}")
        if self.duration_s is not None and not self.duration_s > 0.0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")


@dataclass(frozen=True)
class SimConfig:
    """``[sim]``: offline-simulator settings (ideal conditions by default).

    Noise and wind become the vehicles' SIM_* parameters (seeded per vehicle from `seed`);
    the delay and the drops act on the setpoints between the law and the vehicles.
    """

    seed: int = 0
    start: Literal["homes", "common"] = "homes"  # "common": everyone at the leader's home (the paper)
    pos_noise_m: float = 0.0  # σ of the GPS-like position error (SIM_POS_NOISE), m
    vel_noise_m_s: float = 0.0  # σ of the velocity error (SIM_VEL_NOISE), m/s
    att_noise_rad: float = 0.0  # σ of the attitude error (SIM_ATT_NOISE), rad
    wind_speed_m_s: float = 0.0  # SIM_WIND_SPD
    wind_from_deg: float = 0.0  # SIM_WIND_DIR
    wind_turb_m_s: float = 0.0  # SIM_WIND_TURB
    command_delay_s: float = 0.0  # every setpoint reaches its vehicle this much later (downlink)
    telemetry_delay_s: float = 0.0  # the ground station sees each vehicle this much late (uplink)
    drop_probability: float = 0.0  # each setpoint is lost with this probability (seeded)
    record_rate_hz: float = 20.0  # true-state recording rate (≥ 10 Hz)
    # [trajectory] kind = "external": the mission the leader flies by itself (AUTO), a QGroundControl
    # .plan or QGC WPL 110 .waypoints file (relative to the scenario file), started as its own ground
    # station would (formation.offline_leader).
    leader_mission: str | None = None

    def __post_init__(self) -> None:
        for name in ("pos_noise_m", "vel_noise_m_s", "att_noise_rad", "wind_speed_m_s", "wind_turb_m_s",
                     "command_delay_s", "telemetry_delay_s"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be >= 0")
        if not 0.0 <= self.drop_probability < 1.0:
            raise ValueError(f"drop_probability must be in [0, 1), got {self.drop_probability}")
        if not 10.0 <= self.record_rate_hz <= 400.0:
            raise ValueError(f"record_rate_hz must be in [10, 400], got {self.record_rate_hz}")
        if self.leader_mission is not None and not Path(self.leader_mission).is_file():
            raise ValueError(f"leader_mission: file {self.leader_mission}: not found")

    def sim_params(self) -> dict[str, float]:
        """The vehicles' SIM_* parameters for the noise and wind settings (non-zero ones)."""
        pairs = (("SIM_POS_NOISE", self.pos_noise_m), ("SIM_VEL_NOISE", self.vel_noise_m_s),
                 ("SIM_ATT_NOISE", self.att_noise_rad), ("SIM_WIND_SPD", self.wind_speed_m_s),
                 ("SIM_WIND_DIR", self.wind_from_deg), ("SIM_WIND_TURB", self.wind_turb_m_s))
        return {name: value for name, value in pairs if value}


def follower_offsets(fleet: FleetConfig, formation: FormationConfig) -> dict[int, Offset]:
    """Follower sysid → desired offset in the leader's body frame (follower k takes slot k).
    Raises ValueError if the shape has too few slots (explicit offsets may run short), or if a
    successor is not one of the followers."""
    fol = fleet.followers
    strangers = [s for s in formation.successors if s not in {v.sysid for v in fol}]
    if strangers or len(set(formation.successors)) != len(formation.successors):
        raise ValueError(f"formation.successors must be distinct follower sysids, got {list(formation.successors)}")
    slots = offsets_for(formation.shape, len(fol))
    problem = slot_problem(slots, formation.min_separation_m, formation.max_offset_m)
    if problem is not None:
        raise ValueError(f"formation.shape: {problem}")
    for i, change in enumerate(formation.changes):
        try:
            change_slots = offsets_for(change.shape, len(fol))
        except ValueError as exc:
            raise ValueError(f"formation.changes[{i}].shape: {exc}") from None
        problem = slot_problem(change_slots, formation.min_separation_m, formation.max_offset_m)
        if problem is not None:
            raise ValueError(f"formation.changes[{i}].shape: {problem}")
    return {v.sysid: o for v, o in zip(fol, slots, strict=True)}


def changes_problem(formation: FormationConfig, duration_s: float) -> str | None:
    """Why the schedule of shape changes cannot be flown in a flight of ``duration_s`` (None: it
    can): a change at or after the flight's end would never come."""
    for i, change in enumerate(formation.changes):
        if change.at_s >= duration_s:
            return (f"formation.changes[{i}].at_s: {change.at_s:g} s is not within the flight "
                    f"({duration_s:g} s, gcs.duration_s or the trajectory's)")
    return None


def slot_problem(offsets: Sequence[Offset], min_separation_m: float, max_offset_m: float) -> str | None:
    """Why these slots cannot be flown (None: they can): not finite, too far, or closer to each
    other or to the leader than ``min_separation_m``."""
    for k, o in enumerate(offsets, start=1):
        vals = (o.dx_m, o.dy_m, o.dalt_m)
        if not all(math.isfinite(v) for v in vals):
            return f"slot {k} is not finite: {vals}"
        if math.hypot(o.dx_m, o.dy_m) > max_offset_m:
            return f"slot {k} is {math.hypot(o.dx_m, o.dy_m):.1f} m from the leader (max_offset_m {max_offset_m:g})"
    sep = min_separation_m_of(list(offsets))
    if sep < min_separation_m:
        return f"two slots (or a slot and the leader) are {sep:.2f} m apart (min_separation_m {min_separation_m:g})"
    return None


def flight_duration_s(duration_s: float | None, trajectory: TrajectoryConfig) -> float:
    """Formation flight time from formation start: the configured one, else the S-curve's or the
    route's own length, else 60 s."""
    if duration_s is not None:
        return duration_s
    if trajectory.kind == "waypoints":
        return float(make_trajectory(trajectory).duration_s)
    return trajectory.duration_s if trajectory.kind == "s_curve" else 60.0


def placed_trajectory(trajectory: TrajectoryConfig, fleet: FleetConfig, formation: FormationConfig,
                      leader: LeaderParams) -> TrajectoryConfig:
    """`trajectory` ready to fly: a route (kind "waypoints") placed about the leader's home (where
    gcs --spawn and the offline simulator put it: the fleet origin + the leader's home_ne_m, at
    the origin's altitude) and checked against the fleet (formation.route.feasible: corners for
    the followers' slots and acceleration limit, altitudes, speeds). Other kinds: unchanged.
    ValueError (``trajectory: ...``) names the waypoint and the limit."""
    if trajectory.kind != "waypoints":
        return trajectory
    lat, lon = fleet.home_lat_lon(fleet.leader.home_ne_m)
    plane = LocalTangentPlane(lat, lon, fleet.origin_alt_m)
    try:
        route = build_from_spec(trajectory, plane)
    except ValueError as exc:
        raise ValueError(f"trajectory: {exc}") from None
    # The fleet's lowest acceleration limit: any follower may fly any slot.
    limits = lowest([fleet_limits(fleet.params_of(v), fleet.autopilot, formation.law.max_speed_m_s,
                                  leader.max_speed_m_s, trajectory.min_altitude_m,
                                  f"vehicle {v.sysid}'s params" if v.params else "[fleet.params]")
                     for v in fleet.vehicles])
    problem = route_problem(route, follower_offsets(fleet, formation), limits)
    if problem is not None:
        raise ValueError(f"trajectory: {problem}")
    placed = replace(trajectory)
    object.__setattr__(placed, "route", route)
    return placed


def route_warnings(trajectory: TrajectoryConfig, fleet: FleetConfig) -> list[str]:
    """What a route's mission file had that is not flown (one line each), and a planner's home far
    from the leader's."""
    spec = trajectory.spec
    if spec is None:
        return []
    out = list(spec.warnings)
    if spec.planned_home is not None and all(math.isfinite(v) for v in spec.planned_home):
        lat, lon = fleet.home_lat_lon(fleet.leader.home_ne_m)
        n, e, _ = LocalTangentPlane(lat, lon, fleet.origin_alt_m).to_ned(*spec.planned_home)
        if math.hypot(n, e) > PLANNED_HOME_TOLERANCE_M:
            out.append(f"{spec.source}: its planned home is {math.hypot(n, e):.0f} m from the leader's home "
                       f"(fleet.origin_* and the leader's home_ne_m); the route's positions are kept as planned")
    return out


PLANNED_HOME_TOLERANCE_M = 10.0


@dataclass(frozen=True)
class Scenario:
    """A whole scenario; ``gcs`` and ``link`` are the ground station's raw tables."""

    fleet: FleetConfig
    formation: FormationConfig = field(default_factory=FormationConfig)
    leader: LeaderParams = field(default_factory=LeaderParams)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    gcs: dict[str, Any] = field(default_factory=dict)
    link: dict[str, Any] = field(default_factory=dict)
    source: str = field(default="<scenario>", compare=False)

    def __post_init__(self) -> None:
        follower_offsets(self.fleet, self.formation)
        object.__setattr__(self, "trajectory", placed_trajectory(self.trajectory, self.fleet, self.formation,
                                                                 self.leader))

    @property
    def timing(self) -> TimingConfig:
        keys = ("control_rate_hz", "duration_s")
        sub = {k: self.gcs[k] for k in keys if k in self.gcs}
        return from_mapping(TimingConfig, sub, source=self.source, prefix="gcs")

    @property
    def offsets(self) -> dict[int, Offset]:
        return follower_offsets(self.fleet, self.formation)

    def flight_duration_s(self) -> float:
        """Formation flight time (from formation start), as the gcs computes it."""
        return flight_duration_s(self.timing.duration_s, self.trajectory)

    def home_ne_of(self, v: VehicleConfig) -> tuple[float, float]:
        """Where vehicle `v` starts in the common frame (all at the leader's home if "common")."""
        return self.fleet.leader.home_ne_m if self.sim.start == "common" else v.home_ne_m

    def with_sim(self, **changes: Any) -> Scenario:
        """A copy with [sim] settings changed (sweeps, tests, CLI overrides)."""
        return replace(self, sim=replace(self.sim, **changes))

    def with_law(self, **changes: Any) -> Scenario:
        """A copy with formation-law parameters changed."""
        return replace(self, formation=replace(self.formation, law=replace(self.formation.law, **changes)))


def scenario_from_mapping(data: Any, source: str) -> Scenario:
    """Build a `Scenario` from a parsed TOML table; errors are `ConfigError` naming file + key."""
    if isinstance(data, dict) and "source" in data:
        raise ConfigError(f"{source}: unknown key 'source'")
    sc = from_mapping(Scenario, resolve_route_file(data, source), source=source)
    sc = replace(sc, source=source)
    sc.timing  # noqa: B018 - validates gcs.control_rate_hz / gcs.duration_s now
    problem = changes_problem(sc.formation, sc.flight_duration_s())
    if problem is not None:
        raise ConfigError(f"{source}: {problem}")
    return sc


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario file (the gcs's format plus an optional [sim] table)."""
    return scenario_from_mapping(load_toml(path), str(path))
