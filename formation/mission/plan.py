"""``MissionPlan``: everything the mission needs from a scenario, flattened and frozen; and
``MissionSection``, the ``[gcs]`` keys of the mission itself (end action, phase timeouts), loaded
alike by the gcs (``gcs.config.GcsSection`` extends it) and the offline simulator."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

from formation.config import from_mapping
from formation.leader import LeaderParams
from formation.mission.datum import DatumPlan
from formation.route.feasible import fleet_limits
from formation.scenario import FleetConfig, FormationConfig, ShapeChange, follower_offsets
from formation.shapes import Offset, ShapeConfig
from formation.sliding_mode import SlidingModeParams
from formation.trajectory import TrajectoryConfig

POSITION_STALE_S = 1.0  # default MissionPlan.position_stale_s (sim s)
DEFAULT_ACCEL_M_S2 = 2.5  # ArduCopter's WPNAV_ACCEL default (250 cm/s²): its velocity loop's limit
TIMEOUT_NAMES = ("connect_timeout_s", "preflight_timeout_s", "takeoff_timeout_s", "land_timeout_s", "hold_timeout_s")


@dataclass(frozen=True)
class MissionSection:
    """How the mission ends and how long each phase may take (sim seconds): keys of ``[gcs]``."""

    end_action: Literal["land", "rtl"] = "land"
    connect_timeout_s: float = 30.0  # hear every vehicle
    # ... and every vehicle ready to arm, from the mission's start: a cold-started real ArduCopter
    # has its EKF position estimate ~42 s after boot (measured on ArduCopter 4.7 SITL), so 90 s.
    preflight_timeout_s: float = 90.0
    takeoff_timeout_s: float = 60.0  # arm, and take off
    land_timeout_s: float = 120.0
    hold_timeout_s: float = 60.0  # an automatic mission held this long with no command lands (end_action)
    # A ground station (re)started with vehicles already flying takes them over without arming,
    # taking off or moving them, then (automatic mission): "hold", "land" or "formation".
    reacquire: Literal["hold", "land", "formation"] = "hold"

    def __post_init__(self) -> None:
        for name in TIMEOUT_NAMES:
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")

    @classmethod
    def from_table(cls, table: Mapping[str, Any], *, source: str, prefix: str = "gcs") -> MissionSection:
        """The mission's keys of a whole ``[gcs]`` table (the station's own keys are left to the gcs),
        strictly: a bad value is a ConfigError, as when the gcs loads it."""
        names = {f.name for f in fields(cls)}
        return from_mapping(cls, {k: v for k, v in table.items() if k in names}, source=source, prefix=prefix)


_MISSION = MissionSection()


@dataclass(frozen=True)
class MissionPlan:
    leader: int
    followers: tuple[int, ...]
    offsets: Mapping[int, Offset]
    takeoff_alt_m: Mapping[int, float]
    takeoff_delay_s: Mapping[int, float]
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    law: SlidingModeParams = field(default_factory=SlidingModeParams)
    leader_params: LeaderParams = field(default_factory=LeaderParams)
    duration_s: float = 60.0  # formation flight time from formation start (a route: trajectory time)
    # MissionSection's, flat (what the mission reads); build() fills them from one.
    end_action: Literal["land", "rtl"] = _MISSION.end_action
    connect_timeout_s: float = _MISSION.connect_timeout_s
    preflight_timeout_s: float = _MISSION.preflight_timeout_s
    takeoff_timeout_s: float = _MISSION.takeoff_timeout_s
    land_timeout_s: float = _MISSION.land_timeout_s
    hold_timeout_s: float = _MISSION.hold_timeout_s
    form_up_tolerance_m: float = 0.3
    form_up_min_s: float = 0.0
    form_up_timeout_s: float = 30.0
    converge_threshold_m: float = 0.1
    settle_s: float = 5.0
    # form_up/fly: no position *received* for this long holds the fleet. A property of the radio
    # link: the ground station scales it with --speedup like the link timeout.
    position_stale_s: float = POSITION_STALE_S
    latency_compensation: bool = True  # predict poses to when the setpoints act (see control)
    latency_max_s: float = 0.5
    reference_setpoints: bool = True  # reference point + acceleration with each setpoint (see control)
    slow_link_rtt_s: float = 0.0  # a follower whose round trip is at least this flies with slow_law (0: never)
    slow_law: SlidingModeParams | None = None
    successors: tuple[int, ...] = ()  # who leads if the leader is lost in the formation, in order
    drop_lost_followers: bool = False  # a lost follower leaves its slot empty (else the fleet holds)
    shape: ShapeConfig = field(default_factory=ShapeConfig)  # to recompute the slots after a failover
    min_separation_m: float = 1.5  # no two vehicles closer (3-D); 0: no guard
    safety_radius_m: float = 2.0  # the safety filter keeps every pair this far apart (3-D), m
    safety_filter: bool = True  # false: the setpoints go out as the law made them
    # Each vehicle's horizontal acceleration limit (m/s²; the safety filter's braking): its
    # parameters' WPNAV_ACCEL / MPC_ACC_HOR, or the autopilot's default; a plan built without
    # them: DEFAULT_ACCEL_M_S2.
    accel_limit_m_s2: Mapping[int, float] = field(default_factory=dict)
    reacquire: Literal["hold", "land", "formation"] = _MISSION.reacquire
    max_offset_m: float = 100.0
    changes: tuple[ShapeChange, ...] = ()  # shape changes in flight, by the flight's clock (at_s)
    assign_slots: Literal["optimal", "fixed"] = "optimal"  # who takes which slot (FormationConfig)
    leader_landed: Literal["land", "hold"] = "land"  # an external leader down: the followers land or hold
    external_turn_feedforward: bool = True  # an external leader's turn fed forward to the slots (FormationConfig)
    datum: DatumPlan | None = None  # the fleet's frames aligned on the ground (None: not measured)

    @property
    def sysids(self) -> tuple[int, ...]:
        return (self.leader, *self.followers)

    @property
    def external_leader(self) -> bool:
        """The leader flies itself (``[trajectory] kind = "external"``): the mission sends it nothing."""
        return self.trajectory.kind == "external"

    def role(self, sysid: int) -> str:
        return "leader" if sysid == self.leader else "follower"

    @classmethod
    def build(
        cls,
        fleet: FleetConfig,
        formation: FormationConfig,
        *,
        leader: LeaderParams,
        trajectory: TrajectoryConfig,
        duration_s: float,
        mission: MissionSection = _MISSION,
        homes_ne_m: Mapping[int, tuple[float, float]] | None = None,
    ) -> MissionPlan:
        """The plan of a scenario (the gcs's config and the offline scenario share these tables).
        The preflight timeout is at least the connect timeout (both count from the start).
        ``homes_ne_m``: where the vehicles stand (default: their configured homes)."""
        m = mission
        homes = {v.sysid: v.home_ne_m for v in fleet.vehicles} if homes_ne_m is None else dict(homes_ne_m)
        return cls(
            leader=fleet.leader.sysid,
            followers=tuple(v.sysid for v in fleet.followers),
            offsets=follower_offsets(fleet, formation),
            takeoff_alt_m={v.sysid: fleet.takeoff_alt_of(v) for v in fleet.vehicles},
            takeoff_delay_s={v.sysid: fleet.takeoff_delay_of(v) for v in fleet.vehicles},
            trajectory=trajectory,
            law=formation.law,
            leader_params=leader,
            duration_s=duration_s,
            end_action=m.end_action,
            connect_timeout_s=m.connect_timeout_s,
            preflight_timeout_s=max(m.preflight_timeout_s, m.connect_timeout_s),
            takeoff_timeout_s=m.takeoff_timeout_s,
            land_timeout_s=m.land_timeout_s,
            hold_timeout_s=m.hold_timeout_s,
            reacquire=m.reacquire,
            form_up_tolerance_m=formation.form_up_tolerance_m,
            form_up_min_s=formation.form_up_min_s,
            form_up_timeout_s=formation.form_up_timeout_s,
            converge_threshold_m=formation.converge_threshold_m,
            settle_s=formation.settle_s,
            latency_compensation=formation.latency_compensation,
            latency_max_s=formation.latency_max_s,
            reference_setpoints=formation.reference_setpoints,
            slow_link_rtt_s=formation.slow_link_rtt_s,
            slow_law=replace(formation.law, boundary_phi=formation.slow_link_boundary_phi),
            successors=tuple(formation.successors),
            drop_lost_followers=formation.drop_lost_followers,
            shape=formation.shape,
            min_separation_m=formation.min_separation_m,
            safety_radius_m=formation.safety_radius_m,
            safety_filter=formation.safety_filter,
            accel_limit_m_s2={v.sysid: fleet_limits(fleet.params_of(v), fleet.autopilot, 0.0, 0.0, 0.0).accel_m_s2
                              for v in fleet.vehicles},
            max_offset_m=formation.max_offset_m,
            changes=tuple(formation.changes),
            assign_slots=formation.assign_slots,
            leader_landed=formation.leader_landed,
            external_turn_feedforward=formation.external_turn_feedforward,
            datum=DatumPlan(homes, fleet.align_frames, fleet.align_window_s, fleet.max_altitude_disagreement_m,
                            fleet.max_home_disagreement_m),
        )

