"""PX4's navigator geometry for a multicopter: where RTL returns at and where a takeoff goes. Pure.

(PX4: ``src/modules/navigator/rtl_direct.cpp`` / ``RTL::computeReturnAltitude`` with the cone,
``takeoff.cpp`` ``Takeoff::set_takeoff_position``.) Heights in m above home (the destination),
altitudes in m AMSL; the estimate is local NED about home.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.autopilot import Estimate

INFO: int = mavlink2.MAV_SEVERITY_INFO
CRITICAL: int = mavlink2.MAV_SEVERITY_CRITICAL


def return_height_m(p: dict[str, float], est: Estimate) -> float:
    """The height above home RTL climbs or descends to before it flies home (``p``: PX4's
    parameter values: RTL_RETURN_ALT, RTL_CONE_ANG, RTL_MIN_DIST, NAV_ACC_RAD). Within the cone
    over home a vehicle returns lower, never below where it is."""
    dist = math.hypot(est.n_m, est.e_m)
    height = -est.d_m
    top = p["RTL_RETURN_ALT"]
    acc = p["NAV_ACC_RAD"]
    if p["RTL_CONE_ANG"] <= 0:
        return max(height, top)
    if dist <= acc:
        ret = 2.0 * dist
    else:
        ret = top
        if dist <= p["RTL_MIN_DIST"]:
            ret = min(dist / math.tan(math.radians(min(max(p["RTL_CONE_ANG"], 1.0), 89.0))), ret)
        ret = max(ret, 2.0 * acc)
    return height if ret < height else top if ret > top else ret


def takeoff_target_amsl_m(requested_m: float, alt_m: float, default_m: float) -> tuple[float, list[tuple[int, str]]]:
    """The takeoff's target altitude and what PX4 says about it: ``requested_m`` (NAV_TAKEOFF
    param7; NaN: ``default_m`` = MIS_TAKEOFF_ALT above ``alt_m``, the current altitude), never
    below the current altitude."""
    texts: list[tuple[int, str]] = []
    target = requested_m
    if not math.isfinite(target):
        target = alt_m + default_m
        texts.append((INFO, f"Using default takeoff altitude: {default_m:.1f} m"))
    if target < alt_m:
        target = alt_m
        texts.append((CRITICAL, "Already higher than takeoff altitude"))
    return target, texts
