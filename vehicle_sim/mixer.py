"""Plus-configuration rotor mixing (paper eq. 3) and its inverse with attitude priority.

Rotor numbering and spin directions are documented in :mod:`vehicle_sim.frame`. Work is done
in squared rotor speed s = Ω² (rad²/s²) where the map is linear.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from vehicle_sim.frame import FrameParams

Rotors = tuple[float, float, float, float]

YAW_HEADROOM = 0.1  # fraction of the rotor range kept for yaw before thrust gives way


def wrench_from_rotors(rotor_rad_s: Rotors, frame: FrameParams) -> tuple[float, float, float, float]:
    """Forward map (eq. 3): rotor speeds (rad/s) → (thrust N, τ_roll, τ_pitch, τ_yaw N·m), body FRD."""
    s1, s2, s3, s4 = (w * w for w in rotor_rad_s)
    k, lk, d = frame.k_thrust, frame.arm_m * frame.k_thrust, frame.k_yaw
    return (k * (s1 + s2 + s3 + s4), lk * (s4 - s2), lk * (s3 - s1), d * (-s1 + s2 - s3 + s4))


class MixerConstants(NamedTuple):
    """What ``mix`` needs of the airframe, computed once per frame by ``mixer_constants``.
    Squared rotor speeds in rad²/s²."""

    s_min: float        # rotor_min²
    s_max: float        # rotor_max²
    span: float         # s_max − s_min
    yaw_keep: float     # YAW_HEADROOM · span
    inv_lk: float       # 1 / (arm · k_thrust), (rad/s)²/(N·m): torque → pair difference
    half_inv_k: float   # 1 / (2 k_thrust), (rad/s)²/N: thrust → collective (pair-mean sum)
    half_inv_d: float   # 1 / (2 k_yaw), (rad/s)²/(N·m): yaw torque → pair-mean difference


def mixer_constants(frame: FrameParams) -> MixerConstants:
    """The per-frame constants of ``mix``."""
    s_min, s_max = frame.rotor_min_rad_s**2, frame.rotor_max_rad_s**2
    span = s_max - s_min
    return MixerConstants(s_min, s_max, span, YAW_HEADROOM * span, 1.0 / (frame.arm_m * frame.k_thrust),
                          0.5 / frame.k_thrust, 0.5 / frame.k_yaw)


def rotors_from_wrench(thrust_n: float, tau_roll_n_m: float, tau_pitch_n_m: float, tau_yaw_n_m: float,
                       frame: FrameParams) -> Rotors:
    """Inverse map with saturation: returns rotor speeds (rad/s) within [rotor_min, rotor_max].

    When the request cannot be met, roll and pitch torque are kept first, then collective
    thrust (keeping a minimum yaw headroom, like ArduPilot's motor mixer), then the rest of the
    yaw torque: an attitude the vehicle cannot hold is worse than a little height lost, and a
    yaw demand must not throw the vehicle up or down.
    """
    return mix(thrust_n, tau_roll_n_m, tau_pitch_n_m, tau_yaw_n_m, mixer_constants(frame))


def mix(thrust_n: float, tau_roll_n_m: float, tau_pitch_n_m: float, tau_yaw_n_m: float,
        c: MixerConstants) -> Rotors:
    """``rotors_from_wrench`` with the frame's constants precomputed (the control-step form).

    Clamps and min/max are written as conditional expressions: this runs every control step.
    """
    s_min, s_max, _span, yaw_keep, inv_lk, half_inv_k, half_inv_d = c
    # Differences within the two rotor pairs carry roll (2,4) and pitch (1,3).
    b = tau_roll_n_m * inv_lk                                                 # s4 - s2
    c_ = tau_pitch_n_m * inv_lk                                               # s3 - s1
    col_req = thrust_n * half_inv_k                                           # m13 + m24 = Σs / 2
    h_req = tau_yaw_n_m * half_inv_d                                          # m24 - m13
    sqrt = math.sqrt
    if -yaw_keep <= h_req <= yaw_keep:
        # Nothing saturates (the usual case): every rotor inside its range with the whole
        # request and the yaw within its headroom. The limits below would then keep the request
        # as it is, so this is the same result without computing them.
        m13 = 0.5 * (col_req - h_req)
        m24 = 0.5 * (col_req + h_req)
        s1 = m13 - 0.5 * c_
        s3 = m13 + 0.5 * c_
        s2 = m24 - 0.5 * b
        s4 = m24 + 0.5 * b
        if (s_min <= s1 <= s_max and s_min <= s2 <= s_max and s_min <= s3 <= s_max
                and s_min <= s4 <= s_max):
            return sqrt(s1), sqrt(s2), sqrt(s3), sqrt(s4)
    return limited(b, c_, col_req, h_req, c)


def limited(b: float, c_: float, col_req: float, h_req: float, c: MixerConstants) -> Rotors:
    """The inverse map with its limits, from the requested pair differences ``b`` = s4 − s2
    (roll) and ``c_`` = s3 − s1 (pitch), collective ``col_req`` = Σs / 2 and yaw ``h_req`` =
    m24 − m13 (squared rotor speeds, rad²/s²): roll and pitch first, then the collective with
    the yaw headroom, then the rest of the yaw (see ``rotors_from_wrench``)."""
    s_min, s_max, span, yaw_keep = c.s_min, c.s_max, c.span, c.yaw_keep
    sqrt = math.sqrt
    b = -span if b < -span else span if b > span else b
    c_ = -span if c_ < -span else span if c_ > span else c_
    # Feasible pair means: each pair's mean must leave room for half its difference.
    half_c = 0.5 * c_ if c_ >= 0.0 else -0.5 * c_
    half_b = 0.5 * b if b >= 0.0 else -0.5 * b
    lo13, hi13 = s_min + half_c, s_max - half_c
    lo24, hi24 = s_min + half_b, s_max - half_b
    # Collective, chosen so that at least a small yaw authority remains.
    h_keep = -yaw_keep if h_req < -yaw_keep else yaw_keep if h_req > yaw_keep else h_req
    x, y = 2 * lo13 + h_keep, 2 * lo24 - h_keep
    col_lo = x if x >= y else y
    x, y = 2 * hi13 + h_keep, 2 * hi24 - h_keep
    col_hi = x if x <= y else y
    if col_lo > col_hi:
        x, y = 2 * lo13, 2 * lo24
        col_lo = x if x >= y else y
        x, y = 2 * hi13, 2 * hi24
        col_hi = x if x <= y else y
    col = col_lo if col_req < col_lo else col_hi if col_req > col_hi else col_req
    # Then as much of the yaw as that collective allows.
    x, y = col - 2 * hi13, 2 * lo24 - col
    h_lo = x if x >= y else y
    x, y = col - 2 * lo13, 2 * hi24 - col
    h_hi = x if x <= y else y
    h = h_lo if h_req < h_lo else h_hi if h_req > h_hi else h_req
    m13 = 0.5 * (col - h)
    m24 = 0.5 * (col + h)
    c_ *= 0.5
    b *= 0.5
    s1 = m13 - c_
    s3 = m13 + c_
    s2 = m24 - b
    s4 = m24 + b
    return (sqrt(s1 if s1 >= 0.0 else 0.0), sqrt(s2 if s2 >= 0.0 else 0.0),
            sqrt(s3 if s3 >= 0.0 else 0.0), sqrt(s4 if s4 >= 0.0 else 0.0))
