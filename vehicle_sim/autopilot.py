"""The paper's nested PID autopilot (eqs 7–13) plus what a flyable autopilot needs.

Cascade, run every control step (pure: ``update(state, request, estimate, gains, airframe, dt)``, with
the airframe's constants precomputed once by ``airframe_constants``):

1. Motion request → reference. A horizontal velocity request (or a position target turned
   into one by a square-root controller) is shaped by the acceleration limit into a
   reference velocity ṙT and acceleration r̈T; the reference position rT integrates ṙT and is
   kept within a leash of the vehicle. A GUIDED velocity setpoint therefore enters exactly as
   formation-math.md says: as ṙT, with rT its integral. The vertical axis is the same.
2. Eq. (10): a_d = r̈T + kd (ṙT − ṙ) + kp (rT − r) + ki ∫(rT − r), integrator clamped.
3. Tilt limit (ANGLE_MAX) on the horizontal part, then the NED small-angle map (11–12):
   θd = −(aN cos ψ + aE sin ψ)/g,  φd = (−aN sin ψ + aE cos ψ)/g,
   and thrust (13) T = m (g − aD)/(cos φ cos θ).
4. Attitude PD (7–9) on roll, pitch and yaw into body torques; the mixer keeps roll/pitch
   first when saturated.

Frames: NED metres about home; angles rad; body rates rad/s (FRD).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

from vehicle_sim.frame import GRAVITY_M_S2, FrameParams
from vehicle_sim.mixer import MixerConstants, Rotors, mix, mixer_constants
from vehicle_sim.params import ParamStore

PI = math.pi
TWO_PI = 2.0 * math.pi
INV_G = 1.0 / GRAVITY_M_S2
_tuple_new = tuple.__new__


def wrap_pi(a: float) -> float:
    """Wrap an angle to (−π, π] (one already there is returned as it is)."""
    if -PI < a <= PI:
        return a
    a = (a + PI) % TWO_PI   # float % is fmod with the divisor's sign (CPython and numba alike)
    if a <= 0.0:
        a += TWO_PI
    return a - PI


@dataclass(frozen=True, slots=True)
class Gains:
    """Controller gains and limits in SI units, built from the parameter table. (A slots
    dataclass: its fields are read fastest in Python; the compiled kernel gets the same fields as
    a NamedTuple, see vehicle_sim.kernels.)"""

    kp_xy: float
    kd_xy: float
    ki_xy: float
    imax_xy_m_s2: float
    kp_z: float
    kd_z: float
    ki_z: float
    imax_z_m_s2: float
    leash_xy_m: float
    leash_z_m: float
    kp_roll: float
    kd_roll: float
    kp_pitch: float
    kd_pitch: float
    kp_yaw: float
    kd_yaw: float
    angle_accel_max_rad_s2: float
    angle_rate_max_rad_s: float
    angle_max_rad: float
    accel_tilt_max_m_s2: float
    speed_xy_m_s: float
    speed_up_m_s: float
    speed_dn_m_s: float
    accel_xy_m_s2: float
    accel_z_m_s2: float
    jerk_xy_m_s3: float
    jerk_z_m_s3: float
    yaw_rate_max_rad_s: float
    int_lim_xy: float = math.inf    # integrator limits (imax / ki; inf without an integrator),
    int_lim_z: float = math.inf     # derived in from_params

    @classmethod
    def from_params(cls, p: ParamStore) -> Gains:
        return cls(
            kp_xy=p["PSC_POSXY_P"], kd_xy=p["PSC_VELXY_P"], ki_xy=p["PSC_POSXY_I"],
            imax_xy_m_s2=p["PSC_POSXY_IMAX"] / 100.0,
            kp_z=p["PSC_POSZ_P"], kd_z=p["PSC_VELZ_P"], ki_z=p["PSC_POSZ_I"],
            imax_z_m_s2=p["PSC_POSZ_IMAX"] / 100.0,
            leash_xy_m=p["PSC_LEASH_XY"], leash_z_m=1.0,
            kp_roll=p["ATC_ANG_RLL_P"], kd_roll=p["ATC_RAT_RLL_P"],
            kp_pitch=p["ATC_ANG_PIT_P"], kd_pitch=p["ATC_RAT_PIT_P"],
            kp_yaw=p["ATC_ANG_YAW_P"], kd_yaw=p["ATC_RAT_YAW_P"],
            angle_accel_max_rad_s2=math.radians(p["ATC_ACCEL_RP_MAX"] / 100.0),
            angle_rate_max_rad_s=math.radians(p["ATC_RATE_RP_MAX"]),
            angle_max_rad=math.radians(p["ANGLE_MAX"] / 100.0),
            accel_tilt_max_m_s2=GRAVITY_M_S2 * math.tan(math.radians(p["ANGLE_MAX"] / 100.0)),
            speed_xy_m_s=min(p["WPNAV_SPEED"] / 100.0, airframe_speed_max(p)),
            speed_up_m_s=p["WPNAV_SPEED_UP"] / 100.0,
            speed_dn_m_s=p["WPNAV_SPEED_DN"] / 100.0,
            accel_xy_m_s2=p["WPNAV_ACCEL"] / 100.0, accel_z_m_s2=p["WPNAV_ACCEL_Z"] / 100.0,
            jerk_xy_m_s3=p["PSC_JERK_XY"], jerk_z_m_s3=p["PSC_JERK_Z"],
            yaw_rate_max_rad_s=math.radians(p["ATC_RATE_Y_MAX"]),
            int_lim_xy=p["PSC_POSXY_IMAX"] / 100.0 / p["PSC_POSXY_I"] if p["PSC_POSXY_I"] > 0.0 else math.inf,
            int_lim_z=p["PSC_POSZ_IMAX"] / 100.0 / p["PSC_POSZ_I"] if p["PSC_POSZ_I"] > 0.0 else math.inf,
        )


def airframe_speed_max(p: ParamStore | Mapping[str, float]) -> float:
    """The airframe's top horizontal speed (SIM_SPEED_MAX, m/s; inf when 0): every mode's limit."""
    cap = p["SIM_SPEED_MAX"]
    return cap if cap > 0.0 else math.inf


class Request(NamedTuple):
    """What the flight mode asks of the autopilot this step (NED, SI units).

    Horizontal: ``pos_ne_m`` (a target to fly to and hold) or, if None, ``vel_ne_m_s``.
    Vertical: ``pos_d_m`` or, if None, ``vel_d_m_s``. ``speed_xy_m_s`` overrides the horizontal
    speed limit (RTL_SPEED); ``accel_scale`` raises the acceleration limit (BRAKE).
    Yaw: ``yaw_rad`` holds a heading; otherwise ``yaw_rate_rad_s`` turns (0 holds).
    """

    pos_ne_m: tuple[float, float] | None = None
    vel_ne_m_s: tuple[float, float] = (0.0, 0.0)
    pos_d_m: float | None = None
    vel_d_m_s: float = 0.0
    yaw_rad: float | None = None
    yaw_rate_rad_s: float = 0.0
    speed_xy_m_s: float | None = None
    accel_scale: float = 1.0


class Estimate(NamedTuple):
    """The state estimate the autopilot flies on (truth plus sensor noise)."""

    n_m: float
    e_m: float
    d_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float


class AutopilotState(NamedTuple):
    """Reference trajectory and integrators (NED m, m/s; yaw rad)."""

    ref_n_m: float = 0.0
    ref_e_m: float = 0.0
    ref_d_m: float = 0.0
    ref_vn_m_s: float = 0.0
    ref_ve_m_s: float = 0.0
    ref_vd_m_s: float = 0.0
    ref_an_m_s2: float = 0.0
    ref_ae_m_s2: float = 0.0
    ref_ad_m_s2: float = 0.0
    int_n: float = 0.0
    int_e: float = 0.0
    int_d: float = 0.0
    ref_yaw_rad: float = 0.0
    ref_yaw_rate_rad_s: float = 0.0
    ref_roll_rad: float = 0.0
    ref_roll_rate_rad_s: float = 0.0
    ref_pitch_rad: float = 0.0
    ref_pitch_rate_rad_s: float = 0.0


def reset(est: Estimate) -> AutopilotState:
    """Reference at the vehicle, at rest: used on takeoff and whenever control (re)starts."""
    return AutopilotState(est.n_m, est.e_m, est.d_m, est.vn_m_s, est.ve_m_s, est.vd_m_s, 0.0, 0.0, 0.0,
                          0.0, 0.0, 0.0, est.yaw_rad, 0.0, est.roll_rad, 0.0, est.pitch_rad, 0.0)


def _sqrt_speed(err: float, kp: float, accel: float) -> float:
    """Square-root controller: speed toward a target that can still stop at ``accel``."""
    a = abs(err)
    linear = kp * a
    # Below the crossover the linear law is used; above it, v = sqrt(2 a (|e| − a/2kp²))-like.
    crossover = accel / (kp * kp) if kp > 0 else math.inf
    v = linear if a <= crossover else math.sqrt(2.0 * accel * (a - crossover / 2.0))
    return math.copysign(v, err)


VEL_SHAPE_K = 3.0      # 1/s, linear gain of the velocity shaper near its target
ANGLE_SHAPE_K = 10.0   # 1/s, the same for the attitude shaper


def _shape(angle: float, rate: float, target: float, accel_max: float, rate_max: float,
           dt: float, k: float = ANGLE_SHAPE_K) -> tuple[float, float, float]:
    """Move (x, ẋ) toward ``target`` within limits on ẍ and ẋ; returns the new x, ẋ and the ẍ
    used. Used for angles (rad, rad/s, rad/s²) and for velocities (m/s, m/s², m/s³).

    The square-root law of ``_sqrt_speed`` written out inline: this runs five times per step.
    """
    err = target - angle
    a = err if err >= 0.0 else -err
    crossover = accel_max / (k * k)
    v = k * a if a <= crossover else math.sqrt(2.0 * accel_max * (a - crossover / 2.0))
    if v > rate_max:
        v = rate_max
    acc = ((v if err >= 0.0 else -v) - rate) / dt
    if acc > accel_max:
        acc = accel_max
    elif acc < -accel_max:
        acc = -accel_max
    rate += acc * dt
    return angle + rate * dt, rate, acc


class AirframeConstants(NamedTuple):
    """What ``update`` needs of the airframe, computed once per frame by
    ``airframe_constants`` (the control step runs at 100 Hz per vehicle). SI units."""

    mass_kg: float
    max_thrust_n: float
    ixx_kg_m2: float
    iyy_kg_m2: float
    mixer: MixerConstants


def airframe_constants(frame: FrameParams) -> AirframeConstants:
    """The per-frame constants of ``update``."""
    return AirframeConstants(frame.mass_kg, frame.max_thrust_n, frame.ixx_kg_m2, frame.iyy_kg_m2,
                             mixer_constants(frame))


def update(s: AutopilotState, req: Request, est: Estimate, g: Gains, c: AirframeConstants,
           dt: float) -> tuple[AutopilotState, Rotors, float]:
    """One control step. Returns the new state, rotor speed commands (rad/s) and the
    collective thrust command as a fraction of the maximum (for VFR_HUD throttle).

    Written for speed: state, request and estimate are unpacked into locals once. A kernel
    (vehicle_sim.kernels): it also runs compiled, so an optional request field is unpacked
    before use, never indexed, and the state is built by ``_tuple_new``. Norms are sqrt(x² + y²),
    not math.hypot: CPython's hypot has its own algorithm (changed between versions) and differs
    from the C library's, compiled code's, in the last bit; sqrt is exact everywhere.
    """
    (ref_n, ref_e, ref_d, ref_vn, ref_ve, ref_vd, ref_an, ref_ae, ref_ad, int_n, int_e, int_d,
     ref_yaw, _, ref_roll, ref_roll_rate, ref_pitch, ref_pitch_rate) = s
    pos_ne, vel_ne, pos_d, vel_d, yaw_req, yaw_rate_req, speed_req, accel_scale = req
    n, e, d, vn, ve, vd, roll, pitch, yaw, p, q, r = est
    sqrt = math.sqrt

    # --- 1. horizontal reference ---
    speed_max = g.speed_xy_m_s if speed_req is None else speed_req
    accel_max = g.accel_xy_m_s2 * accel_scale
    if pos_ne is not None:
        pn, pe = pos_ne
        en, ee = pn - ref_n, pe - ref_e
        dist = sqrt(en * en + ee * ee)
        sp = abs(_sqrt_speed(dist, 1.0, accel_max))
        vn_req, ve_req = (en / dist * sp, ee / dist * sp) if dist > 1e-9 else (0.0, 0.0)
    else:
        vn_req, ve_req = vel_ne
    sp = sqrt(vn_req * vn_req + ve_req * ve_req)
    if sp > speed_max:
        vn_req, ve_req = vn_req * speed_max / sp, ve_req * speed_max / sp
    # Jerk- and acceleration-limited shaping of the reference velocity (ArduPilot's
    # shape_vel_accel): the attitude loop can follow a reference whose acceleration ramps.
    jerk = g.jerk_xy_m_s3 * accel_scale
    ref_vn, acc_ff_n, _ = _shape(ref_vn, ref_an, vn_req, jerk, accel_max, dt, VEL_SHAPE_K)
    ref_ve, acc_ff_e, _ = _shape(ref_ve, ref_ae, ve_req, jerk, accel_max, dt, VEL_SHAPE_K)
    a_ff = sqrt(acc_ff_n * acc_ff_n + acc_ff_e * acc_ff_e)
    if a_ff > accel_max:
        acc_ff_n, acc_ff_e = acc_ff_n * accel_max / a_ff, acc_ff_e * accel_max / a_ff
    ref_n, ref_e = ref_n + ref_vn * dt, ref_e + ref_ve * dt
    # Leash: the reference may not run away from a vehicle that cannot follow (saturation).
    ln, le = ref_n - n, ref_e - e
    lxy = sqrt(ln * ln + le * le)
    leash = g.leash_xy_m
    if lxy > leash:
        ref_n, ref_e = n + ln * leash / lxy, e + le * leash / lxy

    # --- vertical reference ---
    accel_z = g.accel_z_m_s2 * accel_scale
    vd_req = vel_d if pos_d is None else _sqrt_speed(pos_d - ref_d, 1.0, accel_z)
    up, dn = g.speed_up_m_s, g.speed_dn_m_s
    if vd_req < -up:
        vd_req = -up
    elif vd_req > dn:
        vd_req = dn
    ref_vd, acc_ff_d, _ = _shape(ref_vd, ref_ad, vd_req, g.jerk_z_m_s3 * accel_scale, accel_z, dt, VEL_SHAPE_K)
    ref_d = ref_d + ref_vd * dt
    leash = g.leash_z_m
    if ref_d < d - leash:
        ref_d = d - leash
    elif ref_d > d + leash:
        ref_d = d + leash

    # --- 2. eq. (10) ---
    pen, pee, ped = ref_n - n, ref_e - e, ref_d - d
    int_n = int_n + pen * dt
    int_e = int_e + pee * dt
    int_d = int_d + ped * dt
    ki_xy, ki_z = g.ki_xy, g.ki_z
    lim = g.int_lim_xy
    int_n = -lim if int_n < -lim else lim if int_n > lim else int_n
    int_e = -lim if int_e < -lim else lim if int_e > lim else int_e
    lim = g.int_lim_z
    int_d = -lim if int_d < -lim else lim if int_d > lim else int_d
    kd_xy, kp_xy = g.kd_xy, g.kp_xy
    an = acc_ff_n + kd_xy * (ref_vn - vn) + kp_xy * pen + ki_xy * int_n
    ae = acc_ff_e + kd_xy * (ref_ve - ve) + kp_xy * pee + ki_xy * int_e
    ad = acc_ff_d + g.kd_z * (ref_vd - vd) + g.kp_z * ped + ki_z * int_d

    # --- 3. tilt limit and the small-angle map (11)-(13) ---
    a_tilt = g.accel_tilt_max_m_s2
    axy = sqrt(an * an + ae * ae)
    if axy > a_tilt:
        an, ae = an * a_tilt / axy, ae * a_tilt / axy
    cy, sy = math.cos(yaw), math.sin(yaw)
    pitch_d = -(an * cy + ae * sy) * INV_G
    roll_d = (ae * cy - an * sy) * INV_G
    lim = g.angle_max_rad
    pitch_d = -lim if pitch_d < -lim else lim if pitch_d > lim else pitch_d
    roll_d = -lim if roll_d < -lim else lim if roll_d > lim else roll_d
    tilt = math.cos(roll) * math.cos(pitch)
    if tilt < 0.5:
        tilt = 0.5
    mass_kg, max_thrust, ixx, iyy, mixer = c
    thrust = mass_kg * (GRAVITY_M_S2 - ad) / tilt
    thrust = 0.0 if thrust < 0.0 else max_thrust if thrust > max_thrust else thrust

    # --- yaw reference ---
    if yaw_req is not None:
        yerr = wrap_pi(yaw_req - ref_yaw)
        yrate = 2.0 * yerr
    else:
        yrate = yaw_rate_req
    ymax = g.yaw_rate_max_rad_s
    yrate = -ymax if yrate < -ymax else ymax if yrate > ymax else yrate
    ref_yaw = wrap_pi(ref_yaw + yrate * dt)
    # Keep the yaw reference within reach, like the position leash.
    yoff = wrap_pi(ref_yaw - yaw)
    if abs(yoff) > 0.5:
        ref_yaw = wrap_pi(yaw + math.copysign(0.5, yoff))

    # --- attitude input shaping ---
    # The paper's airframe has a large inertia for its thrust, so a step in φd or θd would
    # saturate the rotors (and, with attitude priority, lift the vehicle). As ArduPilot does,
    # the demanded angles are shaped by an angular acceleration and rate limit; the shaped
    # angle, rate and acceleration enter eqs 7–8 as φd, φ̇d and a feed-forward I·φ̈d.
    acc_max, rate_max = g.angle_accel_max_rad_s2, g.angle_rate_max_rad_s
    ref_roll, ref_roll_rate, acc_roll = _shape(ref_roll, ref_roll_rate, roll_d, acc_max, rate_max, dt)
    ref_pitch, ref_pitch_rate, acc_pitch = _shape(ref_pitch, ref_pitch_rate, pitch_d, acc_max, rate_max, dt)

    # --- 4. attitude PD (7)-(9) ---
    tau_roll = g.kp_roll * (ref_roll - roll) + g.kd_roll * (ref_roll_rate - p) + ixx * acc_roll
    tau_pitch = g.kp_pitch * (ref_pitch - pitch) + g.kd_pitch * (ref_pitch_rate - q) + iyy * acc_pitch
    tau_yaw = g.kp_yaw * wrap_pi(ref_yaw - yaw) + g.kd_yaw * (yrate - r)
    rotors = mix(thrust, tau_roll, tau_pitch, tau_yaw, mixer)
    # tuple.__new__ builds the NamedTuple without its Python-level __new__ (hot path).
    new = _tuple_new(AutopilotState, (ref_n, ref_e, ref_d, ref_vn, ref_ve, ref_vd, acc_ff_n, acc_ff_e, acc_ff_d,
                                      int_n, int_e, int_d, ref_yaw, yrate,
                                      ref_roll, ref_roll_rate, ref_pitch, ref_pitch_rate))
    return new, rotors, thrust / max_thrust
