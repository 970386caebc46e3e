"""Plus-configuration rotor mixing (paper eq. 3) and its inverse with attitude priority.

Rotor numbering and spin directions are documented in :mod:`vehicle_sim.frame`. Work is done
in squared rotor speed s = Ω² (rad²/s²) where the map is linear.
"""

from __future__ import annotations

import math

from vehicle_sim.frame import FrameParams

Rotors = tuple[float, float, float, float]

YAW_HEADROOM = 0.1  # fraction of the rotor range kept for yaw before thrust gives way


def wrench_from_rotors(rotor_rad_s: Rotors, frame: FrameParams) -> tuple[float, float, float, float]:
    """Forward map (eq. 3): rotor speeds (rad/s) → (thrust N, τ_roll, τ_pitch, τ_yaw N·m), body FRD."""
    s1, s2, s3, s4 = (w * w for w in rotor_rad_s)
    k, lk, d = frame.k_thrust, frame.arm_m * frame.k_thrust, frame.k_yaw
    return (k * (s1 + s2 + s3 + s4), lk * (s4 - s2), lk * (s3 - s1), d * (-s1 + s2 - s3 + s4))


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def rotors_from_wrench(thrust_n: float, tau_roll_n_m: float, tau_pitch_n_m: float, tau_yaw_n_m: float,
                       frame: FrameParams) -> Rotors:
    """Inverse map with saturation: returns rotor speeds (rad/s) within [rotor_min, rotor_max].

    When the request cannot be met, roll and pitch torque are kept first, then collective
    thrust (keeping a minimum yaw headroom, like ArduPilot's motor mixer), then the rest of the
    yaw torque: an attitude the vehicle cannot hold is worse than a little height lost, and a
    yaw demand must not throw the vehicle up or down.
    """
    s_min, s_max = frame.rotor_min_rad_s**2, frame.rotor_max_rad_s**2
    span = s_max - s_min
    # Differences within the two rotor pairs carry roll (2,4) and pitch (1,3).
    b = _clamp(tau_roll_n_m / (frame.arm_m * frame.k_thrust), -span, span)   # s4 - s2
    c = _clamp(tau_pitch_n_m / (frame.arm_m * frame.k_thrust), -span, span)  # s3 - s1
    col_req = thrust_n / frame.k_thrust / 2.0                                 # m13 + m24 = Σs / 2
    h_req = tau_yaw_n_m / frame.k_yaw / 2.0                                   # m24 - m13
    # Feasible pair means: each pair's mean must leave room for half its difference.
    lo13, hi13 = s_min + abs(c) / 2, s_max - abs(c) / 2
    lo24, hi24 = s_min + abs(b) / 2, s_max - abs(b) / 2
    # Collective, chosen so that at least a small yaw authority remains.
    h_keep = _clamp(h_req, -YAW_HEADROOM * span, YAW_HEADROOM * span)
    col_lo, col_hi = max(2 * lo13 + h_keep, 2 * lo24 - h_keep), min(2 * hi13 + h_keep, 2 * hi24 - h_keep)
    if col_lo > col_hi:
        col_lo, col_hi = max(2 * lo13, 2 * lo24), min(2 * hi13, 2 * hi24)
    col = _clamp(col_req, col_lo, min(col_hi, max(col_lo, col_hi)))
    # Then as much of the yaw as that collective allows.
    h = _clamp(h_req, max(col - 2 * hi13, 2 * lo24 - col), min(col - 2 * lo13, 2 * hi24 - col))
    m13, m24 = (col - h) / 2, (col + h) / 2
    s1, s3 = m13 - c / 2, m13 + c / 2
    s2, s4 = m24 - b / 2, m24 + b / 2
    sqrt = math.sqrt
    return (sqrt(max(s1, 0.0)), sqrt(max(s2, 0.0)), sqrt(max(s3, 0.0)), sqrt(max(s4, 0.0)))
