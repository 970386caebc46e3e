"""ArduCopter's checks before it arms, changes mode or takes off. Pure.

Each returns what the vehicle says when it refuses (ArduCopter's wording), empty or None when it
may go ahead; :class:`~vehicle_sim.vehicle.Vehicle` says it and answers FAILED. (ArduPilot:
AP_Arming / AP_Arming_Copter, Copter::set_mode, ModeFollow::init, Mode::do_user_takeoff.)
``p``: the parameter values; ``stage``: how far the start-up has come (vehicle_sim.startup).
"""

from __future__ import annotations

import math

from vehicle_sim.modes import ARMABLE, HAS_USER_TAKEOFF, REQUIRES_GPS, Mode
from vehicle_sim.startup import Stage


def prearm_failures(p: dict[str, float], stage: Stage, mode: Mode, position_ok: bool, voltage_v: float) -> list[str]:
    """Pre-arm check failures in ``mode`` (without the "PreArm: " / "Arm: " prefix), empty when
    ready to arm. As on ArduCopter the position estimate is checked only in modes that need one:
    in STABILIZE the checks pass once the EKF has its origin and the sensors settled, before the
    position estimate."""
    if not p["ARMING_CHECK"]:
        return []
    out = []
    if stage < Stage.ORIGIN:
        out.append("AHRS: waiting for home")
    if stage < Stage.CHECKS_PASS:
        out.append("Gyros inconsistent")
    if mode in REQUIRES_GPS and not position_ok:
        out.append("Need Position Estimate")
    arm_v = p["BATT_ARM_VOLT"]
    if arm_v > 0 and voltage_v < arm_v:
        out.append("Battery 1 below minimum arming voltage")
    return out


def arm_refusals(p: dict[str, float], stage: Stage, mode: Mode, position_ok: bool, voltage_v: float) -> list[str]:
    """What an arming request (not forced) says when refused; empty: it arms."""
    if mode not in ARMABLE:
        return ["Arm: Mode not armable"]
    # While arming, ArduPilot reports its pre-arm failures with "Arm: " (AP_Arming).
    return [f"Arm: {f}" for f in prearm_failures(p, stage, mode, position_ok, voltage_v)]


def mode_refusal(new: Mode, armed: bool, position_ok: bool, p: dict[str, float]) -> str | None:
    """Why a change into ``new`` is refused, None if it may be entered."""
    if new in REQUIRES_GPS and armed and not position_ok:
        # Copter::set_mode: disarmed, any mode may be entered (arming then needs a position).
        return f"Mode change failed: {new.name} requires position"
    if new == Mode.FOLLOW and not p["FOLL_ENABLE"]:
        return "Set FOLL_ENABLE = 1"   # ModeFollow::init
    return None


def takeoff_allowed(mode: Mode, armed: bool, landed: bool, alt_rel_m: float, height_m: float) -> bool:
    """NAV_TAKEOFF to ``alt_rel_m`` above home from ``height_m``: GUIDED or LOITER, armed, landed,
    and up (ArduCopter refuses it without a word)."""
    return mode in HAS_USER_TAKEOFF and armed and landed and math.isfinite(alt_rel_m) and alt_rel_m > height_m
