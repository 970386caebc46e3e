"""The ground station's scenario configuration: frozen dataclasses loaded from strict TOML.

Loaded with ``formation.config``'s strict loader, so unknown keys, missing keys and bad values
are ``ConfigError``s naming the file and the dotted key. Tables:

- ``[gcs]``: our identity (sysid 255), control rate (20 Hz), setpoint frame, end action,
  speedup, duration, log directory;
- ``[link]``: the listener (``udpin:0.0.0.0:14550``) and extra endpoints (``udpout:``) /
  forwarding outputs;
- ``[fleet]``: the origin used to place ``--spawn`` homes, default takeoff altitude and
  stagger, and ``[[fleet.vehicles]]`` (sysid, role, home offset and heading, takeoff alt);
- ``[formation]``: shape (``formation.shapes.ShapeConfig``), law
  (``formation.sliding_mode.SlidingModeParams``), form-up and metric thresholds;
- ``[leader]``: ``formation.leader.LeaderParams``;
- ``[trajectory]``: ``formation.trajectory.TrajectoryConfig`` (NED metres about the leader's
  home; the trajectory clock starts when the fly phase starts).

``load_config(None)`` loads the embedded default (``gcs/default.toml``, package data).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from formation.config import ConfigError, from_mapping, load_toml
from formation.leader import LeaderParams
from formation.shapes import Offset, ShapeConfig, offsets_for
from formation.sliding_mode import SlidingModeParams
from formation.trajectory import TrajectoryConfig
from gcs.frames import LocalTangentPlane

__all__ = [
    "ConfigError",
    "FleetConfig",
    "FormationConfig",
    "GcsConfig",
    "GcsSection",
    "LinkSection",
    "VehicleConfig",
    "default_config_text",
    "load_config",
]

DEFAULT_CONFIG_RESOURCE = "default.toml"


@dataclass(frozen=True)
class GcsSection:
    sysid: int = 255
    control_rate_hz: float = 20.0
    setpoint_frame: Literal["local_ned", "body_ned"] = "local_ned"
    end_action: Literal["land", "rtl"] = "land"
    speedup: float = 1.0
    duration_s: float | None = None  # formation flight time; default: the trajectory's
    log_dir: str = "logs"
    connect_timeout_s: float = 30.0  # sim seconds to hear every vehicle and pass preflight
    takeoff_timeout_s: float = 60.0
    land_timeout_s: float = 120.0

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid must be 1..255, got {self.sysid}")
        if not 1.0 <= self.control_rate_hz <= 100.0:
            raise ValueError(f"control_rate_hz must be in [1, 100], got {self.control_rate_hz}")
        if not self.speedup > 0.0:
            raise ValueError(f"speedup must be > 0, got {self.speedup}")
        if self.duration_s is not None and not self.duration_s > 0.0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")
        for name in ("connect_timeout_s", "takeoff_timeout_s", "land_timeout_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")


@dataclass(frozen=True)
class LinkSection:
    listen: str = "udpin:0.0.0.0:14550"
    endpoints: tuple[str, ...] = ()  # more vehicle links: udpout:HOST:PORT, tcp:HOST:PORT, serial:DEV:BAUD
    out: tuple[str, ...] = ()  # forward all vehicle traffic to: udp:HOST:PORT (QGC, MAVProxy)

    def __post_init__(self) -> None:
        parse_endpoint(self.listen, allowed=("udpin",))
        for e in self.endpoints:
            parse_endpoint(e, allowed=ENDPOINT_KINDS)
        for e in self.out:
            parse_endpoint(e, allowed=("udp", "udpout"))


ENDPOINT_KINDS = ("udpout", "udp", "tcp", "serial")
"""Vehicle links besides the listener: ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``serial:DEVICE:BAUD``."""


def parse_endpoint(text: str, allowed: tuple[str, ...]) -> tuple[str, str, int]:
    """``scheme:HOST:PORT`` → (scheme, host, port); ValueError names the problem."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in allowed:
        raise ValueError(f"endpoint {text!r}: expected {' or '.join(a + ':HOST:PORT' for a in allowed)}")
    try:
        port = int(parts[2])
    except ValueError:
        raise ValueError(f"endpoint {text!r}: port is not a number") from None
    if not 0 <= port <= 65535 and parts[0] != "serial":  # serial: the number is a baud rate
        raise ValueError(f"endpoint {text!r}: port out of range")
    return parts[0], parts[1], port


@dataclass(frozen=True)
class VehicleConfig:
    sysid: int
    role: Literal["leader", "follower"]
    home_ne_m: tuple[float, float] = (0.0, 0.0)  # spawn position from the fleet origin, metres
    home_hdg_deg: float = 0.0
    takeoff_alt_m: float | None = None  # default: fleet.takeoff_alt_m
    takeoff_delay_s: float | None = None  # default: index × fleet.takeoff_stagger_s

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 250:
            raise ValueError(f"sysid must be 1..250, got {self.sysid}")
        if self.takeoff_alt_m is not None and not self.takeoff_alt_m > 0.0:
            raise ValueError(f"takeoff_alt_m must be > 0, got {self.takeoff_alt_m}")
        if self.takeoff_delay_s is not None and self.takeoff_delay_s < 0.0:
            raise ValueError("takeoff_delay_s must be >= 0")


@dataclass(frozen=True)
class FleetConfig:
    vehicles: tuple[VehicleConfig, ...]
    origin_lat_deg: float = -35.363262  # ArduPilot SITL's CMAC
    origin_lon_deg: float = 149.165237
    origin_alt_m: float = 584.0
    takeoff_alt_m: float = 5.0
    takeoff_stagger_s: float = 0.0
    min_spawn_separation_m: float = 2.0

    def __post_init__(self) -> None:
        if not -90.0 <= self.origin_lat_deg <= 90.0 or not -180.0 <= self.origin_lon_deg <= 180.0:
            raise ValueError("origin_lat_deg/origin_lon_deg out of range")
        if not self.takeoff_alt_m > 0.0:
            raise ValueError("takeoff_alt_m must be > 0")
        if self.takeoff_stagger_s < 0.0:
            raise ValueError("takeoff_stagger_s must be >= 0")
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
        """In config order: follower k takes shape slot k."""
        return tuple(v for v in self.vehicles if v.role == "follower")

    def takeoff_alt_of(self, v: VehicleConfig) -> float:
        return self.takeoff_alt_m if v.takeoff_alt_m is None else v.takeoff_alt_m

    def takeoff_delay_of(self, v: VehicleConfig) -> float:
        if v.takeoff_delay_s is not None:
            return v.takeoff_delay_s
        return self.vehicles.index(v) * self.takeoff_stagger_s

    def home_of(self, v: VehicleConfig) -> tuple[float, float, float, float]:
        """(lat deg, lon deg, alt m MSL, heading deg) for ``vehicle_sim --home``."""
        plane = LocalTangentPlane(self.origin_lat_deg, self.origin_lon_deg, self.origin_alt_m)
        lat, lon, _ = plane.to_geodetic(v.home_ne_m[0], v.home_ne_m[1], 0.0)
        return (lat, lon, self.origin_alt_m, v.home_hdg_deg)


@dataclass(frozen=True)
class FormationConfig:
    shape: ShapeConfig = field(default_factory=ShapeConfig)
    law: SlidingModeParams = field(default_factory=SlidingModeParams)
    converge_threshold_m: float = 0.1  # metrics: |(ex, ey)| below this counts as converged
    settle_s: float = 5.0  # metrics: RMS/max from formation start + settle_s
    form_up_tolerance_m: float = 0.3  # fly starts once every follower is this close ...
    form_up_min_s: float = 0.0  # ... and at least this long after formation start ...
    form_up_timeout_s: float = 30.0  # ... or fails after this long

    def __post_init__(self) -> None:
        if not self.converge_threshold_m > 0.0 or not self.form_up_tolerance_m > 0.0:
            raise ValueError("converge_threshold_m and form_up_tolerance_m must be > 0")
        if self.settle_s < 0.0 or self.form_up_min_s < 0.0 or not self.form_up_timeout_s > 0.0:
            raise ValueError("settle_s, form_up_min_s must be >= 0 and form_up_timeout_s > 0")


@dataclass(frozen=True)
class GcsConfig:
    fleet: FleetConfig
    gcs: GcsSection = field(default_factory=GcsSection)
    link: LinkSection = field(default_factory=LinkSection)
    formation: FormationConfig = field(default_factory=FormationConfig)
    leader: LeaderParams = field(default_factory=LeaderParams)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    # [sim] belongs to the offline simulator (formation.scenario validates it); gcs ignores it.
    sim: dict[str, Any] = field(default_factory=dict)
    source: str = field(default="<config>", compare=False, init=False)

    def __post_init__(self) -> None:
        # Every follower needs a slot (explicit offsets may run short).
        offsets_for(self.formation.shape, len(self.fleet.followers))

    @property
    def offsets(self) -> dict[int, Offset]:
        """Follower sysid → desired offset in the leader's body frame."""
        followers = self.fleet.followers
        return {v.sysid: o for v, o in zip(followers, offsets_for(self.formation.shape, len(followers)), strict=True)}

    def flight_duration_s(self) -> float:
        """Formation flight time (from formation start) before landing."""
        if self.gcs.duration_s is not None:
            return self.gcs.duration_s
        if self.trajectory.kind == "s_curve":
            return self.trajectory.duration_s
        return 60.0


def _from_mapping(data: object, source: str) -> GcsConfig:
    cfg = from_mapping(GcsConfig, data, source=source)
    return _with_source(cfg, source)


def _with_source(cfg: GcsConfig, source: str) -> GcsConfig:
    object.__setattr__(cfg, "source", source)
    return cfg


def default_config_text() -> str:
    return resources.files("gcs").joinpath(DEFAULT_CONFIG_RESOURCE).read_text(encoding="utf-8")


def load_config(path: str | Path | None = None) -> GcsConfig:
    """Load ``path`` (or the embedded default); errors are ``ConfigError`` naming file and key."""
    if path is None:
        import tomllib

        return _from_mapping(tomllib.loads(default_config_text()), f"<embedded gcs/{DEFAULT_CONFIG_RESOURCE}>")
    return _from_mapping(load_toml(path), str(path))
