"""LOITER and BRAKE: hold position, or fly the pilot's sticks (ModeLoiter, AC_Loiter; ModeBrake). No state.

With a pilot (RC override or MANUAL_CONTROL, :mod:`vehicle_sim.pilot`) LOITER flies the sticks:
roll and pitch ask for a horizontal velocity in the body frame up to LOIT_SPEED (full stick),
reached at LOIT_ACC_MAX; the throttle a climb rate (pilot.climb_rate_m_s); yaw a turn rate up to
PILOT_Y_RATE. Sticks centred, or no pilot: stop and hold. (ArduCopter turns the sticks into a lean
angle, an acceleration with drag; the velocity asked here is where that settles.)
"""

from __future__ import annotations

import math

from vehicle_sim.autopilot import Request
from vehicle_sim.flight_modes.common import Inputs, hold
from vehicle_sim.pilot import Sticks, climb_rate_m_s

BRAKE_ACCEL_SCALE = 2.5      # BRAKE decelerates harder than LOITER


def loiter(inp: Inputs, st: Sticks | None = None) -> Request:
    if st is None:
        return hold()
    p = inp.p
    speed = p["LOIT_SPEED"] / 100.0
    fwd, right = -st.pitch * speed, st.roll * speed
    c, s = math.cos(inp.est.yaw_rad), math.sin(inp.est.yaw_rad)
    return Request(vel_ne_m_s=(fwd * c - right * s, fwd * s + right * c), vel_d_m_s=-climb_rate_m_s(st.throttle, p),
                   yaw_rate_rad_s=st.yaw * math.radians(p["PILOT_Y_RATE"]), speed_xy_m_s=speed,
                   accel_scale=p["LOIT_ACC_MAX"] / p["WPNAV_ACCEL"])


def brake(inp: Inputs) -> Request:
    return hold(accel_scale=BRAKE_ACCEL_SCALE)
