"""ArduCopter's land detector, reduced to what the simulator has. Pure.

(ArduCopter: land_detector.cpp, LAND_DETECTOR_TRIGGER_SEC.) The real detector does not need
unbroken ground contact (it looks at the throttle at its lower limit, the acceleration and the
climb rate): a vehicle skipping on the ground under a noisy estimate is landed, so resting on
the ground or hovering a few mm above it, slowly, counts as touching. Touching for LAND_DETECT_S
is landed; disarmed on the ground is landed at once; leaving the ground by 0.1 m is flying.
Heights and speeds from the true state (NED, m and m/s).
"""

from __future__ import annotations

from vehicle_sim.dynamics import RigidBodyState

LAND_DETECT_S = 1.0          # ArduCopter LAND_DETECTOR_TRIGGER_SEC
TOUCHING_HEIGHT_M = 0.02     # within this of the ground, slower than TOUCHING_SPEED: touching down
TOUCHING_SPEED_M_S = 0.2     # (hops of a few mm under a noisy estimate do not reset the detector)
TAKEN_OFF_HEIGHT_M = 0.1     # off the ground and this high: flying


def detect(ground_s: float, landed: bool, truth: RigidBodyState, armed: bool, dt: float) -> tuple[float, bool]:
    """One control period of ``dt`` s: (how long it has been touching the ground, landed)."""
    on_ground = truth.on_ground
    touching = on_ground or (truth.d_m >= -TOUCHING_HEIGHT_M and abs(truth.vd_m_s) < TOUCHING_SPEED_M_S)
    ground_s = ground_s + dt if touching else 0.0
    if landed:
        if not on_ground and truth.d_m < -TAKEN_OFF_HEIGHT_M:
            landed = False
    elif ground_s >= LAND_DETECT_S or (not armed and on_ground):
        landed = True
    return ground_s, landed
