"""PX4 SIH's start-up as measured on PX4 SITL: a table of stages and their times. Pure.

``SIM_EKF_WARMUP_S`` (PX4 table) is the sim time from boot to "ready to arm"; every stage happens
at the same fraction of it as on the real thing (``REALISTIC_READY_S``, the default: PX4's own
start-up is quick). Measured here on PX4 SITL (UM-iRaL/PX4-Autopilot-2026 main 02e73e3b = PX4 main
of 2026-03, SIH quadrotor, ``PX4_SYS_AUTOSTART=10040``, s after process start):

====== ===================================================================================
  1.6  MAVLink up: the first HEARTBEAT (autopilot 12, type 2, system_status UNINIT, AUTO.LOITER
       0x03040000, base_mode 29); nothing before. HOME_POSITION is there from the first request.
       An arm now: TEMPORARILY_REJECTED, "Arming denied: Resolve system health failures first"
       (sent once a GCS HEARTBEAT has been seen: ~1.5 s after the ACK in that run)
  3.2  GPS 3D fix, position valid: GLOBAL_POSITION_INT starts, SYS_STATUS GPS present and
       XY position healthy
  4.85 pre-flight checks pass: HEARTBEAT STANDBY and the SYS_STATUS pre-arm bit (only in
       ``_health``) in the same instant; arming is accepted from here
====== ===================================================================================
(shared/reference/real-sitl.md had STANDBY ~5 s and the pre-arm bit ~7 s from an earlier run.)
"""

from __future__ import annotations

from enum import IntEnum

REALISTIC_READY_S = 4.85


class Stage(IntEnum):
    POWER_ON = 0
    MAVLINK = 1       # HEARTBEAT and the other streams start
    POSITION = 2      # GPS fix, position estimate (home is known from MAVLINK on)
    CHECKS_PASS = 3   # pre_flight_checks_pass: STANDBY, arming accepted
    READY = 4         # the SYS_STATUS pre-arm bit reads healthy (measured: with CHECKS_PASS)


_FRACTIONS: tuple[tuple[float, Stage], ...] = (
    (1.6 / REALISTIC_READY_S, Stage.MAVLINK),
    (3.2 / REALISTIC_READY_S, Stage.POSITION),
    (1.0, Stage.CHECKS_PASS),
    (1.0, Stage.READY),
)


def stage_at(now_s: float, warmup_s: float) -> Stage:
    """The stage reached at sim time ``now_s`` for SIM_EKF_WARMUP_S = ``warmup_s``."""
    stage = Stage.POWER_ON
    for fraction, s in _FRACTIONS:
        if now_s + 1e-9 < fraction * warmup_s:
            break
        stage = s
    return stage


def stage_time_s(stage: Stage, warmup_s: float) -> float:
    return next((f * warmup_s for f, s in _FRACTIONS if s == stage), 0.0)
