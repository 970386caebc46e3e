"""The offline simulator's leader that flies itself (``[trajectory] kind = "external"``).

Over MAVLink a leader the ground station does not command flies its own AUTO mission, started by
its own ground station, a pilot or a script. Offline, ``LeaderFlyer`` is that other ground
station: it loads the scenario's ``[sim] leader_mission`` (a QGroundControl ``.plan`` or a QGC
WPL 110 ``.waypoints`` file, ``formation.route.files``) into the in-process leader's mission store
as a completed upload would, and once the leader's position is good sets GUIDED, arms and sends
MAV_CMD_MISSION_START, as MAVProxy's ``wp load``, ``mode guided``, ``arm throttle``, ``mission
start`` do. From then on the leader is vehicle_sim's AUTO mode, untouched.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.route.files import MissionFile, read_mission_file
from vehicle_sim.mission_store import MissionItem, check, home_item
from vehicle_sim.modes import Mode
from vehicle_sim.vehicle import Vehicle

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
RETRY_S = 1.0  # a refused arm (pre-arm checks still failing) is tried again this much later


class OfflineLeaderError(ValueError):
    """The leader's mission file cannot be flown (names the file and the item)."""


def mission_items(f: MissionFile) -> list[MissionItem]:
    """The file's items as vehicle_sim stores them, after item 0 (home: the vehicle's own)."""
    out = []
    for it in f.items:
        p1, p2, p3, p4, lat, lon, alt = (0.0 if math.isnan(x) else x for x in it.params)
        item = MissionItem(it.command, it.frame, p1, p2, p3, p4, x=round(lat * 1e7), y=round(lon * 1e7), z=alt)
        if check(item) != mavlink2.MAV_MISSION_ACCEPTED:
            raise OfflineLeaderError(f"{it.where}: vehicle_sim's AUTO does not fly this item "
                                     f"(command {it.command}, frame {it.frame})")
        out.append(item)
    return out


class LeaderFlyer:
    """Loads ``path`` into ``vehicle``'s mission, then starts it (``tick``) when the leader can arm."""

    def __init__(self, vehicle: Vehicle, path: str) -> None:
        try:
            items = mission_items(read_mission_file(path))
        except OfflineLeaderError:
            raise
        except ValueError as exc:
            raise OfflineLeaderError(str(exc)) from None
        if not items:
            raise OfflineLeaderError(f"file {path}: the leader's mission has no items")
        vehicle.missions.store.replace([home_item(vehicle.home), *items])
        self.vehicle = vehicle
        self.started = False
        self._next_try_s = 0.0

    def tick(self, now_s: float) -> None:
        """GUIDED, ARM and MISSION_START once the leader's position is good (retried while refused)."""
        v = self.vehicle
        if self.started or now_s < self._next_try_s or not v.position_ok:
            return
        self._next_try_s = now_s + RETRY_S
        if v.set_mode(Mode.GUIDED) != ACCEPTED or v.arm() != ACCEPTED:
            return
        self.started = v.mission_start() == ACCEPTED
