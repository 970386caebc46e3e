"""AUTO: fly the stored mission (ModeAuto + AP_Mission, reduced to the commands below). Pure.

The mission is first turned into local commands (:func:`plan`: NED about home, one
:class:`Cmd` per stored item; a location of lat = lon = 0 is "here", altitude 0 is "this
altitude", as ArduCopter's loc_from_cmd). :class:`AutoState` is where the mission is;
:func:`request` flies the current navigation command and returns the events it caused
(:class:`Event`: a command started, a command reached), from which the vehicle makes
MISSION_CURRENT, MISSION_ITEM_REACHED and ArduCopter's STATUSTEXTs ("Mission: 2 WP",
"Reached command #2").

Commands (seq = mission item number; item 0 is home):
- NAV_TAKEOFF: climb to its altitude above where it started (the vehicle lifts off only when
  armed and auto-armed, :mod:`vehicle_sim.mission_runner`); reached at that altitude.
- NAV_WAYPOINT: fly the leg from where the previous one ended (vehicle_sim.flight_modes.wpnav);
  param1 hold time (s). Flown through without stopping when the hold is 0 and the next
  navigation command is a waypoint or a loiter (a corner); otherwise stopped at and reached
  within WPNAV_RADIUS, at rest.
- NAV_LOITER_TIME: fly there, stay param1 s. NAV_LOITER_UNLIM: fly there, stay.
- NAV_LAND: fly there (if given), descend as LAND; reached on touchdown.
- NAV_RETURN_TO_LAUNCH: RTL's phases (climb, return, loiter, land); reached on touchdown.
- DO_CHANGE_SPEED (param1 0/1: horizontal, param2 m/s > 0): the speed from then on. As in
  AP_Mission, the DO commands after a navigation command run when it starts.
After the last command the mission is complete: the vehicle holds where it is (still in AUTO),
or, on the ground, disarms (mission_runner).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import Enum
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim import geodesy
from vehicle_sim.autopilot import Request
from vehicle_sim.flight_modes import land, rtl, wpnav
from vehicle_sim.flight_modes.common import Inputs, hold
from vehicle_sim.flight_modes.rtl import RtlState
from vehicle_sim.mission_store import GLOBAL_FRAMES, MissionItem
from vehicle_sim.telemetry import Home

M = mavlink2

TAKEOFF_DONE_M = 0.1          # the takeoff is reached with the reference this close to its altitude
ARRIVED_SPEED_M_S = 0.2       # a stop waypoint is reached within WPNAV_RADIUS at this speed or less
MAX_HANDOVERS = 4             # commands that may be reached in one control step


class Kind(Enum):
    TAKEOFF = "Takeoff"       # ArduPilot's Mission_Command::type() names (its STATUSTEXTs)
    WAYPOINT = "WP"
    LOITER_TIME = "LoitTime"
    LOITER_UNLIM = "LoitUnlim"
    LAND = "Land"
    RTL = "RTL"
    CHANGE_SPEED = "ChangeSpeed"


KINDS = {M.MAV_CMD_NAV_TAKEOFF: Kind.TAKEOFF, M.MAV_CMD_NAV_WAYPOINT: Kind.WAYPOINT,
         M.MAV_CMD_NAV_LOITER_TIME: Kind.LOITER_TIME, M.MAV_CMD_NAV_LOITER_UNLIM: Kind.LOITER_UNLIM,
         M.MAV_CMD_NAV_LAND: Kind.LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH: Kind.RTL,
         M.MAV_CMD_DO_CHANGE_SPEED: Kind.CHANGE_SPEED}
# Navigation commands a waypoint blends into (the waypoint is a corner, not a stop).
PASS_THROUGH_NEXT = frozenset({Kind.WAYPOINT, Kind.LOITER_TIME, Kind.LOITER_UNLIM})


class Cmd(NamedTuple):
    """One mission command in the local frame. ``ne`` None: where the vehicle is when it starts;
    ``d`` None: its altitude then. ``value``: hold/loiter time (s), or the new speed (m/s, ≤ 0:
    unchanged)."""

    seq: int
    kind: Kind
    ne: tuple[float, float] | None = None
    d: float | None = None
    value: float = 0.0

    @property
    def is_nav(self) -> bool:
        return self.kind is not Kind.CHANGE_SPEED


def plan(commands: Sequence[MissionItem], home: Home) -> tuple[Cmd, ...]:
    """The stored items 1.. as local commands (see module docstring)."""
    out = []
    for seq, item in enumerate(commands, start=1):
        kind = KINDS[item.command]
        if kind is Kind.CHANGE_SPEED:
            speed = item.param2 if item.param1 in (0.0, 1.0) else 0.0
            out.append(Cmd(seq, kind, value=speed))
            continue
        ne: tuple[float, float] | None = None
        d: float | None = None
        if item.z != 0.0:
            d = -item.z if item.frame not in GLOBAL_FRAMES else home.alt_msl_m - item.z
        if (item.x != 0 or item.y != 0) and kind is not Kind.TAKEOFF:
            n, e, _ = geodesy.local_ned(home, item.lat_deg, item.lon_deg, home.alt_msl_m)
            ne = (n, e)
        out.append(Cmd(seq, kind, ne, d, item.param1))
    return tuple(out)


class EventKind(Enum):
    STARTED = "started"       # the command became current (MISSION_CURRENT, "Mission: N <type>")
    REACHED = "reached"       # a navigation command completed (MISSION_ITEM_REACHED, "Reached command #N")
    COMPLETE = "complete"     # the last command is done


class Event(NamedTuple):
    kind: EventKind
    seq: int
    what: str = ""            # the command's type name, for "Mission: N <type>"
    nav: bool = True          # a navigation command (MISSION_CURRENT names only those)


class AutoState(NamedTuple):
    current: int = 0                     # the current navigation command (index into the plan)
    complete: bool = False
    leg: wpnav.Leg | None = None         # the leg flown (waypoints, loiters, land with a location)
    hold_ne: tuple[float, float] = (0.0, 0.0)   # where the command started / holds
    hold_d: float = 0.0
    until_s: float = math.inf            # arrived: the hold/loiter ends then (inf: not arrived, or forever)
    arrived: bool = False
    speed_m_s: float | None = None       # DO_CHANGE_SPEED; None: WPNAV_SPEED
    rtl: RtlState = RtlState()


def start(cmds: tuple[Cmd, ...], index: int, s: AutoState, inp: Inputs) -> tuple[AutoState, list[Event]]:
    """Make the first navigation command at or after ``index`` current, running the DO commands
    before it and those after it up to the next navigation command."""
    events: list[Event] = []
    speed = s.speed_m_s
    i = index
    while i < len(cmds) and not cmds[i].is_nav:
        speed, i = _do(cmds[i], speed, events), i + 1
    if i >= len(cmds):
        events.append(Event(EventKind.COMPLETE, cmds[-1].seq if cmds else 0))
        est = inp.est
        return s._replace(current=i, complete=True, speed_m_s=speed, hold_ne=(est.n_m, est.e_m), hold_d=est.d_m), events
    cmd = cmds[i]
    events.append(Event(EventKind.STARTED, cmd.seq, cmd.kind.value))
    j = i + 1
    while j < len(cmds) and not cmds[j].is_nav:
        speed, j = _do(cmds[j], speed, events), j + 1
    est = inp.est
    here_ne, here_d = (est.n_m, est.e_m), est.d_m
    prev = s.leg
    origin_ne = prev.target_ne if prev is not None and s.current < i else here_ne
    origin_d = prev.target_d if prev is not None and s.current < i else here_d
    leg = None
    if cmd.kind in (Kind.WAYPOINT, Kind.LOITER_TIME, Kind.LOITER_UNLIM) or (cmd.kind is Kind.LAND and cmd.ne):
        target_d = origin_d if cmd.d is None or cmd.kind is Kind.LAND else cmd.d
        leg = wpnav.Leg(origin_ne, origin_d, cmd.ne or here_ne, target_d)
    new = AutoState(i, False, leg, here_ne, here_d, math.inf, False, speed,
                    rtl.enter(inp.p, est) if cmd.kind is Kind.RTL else RtlState())
    if cmd.kind is Kind.TAKEOFF:   # up to its altitude; a vehicle already higher stays there
        new = new._replace(hold_d=here_d if cmd.d is None else min(cmd.d, here_d))
    return new, events


def _do(cmd: Cmd, speed: float | None, events: list[Event]) -> float | None:
    # ArduCopter sends MISSION_ITEM_REACHED for a DO command once done (no "Reached" text; measured)
    events += [Event(EventKind.STARTED, cmd.seq, cmd.kind.value, nav=False),
               Event(EventKind.REACHED, cmd.seq, nav=False)]
    return cmd.value if cmd.value > 0.0 else speed


def _next_nav(cmds: tuple[Cmd, ...], index: int) -> Cmd | None:
    return next((c for c in cmds[index + 1:] if c.is_nav), None)


def request(s: AutoState, cmds: tuple[Cmd, ...], inp: Inputs) -> tuple[AutoState, Request, list[Event]]:
    """Fly the current command; a command reached hands over to the next one in the same step."""
    events: list[Event] = []
    for _ in range(MAX_HANDOVERS):
        s, req = _fly(s, cmds, inp)
        if req is not None:
            return s, req, events
        events.append(Event(EventKind.REACHED, cmds[s.current].seq))
        s, started = start(cmds, s.current + 1, s, inp)
        events += started
    return s, hold(), events


def _fly(s: AutoState, cmds: tuple[Cmd, ...], inp: Inputs) -> tuple[AutoState, Request | None]:
    """The current command's new state and request; request None: the command is reached."""
    if s.complete or s.current >= len(cmds):
        return s, Request(pos_ne_m=s.hold_ne, pos_d_m=s.hold_d)
    cmd = cmds[s.current]
    p, est, ref = inp.p, inp.est, inp.ref
    if cmd.kind is Kind.TAKEOFF:
        if abs(ref.ref_d_m - s.hold_d) < TAKEOFF_DONE_M and abs(ref.ref_vd_m_s) < TAKEOFF_DONE_M:
            return s, None
        return s, Request(pos_ne_m=s.hold_ne, pos_d_m=s.hold_d)
    if cmd.kind is Kind.RTL:
        r, req = rtl.request(s.rtl, inp)
        return s._replace(rtl=r), req
    leg = s.leg
    if cmd.kind is Kind.LAND and (leg is None or s.arrived):
        return s, land.request(inp, pos_ne_m=leg.target_ne if leg else s.hold_ne)
    assert leg is not None
    radius = p["WPNAV_RADIUS"] / 100.0
    accel = inp.gains.accel_xy_m_s2
    pos = (est.n_m, est.e_m)
    nxt = _next_nav(cmds, s.current)
    through = cmd.kind is Kind.WAYPOINT and cmd.value <= 0.0 and nxt is not None and nxt.kind in PASS_THROUGH_NEXT
    if not s.arrived:
        if through and wpnav.remaining_m(leg, pos) <= wpnav.handover_m(radius):
            return s, None
        near = math.hypot(leg.target_ne[0] - pos[0], leg.target_ne[1] - pos[1]) <= radius
        if not through and near and math.hypot(ref.ref_vn_m_s, ref.ref_ve_m_s) <= ARRIVED_SPEED_M_S:
            until = math.inf if cmd.kind is Kind.LOITER_UNLIM else inp.now_s + max(cmd.value, 0.0)
            s = s._replace(arrived=True, until_s=until)
    if s.arrived:
        if cmd.kind is Kind.LAND:
            return s, land.request(inp, pos_ne_m=leg.target_ne)
        if inp.now_s >= s.until_s:
            return s, None
        return s, Request(pos_ne_m=leg.target_ne, pos_d_m=leg.target_d)
    speed = s.speed_m_s if s.speed_m_s is not None else inp.gains.speed_xy_m_s
    next_leg = None
    if through and nxt is not None:
        next_leg = wpnav.Leg(leg.target_ne, leg.target_d, nxt.ne or leg.target_ne,
                             leg.target_d if nxt.d is None else nxt.d)
    end_speed = wpnav.corner_speed(leg, next_leg, speed, accel, radius)
    return s, wpnav.request(leg, pos, est.yaw_rad, speed, accel, end_speed, (ref.ref_vn_m_s, ref.ref_ve_m_s))


def touchdown(s: AutoState, cmds: tuple[Cmd, ...], inp: Inputs) -> tuple[AutoState, list[Event]]:
    """The vehicle touched down in AUTO: a LAND or RTL command is reached; the mission goes on."""
    if s.complete or s.current >= len(cmds) or cmds[s.current].kind not in (Kind.LAND, Kind.RTL):
        return s, []
    events = [Event(EventKind.REACHED, cmds[s.current].seq)]
    s2, started = start(cmds, s.current + 1, s, inp)
    return s2, events + started


def is_landing(s: AutoState, cmds: tuple[Cmd, ...]) -> bool:
    """A LAND command descending, or RTL in its final descent (EXTENDED_SYS_STATE LANDING)."""
    if s.complete or s.current >= len(cmds):
        return False
    kind = cmds[s.current].kind
    if kind is Kind.RTL:
        return s.rtl.phase is rtl.RtlPhase.LAND
    return kind is Kind.LAND and (s.leg is None or s.arrived)


def takeoff_pending(s: AutoState, cmds: tuple[Cmd, ...]) -> bool:
    """The current command is a NAV_TAKEOFF (the vehicle may lift off for it)."""
    return not s.complete and s.current < len(cmds) and cmds[s.current].kind is Kind.TAKEOFF
