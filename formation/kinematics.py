"""Leader-follower relative kinematics in the horizontal plane (paper eqs 15–37).

Frames: NED earth frame (x north, y east, metres) and each vehicle's horizontal body frame
(x forward, y right). Yaw ψ is measured from north, clockwise positive seen from above, in
radians; R(ψ) = [[cos ψ, −sin ψ], [sin ψ, cos ψ]] maps body → earth. In these axes the
paper's planar formulas hold unchanged (formation-math.md, "Frames").

Error vector e = (ex, ey, eψ) in (m, m, rad); control u = (vFx, vFy, ωF): the follower's
body-frame velocity (m/s) and yaw rate (rad/s). Everything is plain floats and tuples: these
functions run in the ground station's control loop for every follower at every tick.
"""

from __future__ import annotations

import math

__all__ = [
    "Mat3",
    "Vec2",
    "Vec3",
    "body_to_ned",
    "error_drift",
    "error_rates",
    "formation_error",
    "input_matrix",
    "input_matrix_inverse",
    "ned_to_body",
    "relative_position",
    "wrap_pi",
]

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

_TWO_PI = 2.0 * math.pi


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to (−π, π]."""
    a = math.fmod(angle_rad, _TWO_PI)  # in (−2π, 2π), keeps precision for small angles
    if a > math.pi:
        a -= _TWO_PI
    elif a <= -math.pi:
        a += _TWO_PI
    return a


def body_to_ned(vx_body: float, vy_body: float, yaw_rad: float) -> Vec2:
    """Rotate a horizontal body vector (forward, right) to NED (north, east): R(ψ)·v (eqs 15–16)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return (c * vx_body - s * vy_body, s * vx_body + c * vy_body)


def ned_to_body(vn: float, ve: float, yaw_rad: float) -> Vec2:
    """Rotate a horizontal NED vector (north, east) to body axes (forward, right): R(ψ)ᵀ·v."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return (c * vn + s * ve, -s * vn + c * ve)


def relative_position(leader_xy: Vec2, leader_yaw_rad: float, follower_xy: Vec2) -> Vec2:
    """Follower position in the leader's body frame, δ = R(ψL)ᵀ(pF − pL), metres (eqs 20–21)."""
    return ned_to_body(follower_xy[0] - leader_xy[0], follower_xy[1] - leader_xy[1], leader_yaw_rad)


def formation_error(
    leader_xy: Vec2,
    leader_yaw_rad: float,
    follower_xy: Vec2,
    follower_yaw_rad: float,
    offset_xy: Vec2,
) -> Vec3:
    """Formation error (ex, ey, eψ) = (δxd − δx, δyd − δy, ψF − ψL) in (m, m, rad), eqs 25–27.

    `offset_xy` is the desired (δxd, δyd) in the leader's body frame; eψ is wrapped to (−π, π].
    """
    dx, dy = relative_position(leader_xy, leader_yaw_rad, follower_xy)
    return (offset_xy[0] - dx, offset_xy[1] - dy, wrap_pi(follower_yaw_rad - leader_yaw_rad))


def error_drift(
    e: Vec3,
    offset_xy: Vec2,
    leader_vel_body_m_s: Vec2,
    leader_yaw_rate_rad_s: float,
    offset_rate_xy_m_s: Vec2 = (0.0, 0.0),
    turn_rate_rad_s: float | None = None,
) -> Vec3:
    """Drift term F(e) of ė = F + G u (eqs 34, 36–37), with η1 = vLx − ωL δyd, η2 = vLy + ωL δxd.

    `offset_rate_xy_m_s` generalises the paper to a time-varying desired offset: it adds
    (δ̇xd, δ̇yd) to the first two rows (zero reproduces the paper). `turn_rate_rad_s`: the leader's
    turn as the first two rows see it (the slot's swing ω×δ and the error frame's rotation), where
    it differs from the yaw rate the third row follows (None: the same, the paper).
    """
    w = leader_yaw_rate_rad_s if turn_rate_rad_s is None else turn_rate_rad_s
    eta1 = leader_vel_body_m_s[0] - w * offset_xy[1]
    eta2 = leader_vel_body_m_s[1] + w * offset_xy[0]
    return (
        e[1] * w + eta1 + offset_rate_xy_m_s[0],
        -e[0] * w + eta2 + offset_rate_xy_m_s[1],
        -leader_yaw_rate_rad_s,
    )


def input_matrix(epsi_rad: float) -> Mat3:
    """G(eψ) of ė = F + G u (eq 35); its 2×2 block is −R(eψ), so det G = 1."""
    c, s = math.cos(epsi_rad), math.sin(epsi_rad)
    return ((-c, s, 0.0), (-s, -c, 0.0), (0.0, 0.0, 1.0))


def input_matrix_inverse(epsi_rad: float) -> Mat3:
    """G(eψ)⁻¹: the 2×2 block is (−R(eψ))⁻¹ = −R(eψ)ᵀ."""
    c, s = math.cos(epsi_rad), math.sin(epsi_rad)
    return ((-c, -s, 0.0), (s, -c, 0.0), (0.0, 0.0, 1.0))


def error_rates(
    e: Vec3,
    offset_xy: Vec2,
    leader_vel_body_m_s: Vec2,
    leader_yaw_rate_rad_s: float,
    follower_vel_body_m_s: Vec2,
    follower_yaw_rate_rad_s: float,
    offset_rate_xy_m_s: Vec2 = (0.0, 0.0),
) -> Vec3:
    """ė = F(e) + G(eψ)·u (eqs 28–33, from eqs 23–24): rates of (ex, ey, eψ) in (m/s, m/s, rad/s).

    Leader and follower velocities are each in their own body frame (forward, right).
    """
    f = error_drift(e, offset_xy, leader_vel_body_m_s, leader_yaw_rate_rad_s, offset_rate_xy_m_s)
    c, s = math.cos(e[2]), math.sin(e[2])
    vx, vy = follower_vel_body_m_s
    return (
        f[0] - c * vx + s * vy,
        f[1] - s * vx - c * vy,
        f[2] + follower_yaw_rate_rad_s,
    )
