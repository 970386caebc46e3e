"""RTL: climb to RTL_ALT (or stay higher), fly home, loiter RTL_LOIT_TIME, land (ModeRTL).

The sub-phase is a :class:`RtlPhase`; it only ever moves forward, in declaration order. A phase
change takes effect at the next control step: the step that completes a phase still flies it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from enum import Enum
from typing import NamedTuple

from vehicle_sim.autopilot import Estimate, Request, airframe_speed_max
from vehicle_sim.flight_modes import land
from vehicle_sim.flight_modes.common import Inputs

CLIMB_DONE_M = 0.5          # the climb ends within this of the return altitude
HOME_RADIUS_M = 0.5         # the return ends within this of home ...
HOME_SPEED_M_S = 0.1        # ... with the reference (almost) at rest
HOME_NE_M = (0.0, 0.0)


class RtlPhase(Enum):
    CLIMB = "climb"
    RETURN = "return"
    LOITER = "loiter"
    LAND = "land"


class RtlState(NamedTuple):
    phase: RtlPhase = RtlPhase.CLIMB
    alt_m: float = 0.0              # return altitude above home
    loiter_until_s: float = 0.0     # sim time at which LOITER ends


def enter(p: Mapping[str, float], est: Estimate) -> RtlState:
    """Entering RTL: climb to RTL_ALT, or return at the current height if already higher."""
    return RtlState(RtlPhase.CLIMB, max(p["RTL_ALT"] / 100.0, -est.d_m))


def request(s: RtlState, inp: Inputs) -> tuple[RtlState, Request]:
    est = inp.est
    phase = s.phase
    if phase is RtlPhase.CLIMB:
        if -est.d_m >= s.alt_m - CLIMB_DONE_M:
            s = s._replace(phase=RtlPhase.RETURN)
        return s, Request(vel_ne_m_s=(0.0, 0.0), pos_d_m=-s.alt_m)
    if phase is RtlPhase.RETURN:
        speed = min(inp.p["RTL_SPEED"] / 100.0, airframe_speed_max(inp.p)) or None
        ref = inp.ref
        if (math.hypot(est.n_m, est.e_m) < HOME_RADIUS_M
                and math.hypot(ref.ref_vn_m_s, ref.ref_ve_m_s) < HOME_SPEED_M_S):
            s = RtlState(RtlPhase.LOITER, s.alt_m, inp.now_s + inp.p["RTL_LOIT_TIME"] / 1000.0)
        return s, Request(pos_ne_m=HOME_NE_M, pos_d_m=-s.alt_m, speed_xy_m_s=speed)
    if phase is RtlPhase.LOITER:
        if inp.now_s >= s.loiter_until_s:
            s = s._replace(phase=RtlPhase.LAND)
        return s, Request(pos_ne_m=HOME_NE_M, pos_d_m=-s.alt_m)
    return s, land.request(inp, pos_ne_m=HOME_NE_M)
