"""PX4's navigation states, their HEARTBEAT custom modes and what each needs. Pure tables.

Numbers and names are PX4's (``msg/VehicleStatus.msg`` NAVIGATION_STATE_*, ``src/lib/modes/ui.hpp``
``nav_state_names``); the custom-mode encoding (main mode in byte 2, sub mode in byte 3 of
HEARTBEAT.custom_mode) is :mod:`mavwire.px4mode`, shared with the gcs. Requirements follow
``commander/ModeUtil/mode_requirements.cpp`` for a multicopter, reduced to what this simulator
has: a position estimate, a home, an offboard signal, manual control (never: no RC here), a
mission (never: missions are not simulated); base_mode flags follow ``mavlink/streams/HEARTBEAT.hpp``
with ``ModeUtil/control_mode.cpp``.
"""

from __future__ import annotations

from enum import IntEnum

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire import px4mode
from vehicle_sim.modes import Mode

M = mavlink2


class Main(IntEnum):
    """PX4_CUSTOM_MAIN_MODE_*."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    TERMINATION = 10
    ALTITUDE_CRUISE = 11


class AutoSub(IntEnum):
    """PX4_CUSTOM_SUB_MODE_AUTO_*."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    FOLLOW_TARGET = 8
    PRECLAND = 9


POSCTL_SLOW = 2   # PX4_CUSTOM_SUB_MODE_POSCTL_SLOW


class Nav(IntEnum):
    """vehicle_status NAVIGATION_STATE_* (what HEARTBEAT reports, through ``custom_mode``)."""

    MANUAL = 0
    ALTCTL = 1
    POSCTL = 2
    AUTO_MISSION = 3
    AUTO_LOITER = 4
    AUTO_RTL = 5
    POSITION_SLOW = 6
    ALTITUDE_CRUISE = 8
    ACRO = 10
    DESCEND = 12
    TERMINATION = 13
    OFFBOARD = 14
    STAB = 15
    AUTO_TAKEOFF = 17
    AUTO_LAND = 18
    AUTO_PRECLAND = 20


# nav_state_names (the "Switching to %s is currently not available" wording).
NAMES: dict[Nav, str] = {
    Nav.MANUAL: "Manual", Nav.ALTCTL: "Altitude", Nav.POSCTL: "Position", Nav.AUTO_MISSION: "Mission",
    Nav.AUTO_LOITER: "Hold", Nav.AUTO_RTL: "Return", Nav.POSITION_SLOW: "Position Slow",
    Nav.ALTITUDE_CRUISE: "Altitude Cruise", Nav.ACRO: "Acro", Nav.DESCEND: "Descend",
    Nav.TERMINATION: "Termination", Nav.OFFBOARD: "Offboard", Nav.STAB: "Stabilized", Nav.AUTO_TAKEOFF: "Takeoff",
    Nav.AUTO_LAND: "Land", Nav.AUTO_PRECLAND: "Precision Landing",
}

_CUSTOM: dict[Nav, tuple[int, int]] = {
    Nav.MANUAL: (Main.MANUAL, 0), Nav.ALTCTL: (Main.ALTCTL, 0), Nav.ALTITUDE_CRUISE: (Main.ALTITUDE_CRUISE, 0),
    Nav.POSCTL: (Main.POSCTL, 0), Nav.POSITION_SLOW: (Main.POSCTL, POSCTL_SLOW),
    Nav.AUTO_MISSION: (Main.AUTO, AutoSub.MISSION), Nav.AUTO_LOITER: (Main.AUTO, AutoSub.LOITER),
    Nav.AUTO_RTL: (Main.AUTO, AutoSub.RTL), Nav.ACRO: (Main.ACRO, 0), Nav.DESCEND: (Main.AUTO, AutoSub.LAND),
    Nav.TERMINATION: (Main.TERMINATION, 0), Nav.OFFBOARD: (Main.OFFBOARD, 0), Nav.STAB: (Main.STABILIZED, 0),
    Nav.AUTO_TAKEOFF: (Main.AUTO, AutoSub.TAKEOFF), Nav.AUTO_LAND: (Main.AUTO, AutoSub.LAND),
    Nav.AUTO_PRECLAND: (Main.AUTO, AutoSub.PRECLAND),
}

# DO_SET_MODE (param2 main, param3 sub) → the requested nav state (Commander::handle_command).
_AUTO_SUBS: dict[int, Nav] = {
    AutoSub.LOITER: Nav.AUTO_LOITER, AutoSub.MISSION: Nav.AUTO_MISSION, AutoSub.RTL: Nav.AUTO_RTL,
    AutoSub.TAKEOFF: Nav.AUTO_TAKEOFF, AutoSub.LAND: Nav.AUTO_LAND, AutoSub.PRECLAND: Nav.AUTO_PRECLAND,
}
_MAINS: dict[int, Nav] = {
    Main.MANUAL: Nav.MANUAL, Main.ALTCTL: Nav.ALTCTL, Main.ALTITUDE_CRUISE: Nav.ALTITUDE_CRUISE,
    Main.ACRO: Nav.ACRO, Main.STABILIZED: Nav.STAB, Main.OFFBOARD: Nav.OFFBOARD,
}


class UnsupportedMode(ValueError):
    """A main or sub mode PX4 does not know: its STATUSTEXT is the message."""


def custom_mode(nav: Nav) -> int:
    main, sub = _CUSTOM[nav]
    return px4mode.custom_mode(main, sub)


def requested_nav(main: int, sub: int) -> Nav:
    """The nav state DO_SET_MODE asks for (custom mode flag set); UnsupportedMode with PX4's text."""
    if main == Main.POSCTL:
        return Nav.POSITION_SLOW if sub == POSCTL_SLOW else Nav.POSCTL
    if main == Main.AUTO:
        if sub == 0:
            return Nav.AUTO_MISSION
        nav = _AUTO_SUBS.get(sub)
        if nav is None:
            raise UnsupportedMode("Unsupported auto mode")
        return nav
    nav = _MAINS.get(main)
    if nav is None:
        raise UnsupportedMode("Unsupported main mode")
    return nav


MANUAL_CONTROL = frozenset({Nav.MANUAL, Nav.ALTCTL, Nav.ALTITUDE_CRUISE, Nav.POSCTL, Nav.POSITION_SLOW, Nav.ACRO,
                            Nav.STAB})
NEEDS_POSITION = frozenset({Nav.POSCTL, Nav.POSITION_SLOW, Nav.AUTO_MISSION, Nav.AUTO_LOITER, Nav.AUTO_RTL,
                            Nav.AUTO_TAKEOFF, Nav.AUTO_LAND, Nav.AUTO_PRECLAND})
NEEDS_HOME = frozenset({Nav.AUTO_RTL})
NEEDS_MISSION = frozenset({Nav.AUTO_MISSION})
NEEDS_OFFBOARD = frozenset({Nav.OFFBOARD})
PREVENTS_ARMING = frozenset({Nav.AUTO_RTL, Nav.DESCEND, Nav.TERMINATION, Nav.AUTO_LAND, Nav.AUTO_PRECLAND})


def requirements_met(nav: Nav, have_position: bool, offboard_signal: bool) -> bool:
    """Whether ``nav`` can run now (mode_requirements.cpp, reduced): never a stick mode (no RC)
    or a mission (none simulated); a position estimate where needed (and a home, which comes with
    it here); OFFBOARD only with setpoints arriving (``offboard_signal``)."""
    if nav in MANUAL_CONTROL or nav in NEEDS_MISSION:
        return False
    if (nav in NEEDS_POSITION or nav in NEEDS_HOME) and not have_position:
        return False
    return not (nav in NEEDS_OFFBOARD and not offboard_signal)


_AUTO = frozenset({Nav.AUTO_MISSION, Nav.AUTO_LOITER, Nav.AUTO_RTL, Nav.AUTO_TAKEOFF, Nav.AUTO_LAND,
                   Nav.AUTO_PRECLAND, Nav.DESCEND})
_ATTITUDE = frozenset(Nav) - {Nav.ACRO, Nav.TERMINATION, Nav.MANUAL}


def base_mode(nav: Nav, armed: bool) -> int:
    """HEARTBEAT.base_mode: CUSTOM_MODE_ENABLED, SAFETY_ARMED, and the control-mode flags."""
    bm: int = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if nav in MANUAL_CONTROL:
        bm |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if nav in _ATTITUDE or nav is Nav.MANUAL:   # MANUAL: stabilization_required for a multicopter
        bm |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if nav in _AUTO:
        bm |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
    return bm


# Which of the airframe's flight-mode units (vehicle_sim.flight_modes, ArduCopter-numbered) flies
# each nav state. With no pilot the stick modes hold position (sticks centred) or idle.
FLIGHT_MODE: dict[Nav, Mode] = {
    Nav.MANUAL: Mode.STABILIZE, Nav.STAB: Mode.STABILIZE, Nav.ACRO: Mode.STABILIZE, Nav.TERMINATION: Mode.STABILIZE,
    Nav.ALTCTL: Mode.LOITER, Nav.ALTITUDE_CRUISE: Mode.LOITER, Nav.POSCTL: Mode.LOITER,
    Nav.POSITION_SLOW: Mode.LOITER, Nav.AUTO_MISSION: Mode.LOITER, Nav.AUTO_LOITER: Mode.LOITER,
    Nav.OFFBOARD: Mode.GUIDED, Nav.AUTO_TAKEOFF: Mode.GUIDED, Nav.AUTO_LAND: Mode.LAND, Nav.DESCEND: Mode.LAND,
    Nav.AUTO_PRECLAND: Mode.LAND, Nav.AUTO_RTL: Mode.RTL,
}
