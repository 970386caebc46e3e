"""What the offline simulator makes of a scenario before it flies: the vehicles' parameters, the
mission's plan and where each vehicle's home is (``formation.offline`` flies them)."""

from __future__ import annotations

from dataclasses import replace

from formation.config import ConfigError
from formation.mission import MissionPlan
from formation.mission.plan import MissionSection
from formation.scenario import Scenario, VehicleConfig
from vehicle_sim.params import ParamStore
from vehicle_sim.telemetry import Home

__all__ = ["home", "mission_plan", "vehicle_params"]


def vehicle_params(sc: Scenario, v: VehicleConfig | None = None) -> dict[str, float]:
    """Parameter overrides for simulated vehicle ``v`` (None: the fleet's): ``[fleet.params]``, its
    own ``params`` over them, plus the SIM_* noise/wind settings of ``[sim]``, checked against
    vehicle_sim's parameter table. Raises ConfigError naming the key and the scenario file."""
    fleet = dict(sc.fleet.params)
    own = {} if v is None else dict(v.params)
    sims = sc.sim.sim_params()
    for name in sims:
        if name in fleet or name in own:
            raise ConfigError(f"{sc.source}: {_param_key(sc, v, name)}: set it with the [sim] key instead")
    out = {**fleet, **own, **sims}
    store = ParamStore()
    for name, value in out.items():
        try:
            store.force(name, value)
        except KeyError:
            raise ConfigError(f"{sc.source}: {_param_key(sc, v, name)}: unknown vehicle parameter") from None
        except ValueError as exc:
            raise ConfigError(f"{sc.source}: {_param_key(sc, v, name)}: {exc}") from None
    return out


def _param_key(sc: Scenario, v: VehicleConfig | None, name: str) -> str:
    """The dotted key that set parameter ``name``: the vehicle's own table (naming the vehicle) if
    it is there, else ``[fleet.params]``."""
    if v is not None and name in v.params:
        return f"fleet.vehicles[{sc.fleet.vehicles.index(v)}].params.{name} (vehicle {v.sysid})"
    return f"fleet.params.{name}"


def mission_plan(sc: Scenario, duration_s: float | None = None) -> MissionPlan:
    """The gcs's plan for scenario `sc` (its [gcs] table's end action and timeouts if given)."""
    mission = MissionSection.from_table(sc.gcs, source=sc.source)
    if sc.sim.start == "common":  # the paper's start: everyone at one point (they overlap, offline only)
        sc = replace(sc, formation=replace(sc.formation, min_separation_m=0.0, safety_filter=False))
    return MissionPlan.build(
        sc.fleet, sc.formation, leader=sc.leader, trajectory=sc.trajectory,
        duration_s=sc.flight_duration_s() if duration_s is None else duration_s, mission=mission,
        homes_ne_m={v.sysid: sc.home_ne_of(v) for v in sc.fleet.vehicles},
    )


def home(sc: Scenario, ne: tuple[float, float], hdg_deg: float) -> Home:
    """A simulated vehicle's home: ``ne`` (north, east m) about the fleet origin, at its height."""
    lat, lon = sc.fleet.home_lat_lon(ne)
    return Home(lat, lon, sc.fleet.origin_alt_m, hdg_deg)
