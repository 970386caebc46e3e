"""One control period of a flying vehicle: autopilot update, battery, physics to the next control step.

What a flight controller's main loop does once the flight mode has made its request, and the
airframe does until the next iteration: ``autopilot.update`` turns the request into rotor
commands, the battery draws the current of the rotors' thrust at the start of the period
(``battery.battery_step``), and ``dynamics.integrate`` advances the physics ``n`` steps with the
command held. A kernel (vehicle_sim.kernels): one call instead of three, so that compiled it
crosses from Python into compiled code once per period; the arithmetic is that of the three calls.
"""

from __future__ import annotations

from vehicle_sim.autopilot import AirframeConstants, AutopilotState, Estimate, Request, update
from vehicle_sim.battery import BatteryState, battery_step
from vehicle_sim.dynamics import RigidBodyState, StepConstants, integrate
from vehicle_sim.mixer import Rotors


def run(s: AutopilotState, req: Request, est: Estimate, g: object, c: AirframeConstants, dt: float,
        truth: RigidBodyState, consts: StepConstants, wind_ned_m_s: tuple[float, float, float], n: int,
        battery: BatteryState, armed: bool, k_thrust: float, hover_thrust_n: float, capacity_mah: float,
        full_v: float, resistance_ohm: float) -> tuple[AutopilotState, Rotors, float, BatteryState, RigidBodyState]:
    """``update(s, req, est, g, c, dt)``, then the battery over ``dt`` at the thrust of
    ``truth``'s rotor speeds (``k_thrust`` N/(rad/s)², ``hover_thrust_n`` N, the battery's
    capacity mAh, full voltage V and resistance Ω), then ``integrate(truth, rotors, consts,
    wind_ned_m_s, n)``: (autopilot state, rotor commands rad/s, throttle fraction, battery,
    physical state). ``g``: the gains in the form the kernels take (vehicle_sim.kernels)."""
    s, rotors, throttle = update(s, req, est, g, c, dt)
    w1, w2, w3, w4 = truth[13]   # rotor_rad_s (a kernel indexes, never reads a field by name)
    thrust_n = k_thrust * (w1 * w1 + w2 * w2 + w3 * w3 + w4 * w4)
    battery = battery_step(battery, thrust_n, hover_thrust_n, armed, capacity_mah, full_v, resistance_ohm, dt)
    if n > 0:
        truth = integrate(truth, rotors, consts, wind_ned_m_s, n)
    return s, rotors, throttle, battery, truth
