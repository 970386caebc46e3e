"""The ground station's scenario configuration: frozen dataclasses loaded from strict TOML.

Loaded with ``formation.config``'s strict loader, so unknown keys, missing keys and bad values
are ``ConfigError``s naming the file and the dotted key. Tables:

- ``[gcs]``: our identity (sysid 255), control rate (20 Hz), setpoint frame, end action,
  speedup, duration, log directory, ``signing_key_file`` (a file whose first line is the MAVLink 2
  signing passphrase) or ``signing_passphrase_env`` (the name of an environment variable holding it):
  the secret itself is never in the config;
- ``[link]``: the listener (``udpin:0.0.0.0:14550``) and extra endpoints (``udpout:``) /
  forwarding outputs;
- ``[bus]``: fleet-bus security, all from files (README "Securing the bus and the links"):
  ``users_file`` (zenoh user:password lines), ``credentials_file``, ``tls_ca_file``,
  ``tls_cert_file``, ``tls_key_file`` (relative paths are relative to the config file), and the
  identities (usernames or certificate CNs) that may command (``commanders``) or only watch
  (``observers``); the ``--bus-*`` flags override them;
- ``[fleet]``: the origin used to place ``--spawn`` homes, default takeoff altitude and
  stagger, ``[[fleet.vehicles]]`` (sysid, role, home offset and heading, takeoff alt) and
  ``[fleet.params]`` (parameters for spawned vehicles);
- ``[formation]``: shape, law, form-up and metric thresholds.
  ``[fleet]`` and ``[formation]`` are ``formation.scenario``'s dataclasses, shared with the
  offline simulator so both read the same files the same way;
- ``[leader]``: ``formation.leader.LeaderParams``;
- ``[trajectory]``: ``formation.trajectory.TrajectoryConfig`` (NED metres about the leader's
  home; the trajectory clock starts when the fly phase starts).

``load_config(None)`` loads the embedded default (``gcs/default.toml``, package data).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from formation.config import ConfigError, from_mapping, load_toml
from formation.leader import LeaderParams
from formation.mission.plan import MissionPlan, MissionSection
from formation.scenario import (
    FleetConfig,
    FormationConfig,
    VehicleConfig,
    changes_problem,
    flight_duration_s,
    follower_offsets,
    placed_trajectory,
)
from formation.shapes import Offset
from formation.trajectory import TrajectoryConfig, resolve_route_file

__all__ = [
    "BusSection",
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
class GcsSection(MissionSection):
    """``[gcs]``: the mission's own keys (MissionSection: end action, timeouts, reacquire) and the station's."""

    sysid: int = 255
    control_rate_hz: float = 20.0
    setpoint_frame: Literal["local_ned", "body_ned"] = "local_ned"
    speedup: float = 1.0
    duration_s: float | None = None  # formation flight time; default: the trajectory's
    log_dir: str = "logs"
    signing_passphrase_env: str | None = None  # env var with the signing passphrase (like --signing-key)
    signing_key_file: str | None = None  # file whose first line is the passphrase (relative: to the config)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid must be 1..255, got {self.sysid}")
        if not 1.0 <= self.control_rate_hz <= 100.0:
            raise ValueError(f"control_rate_hz must be in [1, 100], got {self.control_rate_hz}")
        if not self.speedup > 0.0:
            raise ValueError(f"speedup must be > 0, got {self.speedup}")
        if self.duration_s is not None and not self.duration_s > 0.0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")
        env = self.signing_passphrase_env
        if env is not None and (not env or "=" in env or "\0" in env):
            raise ValueError(f"signing_passphrase_env must name an environment variable, got {env!r}")
        if self.signing_key_file is not None and (not self.signing_key_file or "\0" in self.signing_key_file):
            raise ValueError(f"signing_key_file must be a file path, got {self.signing_key_file!r}")


@dataclass(frozen=True)
class LinkSection:
    listen: str = "udpin:0.0.0.0:14550"
    endpoints: tuple[str, ...] = ()  # more vehicle links: udpout:HOST:PORT, tcp:HOST:PORT, serial:DEV:BAUD
    out: tuple[str, ...] = ()  # forward all vehicle traffic to: udp:HOST:PORT (QGC, MAVProxy)
    # What an --out station sends, forwarded to the vehicles: "signed" (with signing on, only what
    # it signed with the key; unsigned packets are dropped, counted and reported once), "none"
    # (nothing: a watch-only output) or "any" (also unsigned, signed by us on the way: a station
    # trusted by its address alone).
    out_commands: Literal["signed", "none", "any"] = "signed"

    def __post_init__(self) -> None:
        parse_endpoint(self.listen, allowed=("udpin",))
        for e in self.endpoints:
            parse_endpoint(e, allowed=ENDPOINT_KINDS)
        for e in self.out:
            parse_endpoint(e, allowed=("udp", "udpout"))


@dataclass(frozen=True)
class BusSection:
    """Fleet-bus authentication and roles (paths to files; the secrets stay in those files)."""

    users_file: str | None = None
    credentials_file: str | None = None
    tls_ca_file: str | None = None
    tls_cert_file: str | None = None
    tls_key_file: str | None = None
    commanders: tuple[str, ...] = ()
    observers: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("users_file", "credentials_file", "tls_ca_file", "tls_cert_file", "tls_key_file"):
            v = getattr(self, name)
            if v is not None and (not v or "\0" in v):
                raise ValueError(f"{name} must be a file path, got {v!r}")
        for name in ("commanders", "observers"):
            for ident in getattr(self, name):
                if not ident or not ident.strip() or ":" in ident:
                    raise ValueError(f"{name}: {ident!r} is not a user name or certificate common name")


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


def spawn_home(fleet: FleetConfig, v: VehicleConfig) -> tuple[float, float, float, float]:
    """(lat deg, lon deg, alt m MSL, heading deg) of vehicle ``v`` for ``vehicle_sim --home``:
    its ``home_ne_m`` about the fleet origin on the WGS-84 tangent plane."""
    lat, lon = fleet.home_lat_lon(v.home_ne_m)
    return (lat, lon, fleet.origin_alt_m, v.home_hdg_deg)


@dataclass(frozen=True)
class GcsConfig:
    fleet: FleetConfig
    gcs: GcsSection = field(default_factory=GcsSection)
    link: LinkSection = field(default_factory=LinkSection)
    bus: BusSection = field(default_factory=BusSection)
    formation: FormationConfig = field(default_factory=FormationConfig)
    leader: LeaderParams = field(default_factory=LeaderParams)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    # [sim] belongs to the offline simulator (formation.scenario validates it); gcs ignores it.
    sim: dict[str, Any] = field(default_factory=dict)
    source: str = field(default="<config>", compare=False, init=False)

    def __post_init__(self) -> None:
        follower_offsets(self.fleet, self.formation)  # every follower needs a slot
        # A route placed about the leader's home and checked against the fleet (formation.scenario).
        object.__setattr__(self, "trajectory", placed_trajectory(self.trajectory, self.fleet, self.formation,
                                                                 self.leader))

    @property
    def offsets(self) -> dict[int, Offset]:
        """Follower sysid → desired offset in the leader's body frame."""
        return follower_offsets(self.fleet, self.formation)

    def flight_duration_s(self) -> float:
        """Formation flight time (from formation start) before landing."""
        return flight_duration_s(self.gcs.duration_s, self.trajectory)

    def mission_plan(self) -> MissionPlan:
        """What the mission needs from this configuration."""
        return MissionPlan.build(self.fleet, self.formation, leader=self.leader, trajectory=self.trajectory,
                                 duration_s=self.flight_duration_s(), mission=self.gcs)


def _from_mapping(data: object, source: str) -> GcsConfig:
    cfg = from_mapping(GcsConfig, resolve_route_file(data, source), source=source)
    problem = changes_problem(cfg.formation, cfg.flight_duration_s())
    if problem is not None:
        raise ConfigError(f"{source}: {problem}")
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
