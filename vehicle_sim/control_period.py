"""One control period of a flying vehicle: autopilot update, battery, physics to the next control step.

What a flight controller's main loop does once the flight mode has made its request, and the
airframe does until the next iteration: ``autopilot.update`` turns the request into rotor
commands, the battery draws the current of the rotors' thrust at the start of the period
(``battery.battery_step_at_rotors``), ``dynamics.integrate`` advances the physics ``n`` steps with the
command held, and the noise-free estimate of the state it ends in is made
(``environment.clean_estimate``: the next period's estimator starts from it). A kernel
(vehicle_sim.kernels): one call instead of four, so that compiled it crosses from Python into
compiled code once per period, and what changes only with the parameters comes as one value
(``PeriodConstants``, made once per parameter change); the arithmetic is that of the four calls.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from vehicle_sim.autopilot import AirframeConstants, AutopilotState, Estimate, Request, update
from vehicle_sim.battery import BatteryState, battery_step_at_rotors
from vehicle_sim.dynamics import RigidBodyState, StepConstants, integrate
from vehicle_sim.environment import clean_estimate
from vehicle_sim.mixer import Rotors


class PeriodConstants(NamedTuple):
    """What ``run`` needs that changes only with the parameters or the airframe (SI units)."""

    gains: Any                     # autopilot.Gains, or its kernel form (vehicle_sim.kernels)
    airframe: AirframeConstants
    step: StepConstants
    k_thrust: float                # N/(rad/s)²
    hover_thrust_n: float          # the weight, N
    capacity_mah: float            # BATT_CAPACITY
    full_v: float                  # SIM_BATT_VOLTAGE
    resistance_ohm: float          # SIM_BATT_RES


def run(s: AutopilotState, req: Request, est: Estimate, k: PeriodConstants, dt: float, truth: RigidBodyState,
        wind_ned_m_s: tuple[float, float, float], n: int, battery: BatteryState,
        armed: bool) -> tuple[AutopilotState, Rotors, float, BatteryState, RigidBodyState, Estimate]:
    """``update(s, req, est, k.gains, k.airframe, dt)``, then the battery over ``dt`` at the
    thrust of ``truth``'s rotor speeds, then ``integrate(truth, rotors, k.step, wind_ned_m_s,
    n)`` (``n`` >= 1): (autopilot state, rotor commands rad/s, throttle fraction, battery, physical
    state, its ``clean_estimate``)."""
    g, c, consts, k_thrust, hover_thrust_n, capacity_mah, full_v, resistance_ohm = k   # unpacked, never read by name
    s, rotors, throttle = update(s, req, est, g, c, dt)
    # truth[13]: rotor_rad_s (a kernel indexes, never reads a field by name)
    battery = battery_step_at_rotors(battery, truth[13], k_thrust, hover_thrust_n, armed, capacity_mah, full_v,
                                     resistance_ohm, dt)
    truth = integrate(truth, rotors, consts, wind_ned_m_s, n)
    return s, rotors, throttle, battery, truth, clean_estimate(truth)
