"""Missions for the tests, written as a ground station writes them (MISSION_ITEM_INT fields).

``square(home, ...)``: the done-when square (home, DO_CHANGE_SPEED, the four corners, back to the
start, optionally LAND). ``upload(send, items, ...)`` runs the upload side of the mission
protocol over any ``send(msg) -> replies`` (the in-process Gcs; a pymavlink link in the e2e
tests brings its own loop).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim import geodesy
from vehicle_sim.telemetry import Home

M = mavlink2
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


class Item(NamedTuple):
    command: int
    frame: int = REL
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0          # lat degE7
    y: int = 0          # lon degE7
    z: float = 0.0      # m (above home in REL)


def at(home: Home, n_m: float, e_m: float, alt_m: float, command: int = M.MAV_CMD_NAV_WAYPOINT,
       hold_s: float = 0.0) -> Item:
    """A navigation item at (n, e) m about home, ``alt_m`` above home."""
    lat, lon, _ = geodesy.geodetic(home, n_m, e_m, 0.0)
    return Item(command, REL, hold_s, x=round(lat * 1e7), y=round(lon * 1e7), z=alt_m)


def square(home: Home, leg_m: float = 40.0, speed_m_s: float = 5.0, alt_m: float = 10.0,
           start_ne: tuple[float, float] = (0.0, 0.0), takeoff: bool = True, land: bool = False) -> list[Item]:
    """Items 0.. of a square flown clockwise from ``start_ne`` (north, east, south, west legs)."""
    n0, e0 = start_ne
    items = [Item(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, z=home.alt_msl_m,
                  x=round(home.lat_deg * 1e7), y=round(home.lon_deg * 1e7))]   # item 0: home
    if takeoff:
        items.append(Item(M.MAV_CMD_NAV_TAKEOFF, z=alt_m))
    items.append(Item(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION, 1.0, speed_m_s, -1.0))
    for dn, de in ((leg_m, 0.0), (leg_m, leg_m), (0.0, leg_m), (0.0, 0.0)):
        items.append(at(home, n0 + dn, e0 + de, alt_m))
    if land:
        items.append(Item(M.MAV_CMD_NAV_LAND))
    return items


def message(item: Item, seq: int, target: tuple[int, int] = (1, 1)) -> mavlink2.MAVLink_mission_item_int_message:
    return M.MAVLink_mission_item_int_message(target[0], target[1], seq, item.frame, item.command, 0, 1,
                                              item.param1, item.param2, item.param3, item.param4, item.x, item.y,
                                              item.z, M.MAV_MISSION_TYPE_MISSION)


def upload(send: Callable[[object], list], items: list[Item], target: tuple[int, int] = (1, 1)) -> int:
    """Upload ``items`` answering each MISSION_REQUEST(_INT); returns the final MISSION_ACK's type."""
    replies = send(M.MAVLink_mission_count_message(target[0], target[1], len(items), M.MAV_MISSION_TYPE_MISSION))
    for _ in range(len(items) + 1):
        acks = [r for r in replies if r.get_type() == "MISSION_ACK"]
        if acks:
            return int(acks[0].type)
        (req,) = [r for r in replies if r.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
        replies = send(message(items[req.seq], req.seq, target))
    raise AssertionError("upload did not end")
