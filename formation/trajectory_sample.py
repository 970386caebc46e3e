"""What every leader trajectory gives: `TrajectorySample` (NED position m, velocity m/s,
acceleration m/s², yaw rad from north clockwise, yaw rate rad/s) and the `Trajectory` protocol.
Apart from formation.trajectory so that trajectories defined elsewhere (formation.route) need not
import the built-in kinds; formation.trajectory re-exports both names."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from formation.kinematics import Vec3

__all__ = ["Trajectory", "TrajectorySample"]


@dataclass(frozen=True)
class TrajectorySample:
    """Reference state at one instant: NED position/velocity/acceleration, yaw and yaw rate."""

    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    acc_ned_m_s2: Vec3
    yaw_rad: float
    yaw_rate_rad_s: float


class Trajectory(Protocol):
    @property
    def t0_s(self) -> float: ...  # before t0 the trajectory holds its start pose at rest

    def sample(self, t_s: float) -> TrajectorySample: ...
