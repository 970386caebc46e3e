"""Leader trajectory tracking: the same velocity + yaw-rate setpoint the followers get.

The reference `TrajectorySample` supplies feed-forward velocity and yaw rate; proportional
feedback on the NED position error and the wrapped yaw error removes drift. Frames: NED
(m, m/s), yaw from north clockwise positive (rad). Pure: no state, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from formation.kinematics import Vec2, Vec3, ned_to_body, wrap_pi
from formation.trajectory import TrajectorySample

__all__ = ["LeaderCommand", "LeaderParams", "leader_command"]


@dataclass(frozen=True)
class LeaderParams:
    """Gains and limits of the leader tracking law.

    Defaults: kp_pos 0.8 1/s (a 1.25 s time constant, well inside an ArduCopter-like
    velocity loop's bandwidth of a few rad/s) and kp_yaw 1.5 1/s; limits leave margin
    above the S-curve's peak speed (≈ 0.6 m/s horizontal, ≈ 1.9 m/s climb, 0.07 rad/s).
    """

    kp_pos_1_s: float = 0.8  # horizontal position P gain
    kp_alt_1_s: float = 1.0  # vertical position P gain
    kp_yaw_1_s: float = 1.5  # yaw P gain
    max_speed_m_s: float = 5.0  # horizontal speed limit
    max_vz_m_s: float = 2.5  # vertical speed limit
    max_yaw_rate_rad_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("kp_pos_1_s", "kp_alt_1_s", "kp_yaw_1_s"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be >= 0")
        for name in ("max_speed_m_s", "max_vz_m_s", "max_yaw_rate_rad_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")


@dataclass(frozen=True)
class LeaderCommand:
    """NED velocity setpoint (m/s) and yaw rate (rad/s) for the leader."""

    vel_ned_m_s: Vec3
    yaw_rate_rad_s: float
    saturated: bool = False

    def vel_body_m_s(self, yaw_rad: float) -> Vec2:
        """Horizontal command in the leader's body frame (forward, right)."""
        return ned_to_body(self.vel_ned_m_s[0], self.vel_ned_m_s[1], yaw_rad)


def leader_command(
    ref: TrajectorySample, pos_ned_m: Vec3, yaw_rad: float, params: LeaderParams = LeaderParams()
) -> LeaderCommand:
    """Feed-forward + P tracking of `ref` from the measured NED position and yaw, saturated."""
    vn = ref.vel_ned_m_s[0] + params.kp_pos_1_s * (ref.pos_ned_m[0] - pos_ned_m[0])
    ve = ref.vel_ned_m_s[1] + params.kp_pos_1_s * (ref.pos_ned_m[1] - pos_ned_m[1])
    vd = ref.vel_ned_m_s[2] + params.kp_alt_1_s * (ref.pos_ned_m[2] - pos_ned_m[2])
    wz = ref.yaw_rate_rad_s + params.kp_yaw_1_s * wrap_pi(ref.yaw_rad - yaw_rad)
    speed = math.hypot(vn, ve)
    saturated = speed > params.max_speed_m_s or abs(vd) > params.max_vz_m_s or abs(wz) > params.max_yaw_rate_rad_s
    if speed > params.max_speed_m_s:
        k = params.max_speed_m_s / speed  # keep the direction towards the reference
        vn, ve = vn * k, ve * k
    vd = max(-params.max_vz_m_s, min(params.max_vz_m_s, vd))
    wz = max(-params.max_yaw_rate_rad_s, min(params.max_yaw_rate_rad_s, wz))
    return LeaderCommand((vn, ve, vd), wz, saturated)
