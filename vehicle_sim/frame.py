"""Physical parameters of the simulated quadrotor (the airframe, not the autopilot).

The paper (Wu, Chen, Liang 2017, §4) gives mass and inertia only; the rotor constants below
are chosen so that the airframe is plausible for that mass and inertia and are documented
here once:

- arm length ``arm_m`` l = 0.30 m: the paper's Ixx = 0.1147 kg·m² with m = 0.58 kg implies a
  radius of gyration of ~0.44 m, i.e. a large, light frame.
- thrust factor ``k_thrust`` k = 3.0e-6 N/(rad/s)²; with ``rotor_max_rad_s`` = 1090 rad/s
  (~10 400 rpm) one rotor gives at most ~3.56 N, so the thrust-to-weight ratio is ~2.5.
- yaw-moment factor ``k_yaw`` d = 9.0e-8 N·m/(rad/s)² (d/k = 0.030 m, the upper end for the
  14–15" propellers such a frame carries). With d/k = 0.016 (10" props) the yaw authority
  (~0.2 rad/s² once roll and pitch take their share of the rotor range) is too weak to hold a
  follower's heading under GPS-like noise: measured, the yaw error ran away to > 2 rad.
- rotor idle ``rotor_min_rad_s`` = 100 rad/s when armed; the motors do not reverse.
- first-order motor lag ``motor_tau_s`` = 0.02 s.
- linear drag ``drag_xy_n_s_m`` = 0.10 N/(m/s) horizontally, ``drag_z_n_s_m`` = 0.15 N/(m/s)
  vertically, on the air-relative velocity (so wind pushes the vehicle).

Rotor layout (plus configuration, paper eq. 3, NED body axes x forward, y right, z down):
rotor 1 at −x (rear), rotor 2 at +y (right), rotor 3 at +x (front), rotor 4 at −y (left).
Rotors 1 and 3 spin clockwise seen from above, 2 and 4 counter-clockwise, so that
    T = k Σ Ωi²,  τφ = l k (Ω4² − Ω2²),  τθ = l k (Ω3² − Ω1²),  τψ = d (−Ω1² + Ω2² − Ω3² + Ω4²).
"""

from __future__ import annotations

from dataclasses import dataclass

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True, slots=True)
class FrameParams:
    """Airframe constants; SI units as named."""

    mass_kg: float = 0.58
    ixx_kg_m2: float = 0.1147
    iyy_kg_m2: float = 0.1147
    izz_kg_m2: float = 0.0522
    arm_m: float = 0.30
    k_thrust: float = 3.0e-6
    k_yaw: float = 9.0e-8
    rotor_min_rad_s: float = 100.0
    rotor_max_rad_s: float = 1090.0
    motor_tau_s: float = 0.02
    drag_xy_n_s_m: float = 0.10
    drag_z_n_s_m: float = 0.15

    def __post_init__(self) -> None:
        for name in ("mass_kg", "ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2", "arm_m", "k_thrust", "k_yaw",
                     "rotor_max_rad_s", "motor_tau_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if not 0.0 <= self.rotor_min_rad_s < self.rotor_max_rad_s:
            raise ValueError("rotor_min_rad_s must be in [0, rotor_max_rad_s)")

    @property
    def max_thrust_n(self) -> float:
        """Total thrust with every rotor at its maximum speed, N."""
        return 4.0 * self.k_thrust * self.rotor_max_rad_s**2

    @property
    def hover_rotor_rad_s(self) -> float:
        """Rotor speed at which four rotors carry the weight, rad/s."""
        return float((self.mass_kg * GRAVITY_M_S2 / (4.0 * self.k_thrust)) ** 0.5)
