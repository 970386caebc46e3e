"""What GPS does to a fleet: a per-vehicle position bias that wanders slowly. Pure, seeded.

Each vehicle's GPS position is off by a bias ``b(t)`` (NED metres), the sum of
- ArduPilot SITL's constant offsets, under its names (libraries/SITL/SIM_GPS.cpp, GPS1_ group):
  ``SIM_GPS1_GLTCH_X`` / ``_Y`` are added to the latitude / longitude in DEGREES (as ArduPilot adds
  them to ``d.latitude``/``d.longitude``), ``SIM_GPS1_GLTCH_Z`` and ``SIM_GPS1_ALT_OFS`` to the
  altitude in metres (up);
- ArduPilot's slow sine altitude errors: ``SIM_GPS1_NOISE`` · sin(0.5 t) and ``SIM_GPS1_DRFTALT`` ·
  sin(0.02 t) (m, t in s since boot);
- a first-order Gauss–Markov wander per axis (ArduPilot has none; this simulator's names):
  ``SIM_GPS_BIAS_H`` (σ of each horizontal axis, m), ``SIM_GPS_BIAS_V`` (σ vertical, m),
  ``SIM_GPS_BIAS_T`` (time constant, s). It starts at a draw from its stationary distribution, so
  every vehicle boots with its own bias (seeded by --seed and the sysid), then wanders:
  b ← b·e^(−Δt/τ) + σ·√(1 − e^(−2Δt/τ))·N(0, 1) at the GPS rate (``GPS_HZ``, SIM_GPS1_HZ's default).

All off by default (every parameter 0): then nothing is drawn and ``bias_ned_m`` is exactly zero.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping
from typing import NamedTuple

from vehicle_sim import geodesy
from vehicle_sim.telemetry import Home

GPS_HZ = 5.0  # ArduPilot SITL's SIM_GPS1_HZ default
ZERO = (0.0, 0.0, 0.0)
WANDER = ("SIM_GPS_BIAS_H", "SIM_GPS_BIAS_V")
CONSTANT = ("SIM_GPS1_GLTCH_X", "SIM_GPS1_GLTCH_Y", "SIM_GPS1_GLTCH_Z", "SIM_GPS1_ALT_OFS")
SINES = ("SIM_GPS1_NOISE", "SIM_GPS1_DRFTALT")
NAMES = (*CONSTANT, *SINES, *WANDER)


class GpsBias(NamedTuple):
    """The wander (NED m) and when it is drawn next (sim s); ``None`` before the first draw."""

    wander: tuple[float, float, float] = ZERO
    next_s: float | None = None


def enabled(p: Mapping[str, float]) -> bool:
    """Any GPS bias parameter set."""
    return any(p[name] != 0.0 for name in NAMES)


def constant_ned_m(p: Mapping[str, float], home: Home) -> tuple[float, float, float]:
    """ArduPilot's constant offsets as NED metres about ``home`` (GLTCH_X/Y are degrees there)."""
    return geodesy.local_ned(home, home.lat_deg + p["SIM_GPS1_GLTCH_X"], home.lon_deg + p["SIM_GPS1_GLTCH_Y"],
                             home.alt_msl_m + p["SIM_GPS1_GLTCH_Z"] + p["SIM_GPS1_ALT_OFS"])


def step(s: GpsBias, p: Mapping[str, float], rng: random.Random, now_s: float) -> GpsBias:
    """The wander at ``now_s``: redrawn at GPS_HZ (the first call draws the stationary start)."""
    if s.next_s is not None and now_s < s.next_s:
        return s
    sh, sv, tau = p["SIM_GPS_BIAS_H"], p["SIM_GPS_BIAS_V"], p["SIM_GPS_BIAS_T"]
    g = rng.gauss
    if s.next_s is None:
        w = (sh * g(0.0, 1.0), sh * g(0.0, 1.0), sv * g(0.0, 1.0))
    else:
        dt = now_s - s.next_s + 1.0 / GPS_HZ
        a = math.exp(-dt / tau)
        k = math.sqrt(max(0.0, 1.0 - a * a))
        wn, we, wd = s.wander
        w = (a * wn + k * sh * g(0.0, 1.0), a * we + k * sh * g(0.0, 1.0), a * wd + k * sv * g(0.0, 1.0))
    return GpsBias(w, now_s + 1.0 / GPS_HZ)


def bias_ned_m(s: GpsBias, p: Mapping[str, float], constant: tuple[float, float, float],
               now_s: float) -> tuple[float, float, float]:
    """The whole bias at ``now_s`` (NED m): ``constant`` (``constant_ned_m``) + sines + wander."""
    wn, we, wd = s.wander
    up = p["SIM_GPS1_NOISE"] * math.sin(0.5 * now_s) + p["SIM_GPS1_DRFTALT"] * math.sin(0.02 * now_s)
    cn, ce, cd = constant
    return (cn + wn, ce + we, cd + wd - up)
