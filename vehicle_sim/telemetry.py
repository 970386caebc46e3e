"""What the vehicle reports: a frozen snapshot the MAVLink endpoint turns into messages.

Everything here is what the autopilot *estimates* (noisy when SIM_*_NOISE is set), not the
true physical state, exactly as a real flight controller's telemetry is.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2


@dataclass(frozen=True, slots=True)
class Home:
    """Home position: WGS-84 latitude/longitude in degrees, altitude in m above mean sea
    level, and the initial heading in degrees from north. The local NED frame's origin."""

    lat_deg: float = -35.363262   # ArduPilot SITL's default (CMAC, Canberra)
    lon_deg: float = 149.165237
    alt_msl_m: float = 584.0
    heading_deg: float = 0.0


class MissionStatus(NamedTuple):
    """What MISSION_CURRENT reports: the current navigation command's seq, the number of items
    without home, MISSION_STATE_*, and whether the vehicle flies it (AUTO)."""

    seq: int
    total: int
    state: int
    in_auto: bool


@dataclass(frozen=True, slots=True)
class TrueState:
    """Where the vehicle really is (what ArduPilot SITL's SIM_STATE reports): WGS-84 degrees, m MSL,
    NED m/s, the body→NED quaternion (w, x, y, z), roll/pitch/yaw rad, body rates rad/s."""

    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    vel_ned_m_s: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    attitude_rad: tuple[float, float, float]
    rates_rad_s: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One snapshot. Local frame: NED metres about home. Angles rad, rates rad/s."""

    time_boot_ms: int
    mode: int                       # ArduCopter mode number (custom_mode)
    armed: bool
    landed_state: int               # MAV_LANDED_STATE_*
    system_status: int              # MAV_STATE_*
    failsafe: bool
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    attitude_rad: tuple[float, float, float]     # roll, pitch, yaw (yaw in (−π, π])
    rates_rad_s: tuple[float, float, float]      # body p, q, r
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    rel_alt_m: float                # above home, positive up
    gps_fix_type: int               # GPS_FIX_TYPE_*
    satellites: int
    throttle_pct: int
    battery_voltage_v: float
    battery_current_a: float
    battery_remaining_pct: int
    battery_consumed_mah: float
    prearm_ok: bool
    position_ok: bool               # a position estimate exists (EKF/GPS ready)
    target_vel_ned_m_s: tuple[float, float, float] | None   # current velocity target in GUIDED
    home: Home
    ekf_flags: int = 0x033F         # EKF_STATUS_REPORT.flags (vehicle_sim.startup)
    origin_set: bool = True         # EKF origin and home set: HOME_POSITION / GPS_GLOBAL_ORIGIN exist
    # The true state, made when SIM_STATE is built (a snapshot is made per send; the truth is rarely asked).
    truth: Callable[[], TrueState] | None = field(default=None, compare=False, repr=False)
    mission: MissionStatus | None = None   # None: no mission kept (no MISSION_CURRENT)

    @property
    def base_mode(self) -> int:
        """HEARTBEAT.base_mode as ArduCopter fills it (81 / 89 / 217 pattern)."""
        from vehicle_sim.modes import POSITION_MODES  # local: keeps this module dependency-free

        bm: int = (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
              | mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if self.mode in POSITION_MODES:
            bm |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            bm |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        return bm
