"""A simple battery: charge drawn by the rotors, open-circuit voltage falling with charge,
and sag under load. Feeds SYS_STATUS and BATTERY_STATUS."""

from __future__ import annotations

from math import sqrt
from typing import NamedTuple

IDLE_CURRENT_A = 0.3        # flight controller, radio, GPS
HOVER_CURRENT_A = 6.5       # at hover thrust, for the 0.58 kg airframe on 3S
EMPTY_FRACTION_V = 0.78     # open-circuit voltage at 0 % as a fraction of full (3.3 V / 4.2 V per cell)
_tuple_new = tuple.__new__


class BatteryState(NamedTuple):
    consumed_mah: float = 0.0
    voltage_v: float = 12.6
    current_a: float = 0.0


def battery_step(s: BatteryState, thrust_n: float, hover_thrust_n: float, armed: bool,
                 capacity_mah: float, full_v: float, resistance_ohm: float, dt: float) -> BatteryState:
    """Advance by ``dt`` seconds. Current grows with thrust^1.5 (momentum theory power).

    A kernel (vehicle_sim.kernels, called by ``control_period.run``): it also runs compiled, so
    ``s`` is indexed (no field access by name) and the result is built by ``_tuple_new``."""
    current = IDLE_CURRENT_A
    if armed and hover_thrust_n > 0.0 and thrust_n > 0.0:
        x = thrust_n / hover_thrust_n
        current += HOVER_CURRENT_A * x * sqrt(x)    # x ** 1.5
    consumed = s[0] + current * dt / 3.6
    frac = 1.0 - consumed / capacity_mah
    frac = frac if frac > 0.0 else 0.0
    ocv = full_v * (EMPTY_FRACTION_V + (1.0 - EMPTY_FRACTION_V) * frac)
    # tuple.__new__ builds the NamedTuple without its Python-level __new__ (every control step).
    return _tuple_new(BatteryState, (consumed, ocv - current * resistance_ohm, current))


def battery_step_at_rotors(s: BatteryState, rotor_rad_s: tuple[float, float, float, float], k_thrust: float,
                           hover_thrust_n: float, armed: bool, capacity_mah: float, full_v: float,
                           resistance_ohm: float, dt: float) -> BatteryState:
    """``battery_step`` at the thrust of the rotors turning at ``rotor_rad_s`` (rad/s; each
    rotor's thrust is ``k_thrust`` ω², N). A kernel, like ``battery_step``."""
    w1, w2, w3, w4 = rotor_rad_s
    thrust_n = k_thrust * (w1 * w1 + w2 * w2 + w3 * w3 + w4 * w4)
    return battery_step(s, thrust_n, hover_thrust_n, armed, capacity_mah, full_v, resistance_ohm, dt)


def remaining_pct(s: BatteryState, capacity_mah: float) -> int:
    return max(0, min(100, round(100.0 * (1.0 - s.consumed_mah / capacity_mah))))
