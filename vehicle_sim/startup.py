"""Start-up as ArduCopter does it: boot, EKF attitude, GPS, EKF origin + home, position estimate.

Pure: a table of stages and their times, no IO and no clock. One parameter sets the pace:
``SIM_EKF_WARMUP_S`` is the sim time from boot to the position estimate ("EKF3 IMU0 is using
GPS"); every earlier stage happens at the same fraction of it as on ArduCopter 4.7 SITL
(measured: 41.6 s to the position estimate, ``REALISTIC_WARMUP_S``). The default (2 s) keeps the
order and the proportions, scaled.

Measured on ArduCopter 4.7 SITL (two IMUs, so two EKF3 cores announce themselves), s after boot:

====== ===================================================================================
  1.9  "Barometer 1 calibration complete", "Barometer 2 calibration complete"
  2.5  "ArduPilot Ready", "AHRS: DCM active"
  3.1  HEARTBEAT system_status BOOT → STANDBY
  4.5  "EKF3 IMU0 initialised", "EKF3 IMU1 initialised", "AHRS: EKF3 active"
  5.8  "EKF3 IMU0 tilt alignment complete" (and IMU1)
  5.9  "EKF3 IMU0 MAG0 initial yaw alignment complete" (and IMU1): EKF_STATUS_REPORT flags
       0x0400 (UNINITIALIZED) → 0x00a7 (ATTITUDE, VELOCITY_HORIZ/VERT, POS_VERT_ABS,
       CONST_POS_MODE)
  9.8  "GPS 1: probing for u-blox at 230400 baud", "GPS 1: detected u-blox"
 10.0  GPS 3D fix, 10 satellites
 20.0  "EKF3 IMU0 origin set", "Field Elevation Set: 584m", "EKF3 IMU1 origin set"; the first
       HOME_POSITION and GPS_GLOBAL_ORIGIN (and GLOBAL_POSITION_INT stops reporting 0, 0)
 24.1  pre-arm checks pass (SYS_STATUS pre-arm bit healthy; until then "Gyros inconsistent")
 41.6  "EKF3 IMU0 is using GPS" (and IMU1): flags 0x033f (absolute horizontal position, no
       longer in constant-position mode); arming in GUIDED/LOITER/BRAKE is now allowed
====== ===================================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

REALISTIC_WARMUP_S = 41.6   # ArduCopter 4.7 SITL, measured: boot to "EKF3 IMU0 is using GPS"
DEFAULT_WARMUP_S = 2.0      # SIM_EKF_WARMUP_S default: the README's main command stays quick

M = mavlink2
EKF_UNINITIALIZED: int = M.EKF_UNINITIALIZED                                # 0x0400
EKF_ATTITUDE_ONLY: int = (M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_VELOCITY_VERT | M.EKF_POS_VERT_ABS
                     | M.EKF_CONST_POS_MODE)                                # 0x00a7
EKF_POSITION: int = (M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_VELOCITY_VERT | M.EKF_POS_HORIZ_REL
                | M.EKF_POS_HORIZ_ABS | M.EKF_POS_VERT_ABS | M.EKF_PRED_POS_HORIZ_REL
                | M.EKF_PRED_POS_HORIZ_ABS)                                 # 0x033f


class Stage(IntEnum):
    """What the vehicle has reached, in ArduCopter's order."""

    POWER_ON = 0
    BOOTED = 1          # HEARTBEAT STANDBY (BOOT before)
    EKF_STARTED = 2     # EKF3 initialised, AHRS: EKF3 active (flags still UNINITIALIZED)
    ATTITUDE = 3        # tilt and yaw alignment complete: flags 0x00a7
    GPS_DETECTED = 4
    GPS_FIX = 5         # 3D fix
    ORIGIN = 6          # EKF origin and home set: HOME_POSITION, GPS_GLOBAL_ORIGIN
    CHECKS_PASS = 7     # pre-arm checks pass (modes that do not need a position)
    POSITION = 8        # "EKF3 IMU0 is using GPS": flags 0x033f


@dataclass(frozen=True, slots=True)
class Event:
    """At ``fraction`` × SIM_EKF_WARMUP_S: ``stage`` is reached and ``texts`` (INFO) are sent."""

    fraction: float
    stage: Stage
    texts: tuple[str, ...] = ()


def _f(measured_s: float) -> float:
    return measured_s / REALISTIC_WARMUP_S


# "{alt}" is the home altitude in whole metres (ArduPilot's "Field Elevation Set: %dm").
EVENTS: tuple[Event, ...] = (
    Event(_f(1.93), Stage.POWER_ON, ("Barometer 1 calibration complete", "Barometer 2 calibration complete")),
    Event(_f(2.46), Stage.POWER_ON, ("ArduPilot Ready", "AHRS: DCM active")),
    Event(_f(3.05), Stage.BOOTED),
    Event(_f(4.46), Stage.EKF_STARTED, ("EKF3 IMU0 initialised", "EKF3 IMU1 initialised", "AHRS: EKF3 active")),
    Event(_f(5.81), Stage.EKF_STARTED, ("EKF3 IMU0 tilt alignment complete", "EKF3 IMU1 tilt alignment complete")),
    Event(_f(5.91), Stage.ATTITUDE, ("EKF3 IMU0 MAG0 initial yaw alignment complete",
                                     "EKF3 IMU1 MAG0 initial yaw alignment complete")),
    Event(_f(9.82), Stage.ATTITUDE, ("GPS 1: probing for u-blox at 230400 baud",)),
    Event(_f(9.84), Stage.GPS_DETECTED, ("GPS 1: detected u-blox",)),
    Event(_f(10.0), Stage.GPS_FIX),
    Event(_f(20.03), Stage.ORIGIN, ("EKF3 IMU0 origin set", "Field Elevation Set: {alt}m")),
    Event(_f(20.22), Stage.ORIGIN, ("EKF3 IMU1 origin set",)),
    Event(_f(24.1), Stage.CHECKS_PASS),
    Event(1.0, Stage.POSITION, ("EKF3 IMU0 is using GPS", "EKF3 IMU1 is using GPS")),
)


def event_time_s(event: Event, warmup_s: float) -> float:
    """Sim time of ``event`` for SIM_EKF_WARMUP_S = ``warmup_s``; the last one is exactly it."""
    return warmup_s if event.fraction >= 1.0 else event.fraction * warmup_s


def stage_times_s(warmup_s: float) -> dict[Stage, float]:
    """When each stage is reached (sim s after boot)."""
    out: dict[Stage, float] = {Stage.POWER_ON: 0.0}
    for e in EVENTS:
        out.setdefault(e.stage, event_time_s(e, warmup_s))
    return out


def stage_at(now_s: float, warmup_s: float) -> Stage:
    """The stage reached at sim time ``now_s`` (stateless: a changed SIM_EKF_WARMUP_S applies)."""
    if now_s >= warmup_s:
        return Stage.POSITION
    stage = Stage.POWER_ON
    for e in EVENTS:
        if now_s < event_time_s(e, warmup_s):
            break
        stage = e.stage
    return stage


def due(next_index: int, now_s: float, warmup_s: float, home_alt_m: float) -> tuple[int, list[str]]:
    """The events from ``next_index`` on that are due at ``now_s``: (the next index, their texts)."""
    texts: list[str] = []
    while next_index < len(EVENTS) and now_s >= event_time_s(EVENTS[next_index], warmup_s):
        texts.extend(t.format(alt=round(home_alt_m)) for t in EVENTS[next_index].texts)
        next_index += 1
    return next_index, texts


def ekf_flags(stage: Stage) -> int:
    """EKF_STATUS_REPORT.flags as ArduCopter reports them at ``stage``."""
    if stage >= Stage.POSITION:
        return EKF_POSITION
    if stage >= Stage.ATTITUDE:
        return EKF_ATTITUDE_ONLY
    return EKF_UNINITIALIZED
