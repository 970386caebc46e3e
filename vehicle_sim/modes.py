"""ArduCopter flight-mode numbers and their static properties (HEARTBEAT.custom_mode)."""

from __future__ import annotations

from enum import IntEnum


class Mode(IntEnum):
    """ArduCopter ``mode.h`` numbers; only the implemented modes are listed."""

    STABILIZE = 0
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17
    FOLLOW = 23


# Modes whose NE position controller is active (HEARTBEAT base_mode GUIDED_ENABLED bit).
POSITION_MODES = frozenset({Mode.GUIDED, Mode.LOITER, Mode.RTL, Mode.LAND, Mode.BRAKE, Mode.FOLLOW, Mode.AUTO})
# Modes that need a position estimate (GPS) to be entered or armed in.
REQUIRES_GPS = frozenset({Mode.GUIDED, Mode.LOITER, Mode.RTL, Mode.BRAKE, Mode.FOLLOW, Mode.AUTO})
# Modes ArduCopter lets you arm in (not FOLLOW: ModeFollow::allows_arming is false; not AUTO
# with AUTO_OPTIONS 0).
ARMABLE = frozenset({Mode.STABILIZE, Mode.GUIDED, Mode.LOITER, Mode.BRAKE})
# Modes with a user takeoff (NAV_TAKEOFF with param3 = 0, as MAVProxy and MAVSDK send).
HAS_USER_TAKEOFF = frozenset({Mode.GUIDED, Mode.LOITER})
