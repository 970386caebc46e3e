"""The vehicle's stored mission, as ArduPilot's AP_Mission keeps it — pure, no IO.

Items are kept as MISSION_ITEM_INT carries them (:class:`MissionItem`: command, frame, params
1–4, x/y as degE7, z in m). As on ArduPilot, item 0 is home: an empty mission has one item,
the uploaded item 0 is not kept, and item 0 read back is where home is now (``item(0, home)``).
Fence and rally points are not simulated: their lists stay empty (see :mod:`.missionproto`).

``check(item)`` is the check an uploaded item passes before it is stored (AP_Mission's
mavlink_int_to_mission_cmd, restricted to the commands vehicle_sim flies): an unknown command
is MAV_MISSION_UNSUPPORTED, a navigation command in a frame other than the global ones
MAV_MISSION_UNSUPPORTED_FRAME, a latitude or longitude out of range MAV_MISSION_INVALID_PARAM5_X /
PARAM6_Y. ``version`` changes whenever the stored mission does (the AUTO mode re-reads it then).
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.messages import Message
from vehicle_sim.telemetry import Home

M = mavlink2

MAX_ITEMS = 700   # ArduPilot SITL's mission storage holds a few hundred items (incl. home)

# The commands the AUTO mode flies (vehicle_sim.flight_modes.auto).
NAV_COMMANDS = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME,
                          M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF})
DO_COMMANDS = frozenset({M.MAV_CMD_DO_CHANGE_SPEED})
# Frames of a navigation command's location: altitude above MSL or above home (float or int).
GLOBAL_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT})
RELATIVE_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
NAV_FRAMES = GLOBAL_FRAMES | RELATIVE_FRAMES


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item, as MISSION_ITEM_INT carries it (x, y: lat, lon in degE7; z: m)."""

    command: int
    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1

    @classmethod
    def from_message(cls, msg: Message) -> MissionItem:
        """From MISSION_ITEM_INT, or MISSION_ITEM (its float lat/lon turned into degE7)."""
        x, y = msg.x, msg.y
        if msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM:
            x, y = round(x * 1e7), round(y * 1e7)
        return cls(msg.command, msg.frame, msg.param1, msg.param2, msg.param3, msg.param4, int(x), int(y),
                   float(msg.z), msg.autocontinue)

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7


def home_item(home: Home) -> MissionItem:
    """Item 0: home, a NAV_WAYPOINT at home's position (altitude MSL)."""
    return MissionItem(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, x=round(home.lat_deg * 1e7),
                       y=round(home.lon_deg * 1e7), z=home.alt_msl_m)


ACCEPTED: int = M.MAV_MISSION_ACCEPTED
UNSUPPORTED: int = M.MAV_MISSION_UNSUPPORTED
UNSUPPORTED_FRAME: int = M.MAV_MISSION_UNSUPPORTED_FRAME
BAD_LAT: int = M.MAV_MISSION_INVALID_PARAM5_X
BAD_LON: int = M.MAV_MISSION_INVALID_PARAM6_Y


def check(item: MissionItem) -> int:
    """MAV_MISSION_ACCEPTED if the item may be stored, else the MAV_MISSION_RESULT refusing it."""
    if item.command in DO_COMMANDS:
        return ACCEPTED
    if item.command not in NAV_COMMANDS:
        return UNSUPPORTED
    if item.frame not in NAV_FRAMES:
        return UNSUPPORTED_FRAME
    if not -90e7 <= item.x <= 90e7:
        return BAD_LAT
    if not -180e7 <= item.y <= 180e7:
        return BAD_LON
    return ACCEPTED


class MissionStore:
    """The flight plan (mission type MISSION): ``commands`` are items 1.. (item 0 is home)."""

    def __init__(self) -> None:
        self.commands: tuple[MissionItem, ...] = ()
        self.version = 0

    def count(self) -> int:
        """Items including home (MISSION_COUNT.count): 1 for an empty mission."""
        return len(self.commands) + 1

    def item(self, seq: int, home: Home) -> MissionItem | None:
        """Item ``seq`` (0: home now), None beyond the end."""
        if seq == 0:
            return home_item(home)
        if 1 <= seq <= len(self.commands):
            return self.commands[seq - 1]
        return None

    def replace(self, items: list[MissionItem]) -> None:
        """A completed upload of items 0.. (item 0, home, is not kept)."""
        self.commands = tuple(items[1:])
        self.version += 1

    def clear(self) -> None:
        self.replace([])
