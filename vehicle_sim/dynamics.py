"""6-DOF rigid-body quadrotor dynamics (paper eqs 1–2) in NED, with motors, drag and ground.

Frames and units:
- Earth frame: local NED about the vehicle's home, metres; the ground is the plane d = 0.
- Body frame: FRD (x forward, y right, z down); attitude is the unit quaternion
  (qw, qx, qy, qz) rotating body vectors into NED; body rates p, q, r in rad/s.
- Thrust acts along −z_body. m·r̈ = m·g·e_z − T·R·e_z − c·(v − v_wind)  (eq. 1, NED)
  I·ω̇ + ω × I·ω = τ  (eq. 2)

The step is a pure function of (state, rotor command, frame, wind, dt) written with plain
floats: at 400 Hz a vehicle process needs tens of thousands of steps per second and tiny numpy
arrays cost more than they save here. ``integrate`` is the hot form: n steps with the command
and wind held (the autopilot's command is held between its 100 Hz steps), with the frame's
constants precomputed once (``step_constants``); ``step`` is ``integrate`` with n = 1.
Integration is semi-implicit Euler (velocity first, then position; rates first, then
attitude), stable at the step sizes used (≤ 1/400 s).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from vehicle_sim.frame import GRAVITY_M_S2, FrameParams
from vehicle_sim.mixer import Rotors

_tuple_new = tuple.__new__


class RigidBodyState(NamedTuple):
    """Full physical state. Positions m (NED about home), velocities m/s (NED), quaternion
    body→NED, body rates rad/s (FRD), actual rotor speeds rad/s, and ground contact."""

    n_m: float = 0.0
    e_m: float = 0.0
    d_m: float = 0.0
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    qw: float = 1.0
    qx: float = 0.0
    qy: float = 0.0
    qz: float = 0.0
    p_rad_s: float = 0.0
    q_rad_s: float = 0.0
    r_rad_s: float = 0.0
    rotor_rad_s: Rotors = (0.0, 0.0, 0.0, 0.0)
    on_ground: bool = True

    @property
    def euler_rad(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) in rad, aerospace ZYX convention, yaw in (−π, π]."""
        return quat_to_euler(self.qw, self.qx, self.qy, self.qz)


def quat_to_euler(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """Unit quaternion body→NED → (roll, pitch, yaw) rad, ZYX order."""
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sp = 2.0 * (qw * qy - qz * qx)
    pitch = math.asin(1.0 if sp > 1.0 else -1.0 if sp < -1.0 else sp)
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return roll, pitch, yaw


def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(roll, pitch, yaw) rad, ZYX order → unit quaternion (qw, qx, qy, qz) body→NED."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def at_rest(n_m: float = 0.0, e_m: float = 0.0, yaw_rad: float = 0.0) -> RigidBodyState:
    """A vehicle standing on the ground at (n, e) with the given heading, motors stopped."""
    qw, qx, qy, qz = euler_to_quat(0.0, 0.0, yaw_rad)
    return RigidBodyState(n_m=n_m, e_m=e_m, qw=qw, qx=qx, qy=qy, qz=qz)


class StepConstants(NamedTuple):
    """What ``integrate`` needs of the airframe and the step size, computed once per
    (frame, dt) by ``step_constants`` so the hot loop does no attribute lookups. SI units."""

    alpha: float        # motor lag factor dt / (tau + dt)
    k_thrust: float     # N/(rad/s)²
    lk: float           # arm · k_thrust, N·m/(rad/s)²
    k_yaw: float        # N·m/(rad/s)²
    mass_kg: float
    weight_n: float     # m · g
    drag_xy_n_s_m: float
    drag_z_n_s_m: float
    ixx_kg_m2: float
    iyy_kg_m2: float
    izz_kg_m2: float
    dt_s: float


def step_constants(frame: FrameParams, dt_s: float) -> StepConstants:
    """The per-(frame, dt) constants of ``integrate``."""
    return StepConstants(dt_s / (frame.motor_tau_s + dt_s), frame.k_thrust, frame.arm_m * frame.k_thrust,
                         frame.k_yaw, frame.mass_kg, frame.mass_kg * GRAVITY_M_S2, frame.drag_xy_n_s_m,
                         frame.drag_z_n_s_m, frame.ixx_kg_m2, frame.iyy_kg_m2, frame.izz_kg_m2, dt_s)


def step(s: RigidBodyState, rotor_cmd_rad_s: Rotors, frame: FrameParams,
         wind_ned_m_s: tuple[float, float, float], dt_s: float) -> RigidBodyState:
    """Advance the state by ``dt_s`` seconds with the given rotor speed commands (rad/s)."""
    return integrate(s, rotor_cmd_rad_s, step_constants(frame, dt_s), wind_ned_m_s, 1)


def integrate(s: RigidBodyState, rotor_cmd_rad_s: Rotors, c: StepConstants,
              wind_ned_m_s: tuple[float, float, float], n: int) -> RigidBodyState:
    """Advance the state by ``n`` steps of ``c.dt_s`` with rotor commands (rad/s) and wind
    (m/s, NED) held constant: the same arithmetic as ``n`` calls of ``step``.

    Written for speed (400 Hz per vehicle): the state lives in local floats for the ``n``
    steps and one RigidBodyState is built at the end.
    """
    alpha, k, lk, k_yaw, m, weight, cxy, cz, ixx, iyy, izz, dt_s = c
    c1, c2, c3, c4 = rotor_cmd_rad_s
    wn, we, wd = wind_ned_m_s
    h = 0.5 * dt_s
    w1, w2, w3, w4 = s.rotor_rad_s
    n_m, e_m, d, vn, ve, vd, qw, qx, qy, qz, p, q, r, _, on_ground = s
    sqrt, atan2, cos, sin = math.sqrt, math.atan2, math.cos, math.sin
    for _ in range(n):
        # First-order motor lag (backward-Euler form: unconditionally stable).
        w1 += (c1 - w1) * alpha
        w2 += (c2 - w2) * alpha
        w3 += (c3 - w3) * alpha
        w4 += (c4 - w4) * alpha
        s1 = w1 * w1  # one name per line: a 4-tuple assignment would build a tuple
        s2 = w2 * w2
        s3 = w3 * w3
        s4 = w4 * w4
        thrust = k * (s1 + s2 + s3 + s4)
        tau_x = lk * (s4 - s2)
        tau_y = lk * (s3 - s1)
        tau_z = k_yaw * (-s1 + s2 - s3 + s4)

        # Third column of R (body z axis in NED).
        r02 = 2.0 * (qx * qz + qw * qy)
        r12 = 2.0 * (qy * qz - qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)

        an = (-thrust * r02 - cxy * (vn - wn)) / m
        ae = (-thrust * r12 - cxy * (ve - we)) / m
        ad = GRAVITY_M_S2 + (-thrust * r22 - cz * (vd - wd)) / m

        p += dt_s * (tau_x - (q * izz * r - r * iyy * q)) / ixx
        q += dt_s * (tau_y - (r * ixx * p - p * izz * r)) / iyy
        r += dt_s * (tau_z - (p * iyy * q - q * ixx * p)) / izz

        vn += an * dt_s
        ve += ae * dt_s
        vd += ad * dt_s
        n_prev, e_prev = n_m, e_m
        n_m += vn * dt_s
        e_m += ve * dt_s
        d += vd * dt_s

        # q̇ = ½ q ⊗ (0, ω)
        nqw = qw + h * (-qx * p - qy * q - qz * r)
        nqx = qx + h * (qw * p + qy * r - qz * q)
        nqy = qy + h * (qw * q - qx * r + qz * p)
        nqz = qz + h * (qw * r + qx * q - qy * p)
        inv = 1.0 / sqrt(nqw * nqw + nqx * nqx + nqy * nqy + nqz * nqz)
        qw = nqw * inv
        qx = nqx * inv
        qy = nqy * inv
        qz = nqz * inv

        on_ground = False
        if d >= 0.0:
            # The ground pushes back: no sinking. If thrust cannot lift the weight the vehicle
            # rests, levelled, with friction holding it (no sliding, no spinning).
            d = 0.0
            if vd > 0.0:
                vd = 0.0
            if thrust * r22 <= weight:
                on_ground = True
                vn = ve = vd = 0.0
                p = q = r = 0.0
                yaw = atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
                qw, qx, qy, qz = cos(yaw / 2), 0.0, 0.0, sin(yaw / 2)
                n_m, e_m = n_prev, e_prev
    # tuple.__new__ builds the NamedTuple without its Python-level __new__ (hot path).
    return _tuple_new(RigidBodyState, (n_m, e_m, d, vn, ve, vd, qw, qx, qy, qz, p, q, r, (w1, w2, w3, w4),
                                       on_ground))
