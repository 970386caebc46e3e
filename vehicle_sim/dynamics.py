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

    @property
    def yaw_rad(self) -> float:
        """``euler_rad[2]`` (the same expression) without roll and pitch."""
        qw, qx, qy, qz = self.qw, self.qx, self.qy, self.qz
        return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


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
    (frame, dt) by ``step_constants`` so that the hot loop does no attribute lookup and no
    division: every factor of eqs 1–2 that does not change within a step is folded in here.
    SI units; "per step" = multiplied by ``dt_s``."""

    alpha: float        # motor lag factor dt / (tau + dt)
    beta: float         # 1 − alpha
    thrust_dv: float    # 2 · k_thrust · dt / m: Δv per step per Σ Ω² (the 2 of the rotation matrix folded in)
    roll_dp: float      # dt · l · k / Ixx: Δp per step per (Ω4² − Ω2²)
    pitch_dq: float     # dt · l · k / Iyy: Δq per step per (Ω3² − Ω1²)
    yaw_dr: float       # dt · d / Izz: Δr per step per (−Ω1² + Ω2² − Ω3² + Ω4²)
    gyro_p: float       # dt · (Izz − Iyy) / Ixx (eq. 2's ω × Iω, per step)
    gyro_q: float       # dt · (Ixx − Izz) / Iyy
    gyro_r: float       # dt · (Iyy − Ixx) / Izz
    keep_xy: float      # 1 − dt · c_xy / m: the velocity kept per step against horizontal drag
    keep_z: float       # 1 − dt · c_z / m
    drag_xy_dv: float   # dt · c_xy / m: Δv per step per m/s of wind
    drag_z_dv: float    # dt · c_z / m
    gravity_dv: float   # g · dt
    lift_off: float     # m · g / k_thrust: the Σ Ω² · R22 at which thrust carries the weight
    dt_s: float


def step_constants(frame: FrameParams, dt_s: float) -> StepConstants:
    """The per-(frame, dt) constants of ``integrate``."""
    f = frame
    m, lk = f.mass_kg, f.arm_m * f.k_thrust
    alpha = dt_s / (f.motor_tau_s + dt_s)
    return StepConstants(
        alpha, 1.0 - alpha, 2.0 * f.k_thrust * dt_s / m, dt_s * lk / f.ixx_kg_m2, dt_s * lk / f.iyy_kg_m2,
        dt_s * f.k_yaw / f.izz_kg_m2, dt_s * (f.izz_kg_m2 - f.iyy_kg_m2) / f.ixx_kg_m2,
        dt_s * (f.ixx_kg_m2 - f.izz_kg_m2) / f.iyy_kg_m2, dt_s * (f.iyy_kg_m2 - f.ixx_kg_m2) / f.izz_kg_m2,
        1.0 - dt_s * f.drag_xy_n_s_m / m, 1.0 - dt_s * f.drag_z_n_s_m / m, dt_s * f.drag_xy_n_s_m / m,
        dt_s * f.drag_z_n_s_m / m, GRAVITY_M_S2 * dt_s, m * GRAVITY_M_S2 / f.k_thrust, dt_s)


def step(s: RigidBodyState, rotor_cmd_rad_s: Rotors, frame: FrameParams,
         wind_ned_m_s: tuple[float, float, float], dt_s: float) -> RigidBodyState:
    """Advance the state by ``dt_s`` seconds with the given rotor speed commands (rad/s)."""
    return integrate(s, rotor_cmd_rad_s, step_constants(frame, dt_s), wind_ned_m_s, 1)


def integrate(s: RigidBodyState, rotor_cmd_rad_s: Rotors, c: StepConstants,
              wind_ned_m_s: tuple[float, float, float], n: int) -> RigidBodyState:
    """Advance the state by ``n`` steps of ``c.dt_s`` with rotor commands (rad/s) and wind
    (m/s, NED) held constant: the same arithmetic as ``n`` calls of ``step``.

    Written for speed (400 Hz per vehicle): the state lives in local floats for the ``n``
    steps, one RigidBodyState is built at the end, and eqs 1–2 are written with the constants
    of ``StepConstants`` so that a step is ~100 float operations:
      Ω ← β Ω + α Ω_cmd;  s = Ω²
      ω ← ω + dt I⁻¹ (τ(s) − ω × I ω)          (each axis with the rates already updated)
      v ← v (1 − dt c/m) + dt c/m v_wind + g dt e_z − dt T(s)/m · R e_z;   r ← r + v dt
      q ← normalise(q + ½ dt q ⊗ (0, ω))
    On the ground, a state that one step leaves unchanged is returned as it is.

    A kernel (vehicle_sim.kernels): it also runs compiled, so ``s`` is only unpacked (no field
    access by name) and the result is built by ``_tuple_new``.
    """
    n_m, e_m, d, vn, ve, vd, qw, qx, qy, qz, p, q, r, (w1, w2, w3, w4), on_ground = s
    # Resting on the ground (motors stopped or idling, no wind) the state is often a fixed point
    # of the step: then one step is checked first, and if it changed nothing n steps are that one,
    # exactly so (the step is deterministic).
    k = 1 if n > 1 and on_ground else n   # steps of this pass
    alpha, beta, thrust_dv, roll_dp, pitch_dq, yaw_dr, gyro_p, gyro_q, gyro_r, keep_xy, keep_z, \
        drag_xy_dv, drag_z_dv, gravity_dv, lift_off, dt_s = c
    c1, c2, c3, c4 = rotor_cmd_rad_s
    c1 *= alpha
    c2 *= alpha
    c3 *= alpha
    c4 *= alpha
    wn, we, wd = wind_ned_m_s
    fn = drag_xy_dv * wn
    fe = drag_xy_dv * we
    fd = drag_z_dv * wd + gravity_dv
    h = 0.5 * dt_s
    sqrt, atan2, cos, sin = math.sqrt, math.atan2, math.cos, math.sin
    while True:
        for _ in range(k):
            # First-order motor lag (backward-Euler form: unconditionally stable).
            w1 = w1 * beta + c1
            w2 = w2 * beta + c2
            w3 = w3 * beta + c3
            w4 = w4 * beta + c4
            s1 = w1 * w1  # one name per line: a 4-tuple assignment would build a tuple
            s2 = w2 * w2
            s3 = w3 * w3
            s4 = w4 * w4
            ssum = s1 + s2 + s3 + s4
            t = thrust_dv * ssum

            # Eq. 2, semi-implicit: rates first.
            p += roll_dp * (s4 - s2) - gyro_p * q * r
            q += pitch_dq * (s3 - s1) - gyro_q * r * p
            r += yaw_dr * (s2 + s4 - s1 - s3) - gyro_r * p * q

            # Eq. 1 with the body z axis in NED (R's third column) of the attitude at the step's start.
            xy = qx * qx + qy * qy       # R22 = 1 − 2 xy
            vn = vn * keep_xy + fn - t * (qx * qz + qw * qy)
            ve = ve * keep_xy + fe - t * (qy * qz - qw * qx)
            vd = vd * keep_z + fd - 0.5 * t + t * xy
            n_prev = n_m
            e_prev = e_m
            n_m += vn * dt_s
            e_m += ve * dt_s
            d += vd * dt_s

            # q̇ = ½ q ⊗ (0, ω)
            hp = h * p
            hq = h * q
            hr = h * r
            nqw = qw - qx * hp - qy * hq - qz * hr
            nqx = qx + qw * hp + qy * hr - qz * hq
            nqy = qy + qw * hq - qx * hr + qz * hp
            nqz = qz + qw * hr + qx * hq - qy * hp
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
                if ssum * (1.0 - 2.0 * xy) <= lift_off:
                    on_ground = True
                    vn = ve = vd = 0.0
                    p = q = r = 0.0
                    yaw = atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
                    qw, qx, qy, qz = cos(yaw / 2), 0.0, 0.0, sin(yaw / 2)
                    n_m, e_m = n_prev, e_prev
        if k == n:
            break
        if (n_m, e_m, d, vn, ve, vd, qw, qx, qy, qz, p, q, r, (w1, w2, w3, w4), on_ground) == s:
            return s
        k = n = n - 1
    # tuple.__new__ builds the NamedTuple without its Python-level __new__ (hot path).
    return _tuple_new(RigidBodyState, (n_m, e_m, d, vn, ve, vd, qw, qx, qy, qz, p, q, r, (w1, w2, w3, w4),
                                       on_ground))
