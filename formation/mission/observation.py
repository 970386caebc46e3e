"""What the mission sees of the fleet: one autopilot-neutral snapshot per vehicle per tick.

A shell builds these from whatever it talks to: the ground station from MAVLink telemetry
(``gcs.mavlink.observe``), the offline simulator from in-process vehicles. Positions are in
the common formation frame: NED metres about the leader's home; yaw from north, clockwise,
radians. Times are the caller's control clock (sim seconds).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import NamedTuple

STATUS_TEXT_RECENT_S = 5.0
"""A vehicle's STATUSTEXT this recent (s) is its ``VehicleObs.recent_status_text``: quoted when it
refuses a command or leaves its mode (both shells)."""


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE numbers (EXTENDED_SYS_STATE.landed_state)."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class NotReady(enum.Enum):
    """Why a vehicle is not ready to arm (preflight)."""

    NOT_HEARD = "not heard"
    UNKNOWN_AUTOPILOT = "unknown autopilot"
    NO_GPS_FIX = "no GPS 3D fix"
    PREARM_FAILING = "pre-arm checks failing"
    NO_SYS_STATUS = "no SYS_STATUS yet"
    NO_POSITION = "home/position unknown"
    NO_POSITION_ESTIMATE = "no EKF position estimate yet"
    BOOTING = "autopilot still booting"
    NO_ATTITUDE = "no ATTITUDE yet"
    NO_FRAME = "formation frame unknown (leader home)"
    NOT_AIRBORNE = "not airborne yet (an external leader: the followers take off once it flies)"


class Pose(NamedTuple):
    """Position (m, formation frame NED), velocity (m/s NED), yaw (rad) and yaw rate (rad/s).

    Immutable (a named tuple: the cheapest value to build on the control path)."""

    n_m: float
    e_m: float
    d_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    yaw_rad: float
    yaw_rate_rad_s: float

    @property
    def pos_ned_m(self) -> tuple[float, float, float]:
        return (self.n_m, self.e_m, self.d_m)

    @property
    def vel_ned_m_s(self) -> tuple[float, float, float]:
        return (self.vn_m_s, self.ve_m_s, self.vd_m_s)


class VehicleObs(NamedTuple):
    """One vehicle as the mission sees it at one instant (a named tuple, as ``Pose``: one of each
    per vehicle per tick, at 100 vehicles 2000 a second, and a frozen dataclass costs 3× more to build)."""

    sysid: int
    heard: bool = False
    connected: bool = False  # the link hears its HEARTBEAT (within the link's timeout)
    autopilot_error: str | None = None  # set when no adapter speaks this autopilot
    armed: bool = False
    mode_name: str = "-"
    in_velocity_control: bool = False  # GUIDED (ArduPilot) / OFFBOARD (PX4)
    velocity_mode_name: str = "velocity control"
    prestream_s: float = 0.0  # setpoints to stream before asking for the velocity mode (PX4: 1 s)
    landed_state: LandedState | None = None
    relative_alt_m: float | None = None  # above home, m
    pose: Pose | None = None  # formation frame, extrapolated to the tick
    not_ready: tuple[NotReady, ...] = ()
    last_heartbeat_s: float = -math.inf  # receipt time
    position_rx_s: float = -math.inf  # receipt time of the latest position
    recent_status_text: str | None = None  # the latest STATUSTEXT of the last STATUS_TEXT_RECENT_S
    latency_s: float | None = None  # measured round trip of its link: telemetry age + setpoint delay
    # Its autopilot is landing or returning it (ArduPilot LAND, RTL, SMART_RTL, AUTO_RTL; PX4
    # AUTO.LAND, AUTO.RTL, AUTO.PRECLAND): a failsafe's, a pilot's or another station's decision.
    in_landing_mode: bool = False
    # The acceleration of an estimated pose (m/s² NED; an external leader's, formation.leader_estimate):
    # None where the shell reports position and velocity only.
    accel_ned_m_s2: tuple[float, float, float] | None = None

    @property
    def is_down(self) -> bool:
        """On the ground (``is_down``, the one definition)."""
        return is_down(self.armed, self.landed_state)


def is_down(armed: bool, landed_state: LandedState | None) -> bool:
    """On the ground: disarmed, or the autopilot says so (EXTENDED_SYS_STATE ON_GROUND). THE definition
    of "airborne" (its negation) for the mission, the station's bus and the TUI."""
    return (not armed) or landed_state is LandedState.ON_GROUND


@dataclass(frozen=True)
class FleetObs:
    """Every configured vehicle's observation (by sysid), and whether the formation frame is known."""

    vehicles: Mapping[int, VehicleObs]
    frame_known: bool = True
    heartbeat_timeout_s: float = 3.5  # the link's comm-lost time (for messages)

    def __getitem__(self, sysid: int) -> VehicleObs:
        v = self.vehicles.get(sysid)
        return v if v is not None else VehicleObs(sysid)

    def __iter__(self) -> Iterator[VehicleObs]:
        return iter(self.vehicles.values())
