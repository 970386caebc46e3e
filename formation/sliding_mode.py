"""The paper's sliding-mode formation law (eqs 31–44), one pure function for any follower.

Error dynamics ė = F(e) + G(eψ)·u with e = (ex, ey, eψ) (m, m, rad) and u = (vFx, vFy, ωF):
the follower's body-frame velocity (forward, right; m/s) and yaw rate (rad/s) — exactly the
velocity + yaw-rate setpoint a ground station sends. With σ = e + kf∫e the law is

    u = G⁻¹(−F − kf·e − L·s(σ))          (eq 42; s = sign, sat(σ/Φ) or tanh(σ/Φ))

so that σ̇ = −L·s(σ). Additions for a real vehicle: the horizontal speed and the yaw rate
are saturated (the horizontal vector is scaled, keeping its direction); ∫e has conditional
integration (anti-windup) plus a clamp; and a vertical channel holds the follower at the
leader's altitude + dalt (NED vz = leader vz + k·altitude error).

The law keeps no hidden state: `LawState` goes in and a new one comes out, one per follower.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

from formation.kinematics import (
    Vec2,
    Vec3,
    body_to_ned,
    error_drift,
    formation_error,
    ned_to_body,
)
from formation.shapes import Offset

__all__ = [
    "FollowerCommand",
    "FollowerInput",
    "LawState",
    "LeaderInput",
    "SlidingModeParams",
    "follower_command",
    "switching",
]

Switching = Literal["sign", "sat", "tanh"]


@dataclass(frozen=True)
class SlidingModeParams:
    """Gains and limits of the formation law; triples are per axis (ex, ey, eψ).

    Defaults (tuned on the kinematic closed loop with the paper's 5 m initial errors, which
    converge to < 0.1 m in ≈ 4 s): with the boundary layer, the linearised loop has poles at
    −kf and −L/Φ, i.e. −1.2 and −2.0 1/s for position and −1.0 and −5.0 1/s for yaw.
    """

    kf: Vec3 = (1.2, 1.2, 1.0)  # 1/s: sliding-surface slope, σ = e + kf∫e
    gain_L: Vec3 = (2.0, 2.0, 0.5)  # m/s, m/s, rad/s: reaching-law gain
    switching: Switching = "sat"  # "sign" reproduces the paper (chatters)
    boundary_phi: Vec3 = (1.0, 1.0, 0.1)  # m, m, rad: boundary layer for sat / tanh
    max_speed_m_s: float = 6.0  # horizontal speed limit of the command
    max_yaw_rate_rad_s: float = 1.0
    integral_limit: Vec3 = (5.0, 5.0, 0.5)  # m·s, m·s, rad·s: clamp on |∫e|
    alt_gain_1_s: float = 1.0  # P gain of the vertical channel
    max_vz_m_s: float = 2.0  # vertical speed limit of the command

    def __post_init__(self) -> None:
        for name in ("kf", "gain_L", "boundary_phi", "integral_limit"):
            v = getattr(self, name)
            if len(v) != 3 or not all(x > 0.0 for x in v):
                raise ValueError(f"{name} must be three positive numbers, got {v}")
        for name in ("max_speed_m_s", "max_yaw_rate_rad_s", "max_vz_m_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if self.alt_gain_1_s < 0.0:
            raise ValueError("alt_gain_1_s must be >= 0")


_tuple_new = tuple.__new__


class LawState(NamedTuple):
    """Per-follower memory of the law: ∫e dt (m·s, m·s, rad·s) and the last call's time."""

    integral_e: Vec3 = (0.0, 0.0, 0.0)
    t_prev_s: float | None = None


class LeaderInput(NamedTuple):
    """What the followers are told about the leader (the paper broadcasts its velocity).

    pos_ned_m: NED position; vel_body_m_s: (vLx forward, vLy right); yaw_rad from north;
    yaw_rate_rad_s: ωL; vz_ned_m_s: vertical velocity, positive down.
    """

    pos_ned_m: Vec3
    vel_body_m_s: Vec2
    yaw_rad: float
    yaw_rate_rad_s: float
    vz_ned_m_s: float = 0.0
    turn_rate_rad_s: float | None = None  # the turn the slots swing with (None: yaw_rate_rad_s; kinematics.error_drift)

    @classmethod
    def from_ned(cls, pos_ned_m: Vec3, vel_ned_m_s: Vec3, yaw_rad: float, yaw_rate_rad_s: float,
                 turn_rate_rad_s: float | None = None) -> LeaderInput:
        """Build from an NED velocity, as telemetry (LOCAL_POSITION_NED) reports it."""
        vb = ned_to_body(vel_ned_m_s[0], vel_ned_m_s[1], yaw_rad)
        return cls(pos_ned_m, vb, yaw_rad, yaw_rate_rad_s, vel_ned_m_s[2], turn_rate_rad_s)


class FollowerInput(NamedTuple):
    """The follower's measured NED position (m) and yaw (rad)."""

    pos_ned_m: Vec3
    yaw_rad: float


class FollowerCommand(NamedTuple):
    """Velocity + yaw-rate setpoint for one follower, plus the law's internals for telemetry.

    vx/vy are in the follower's body frame (forward, right); vz is NED (down positive).
    ex_m, ey_m, epsi_rad: formation error (eqs 25–27); sigma: σ (m, m, rad);
    saturated: the horizontal speed or yaw-rate limit clipped the command.
    """

    vx_body_m_s: float
    vy_body_m_s: float
    vz_ned_m_s: float
    yaw_rate_rad_s: float
    ex_m: float
    ey_m: float
    epsi_rad: float
    sigma: Vec3
    saturated: bool

    def vel_ned_m_s(self, yaw_rad: float) -> Vec3:
        """The commanded velocity in NED, for autopilots that take earth-frame setpoints."""
        vn, ve = body_to_ned(self.vx_body_m_s, self.vy_body_m_s, yaw_rad)
        return (vn, ve, self.vz_ned_m_s)


def switching(kind: Switching, sigma: float, phi: float) -> float:
    """Element-wise switching function s(σ): sign (eq 43–44), sat(σ/Φ) or tanh(σ/Φ)."""
    if kind == "sign":
        return 1.0 if sigma > 0.0 else (-1.0 if sigma < 0.0 else 0.0)
    if kind == "sat":
        return max(-1.0, min(1.0, sigma / phi))
    return math.tanh(sigma / phi)


def _raw_control(e: Vec3, integral: Vec3, f: Vec3, params: SlidingModeParams) -> tuple[Vec3, Vec3]:
    """u = G⁻¹(−F − kf·e − L·s(σ)) and σ = e + kf∫e (eq 42), written out per axis (20 Hz per
    follower; at 100 vehicles the gcs and the offline simulator run it 2000 times a second)."""
    k0, k1, k2 = params.kf
    g0, g1, g2 = params.gain_L
    p0, p1, p2 = params.boundary_phi
    kind = params.switching
    e0, e1, e2 = e
    i0, i1, i2 = integral
    s0, s1, s2 = e0 + k0 * i0, e1 + k1 * i1, e2 + k2 * i2
    # r = −F − kf·e − L·s(σ) is the error rate we ask for; u = G⁻¹ r.
    if kind == "sat":  # ``switching`` written out for the default (the same expressions, so the same floats)
        w0, w1, w2 = max(-1.0, min(1.0, s0 / p0)), max(-1.0, min(1.0, s1 / p1)), max(-1.0, min(1.0, s2 / p2))
    else:
        w0, w1, w2 = switching(kind, s0, p0), switching(kind, s1, p1), switching(kind, s2, p2)
    r0 = -f[0] - k0 * e0 - g0 * w0
    r1 = -f[1] - k1 * e1 - g1 * w1
    r2 = -f[2] - k2 * e2 - g2 * w2
    # G⁻¹ = input_matrix_inverse(eψ): the 2×2 block −R(eψ)ᵀ = ((−c, −s), (s, −c)), written out.
    c, s = math.cos(e2), math.sin(e2)
    return (-c * r0 + -s * r1, s * r0 + -c * r1, r2), (s0, s1, s2)


def _clamp(x: float, lim: float) -> float:
    return -lim if x < -lim else lim if x > lim else x


def follower_command(
    state: LawState,
    leader: LeaderInput,
    follower: FollowerInput,
    offset: Offset,
    params: SlidingModeParams,
    now_s: float,
) -> tuple[FollowerCommand, LawState]:
    """One step of the formation law for one follower; returns its command and new state.

    `now_s` is the control clock (sim or telemetry time); ∫e advances by e·(now − t_prev),
    nothing on the first call or if time goes backwards.
    """
    e = formation_error(
        (leader.pos_ned_m[0], leader.pos_ned_m[1]),
        leader.yaw_rad,
        (follower.pos_ned_m[0], follower.pos_ned_m[1]),
        follower.yaw_rad,
        offset.xy,
    )
    f = error_drift(e, offset.xy, leader.vel_body_m_s, leader.yaw_rate_rad_s, turn_rate_rad_s=leader.turn_rate_rad_s)
    dt = 0.0 if state.t_prev_s is None else max(0.0, now_s - state.t_prev_s)

    l0, l1, l2 = params.integral_limit
    old = state.integral_e
    e0, e1, e2 = e
    cand = (_clamp(old[0] + e0 * dt, l0), _clamp(old[1] + e1 * dt, l1), _clamp(old[2] + e2 * dt, l2))
    u, sigma = _raw_control(e, cand, f, params)

    # Anti-windup by conditional integration: where a limit clips the command, keep the old
    # integral for axes on which integrating would grow |σ| (and so the demand) further.
    sat_h = math.hypot(u[0], u[1]) > params.max_speed_m_s
    sat_w = abs(u[2]) > params.max_yaw_rate_rad_s
    if sat_h or sat_w:
        cand = (old[0] if sat_h and e0 * sigma[0] > 0.0 else cand[0],
                old[1] if sat_h and e1 * sigma[1] > 0.0 else cand[1],
                old[2] if sat_w and e2 * sigma[2] > 0.0 else cand[2])
        u, sigma = _raw_control(e, cand, f, params)

    vx, vy, wz = u
    speed = math.hypot(vx, vy)
    saturated = speed > params.max_speed_m_s or abs(wz) > params.max_yaw_rate_rad_s
    if speed > params.max_speed_m_s:
        k = params.max_speed_m_s / speed  # scale, keeping the direction
        vx, vy = vx * k, vy * k
    wz_c = max(-params.max_yaw_rate_rad_s, min(params.max_yaw_rate_rad_s, wz))

    # Vertical channel: NED target z = leader z − dalt (dalt is up); leader vz as feed-forward.
    z_target = leader.pos_ned_m[2] - offset.dalt_m
    vz = leader.vz_ned_m_s + params.alt_gain_1_s * (z_target - follower.pos_ned_m[2])
    vz = max(-params.max_vz_m_s, min(params.max_vz_m_s, vz))

    # tuple.__new__ builds the NamedTuples without their Python-level __new__ (per follower per tick),
    # every field in order (FollowerCommand: vx, vy, vz, yaw rate, ex, ey, eψ, σ, saturated).
    cmd = _tuple_new(FollowerCommand, (vx, vy, vz, wz_c, e[0], e[1], e[2], sigma, saturated))
    return cmd, _tuple_new(LawState, (cand, now_s))
