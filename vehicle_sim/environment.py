"""Seeded wind and sensor-noise models (off by default, SIM_* parameters).

Both take a ``random.Random`` passed in by the vehicle (seeded from --seed), never the global
RNG, so a run is reproducible.
"""

from __future__ import annotations

import math
import random
from typing import NamedTuple

from vehicle_sim.autopilot import Estimate, wrap_pi
from vehicle_sim.dynamics import RigidBodyState


class WindState(NamedTuple):
    """Gust components (m/s, NED horizontal) of a first-order Gauss–Markov process."""

    gust_n_m_s: float = 0.0
    gust_e_m_s: float = 0.0


def wind_step(s: WindState, speed_m_s: float, from_deg: float, turb_m_s: float, tau_s: float,
              rng: random.Random, dt: float) -> tuple[WindState, tuple[float, float, float]]:
    """Advance the gusts by ``dt`` and return the wind velocity (air motion, m/s NED).

    The mean wind blows *from* ``from_deg`` (meteorological convention, like SIM_WIND_DIR), so a
    north wind (0°) moves air toward the south: v = −speed·(cos, sin)(from).
    """
    gn, ge = s
    if turb_m_s > 0.0:
        a = dt / tau_s
        k = turb_m_s * math.sqrt(2.0 * a)
        gn += -a * gn + k * rng.gauss(0.0, 1.0)
        ge += -a * ge + k * rng.gauss(0.0, 1.0)
    d = math.radians(from_deg)
    return WindState(gn, ge), (-speed_m_s * math.cos(d) + gn, -speed_m_s * math.sin(d) + ge, 0.0)


class NoiseState(NamedTuple):
    """GPS-like position/velocity errors held between GPS updates (m, m/s NED)."""

    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    next_update_s: float = 0.0


GPS_RATE_HZ = 10.0
NO_NOISE = NoiseState()   # without position/velocity noise the state stays this one (no additions)
_tuple_new = tuple.__new__
atan2, asin = math.atan2, math.asin


def clean_estimate(truth: RigidBodyState) -> Estimate:
    """The estimate without sensor noise: the true position, velocity and body rates, and the
    attitude as Euler angles (``dynamics.quat_to_euler`` written out). A kernel
    (vehicle_sim.kernels: ``control_period.run`` returns it for the state it ends in), so ``truth``
    is only unpacked and the result is built by ``_tuple_new``."""
    n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r, _, _ = truth
    roll = atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sp = 2.0 * (qw * qy - qz * qx)
    pitch = asin(1.0 if sp > 1.0 else -1.0 if sp < -1.0 else sp)
    yaw = atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    # tuple.__new__ builds the NamedTuple without its Python-level __new__ (every control step).
    return _tuple_new(Estimate, (n, e, d, vn, ve, vd, roll, pitch, yaw, p, q, r))


def estimate(clean: Estimate, noise: NoiseState, pos_sigma_m: float, vel_sigma_m_s: float,
             att_sigma_rad: float, rng: random.Random, now_s: float) -> tuple[NoiseState, Estimate]:
    """The autopilot's state estimate: the truth (``clean``: its ``clean_estimate``) plus noise.

    Position and velocity errors are drawn at the GPS rate and held in between (white noise at
    400 Hz would average away and is not what a GPS does); attitude noise is per step.
    """
    if (pos_sigma_m > 0.0 or vel_sigma_m_s > 0.0) and now_s >= noise.next_update_s:
        g = rng.gauss
        noise = NoiseState((g(0.0, pos_sigma_m), g(0.0, pos_sigma_m), g(0.0, pos_sigma_m)),
                           (g(0.0, vel_sigma_m_s), g(0.0, vel_sigma_m_s), g(0.0, vel_sigma_m_s)),
                           now_s + 1.0 / GPS_RATE_HZ)
    if noise is NO_NOISE and not att_sigma_rad > 0.0:
        return noise, clean
    n, e, d, vn, ve, vd, roll, pitch, yaw, p, q, r = clean
    if att_sigma_rad > 0.0:
        roll += rng.gauss(0.0, att_sigma_rad)
        pitch += rng.gauss(0.0, att_sigma_rad)
        yaw = wrap_pi(yaw + rng.gauss(0.0, att_sigma_rad))
    if noise is not NO_NOISE:
        pn, pe, pd = noise.pos
        nvn, nve, nvd = noise.vel
        n += pn
        e += pe
        d += pd
        vn += nvn
        ve += nve
        vd += nvd
    return noise, _tuple_new(Estimate, (n, e, d, vn, ve, vd, roll, pitch, yaw, p, q, r))
