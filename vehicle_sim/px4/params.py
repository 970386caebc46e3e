"""The PX4 personality's parameter table: PX4's names, types and defaults for what it models.

Only INT32 and REAL32, as PX4. Three kinds of entries:
- PX4 behaviour parameters read by :class:`~vehicle_sim.px4.vehicle.Px4Vehicle` (COM_*, NAV_*,
  MIS_TAKEOFF_ALT; defaults from PX4's ``commander_params.c``, ``navigator/*_params.c``);
- PX4 limits that map onto the airframe's cascade (``LINKS``: MPC_* and RTL_*, PX4's defaults and
  units, written through to the ArduCopter-named parameter the cascade reads, scaled);
- the simulator's own SIM_* knobs (as PX4 SITL has SIH_*), shared with the ArduPilot table except
  SIM_EKF_WARMUP_S, which here paces PX4's start-up (:mod:`vehicle_sim.px4.startup`).

The cascade's gains (the seed paper's PSC_*/ATC_*) have no PX4 names and are not exposed; the
ArduPilot-only ones (FS_GCS_ENABLE, GUID_TIMEOUT, DISARM_DELAY, SRn_*, ...) do not exist here.
"""

from __future__ import annotations

import math
from dataclasses import replace

from vehicle_sim import gpsbias
from vehicle_sim import params as ap_params
from vehicle_sim.params import INT32, REAL32, ParamDef, ParamStore
from vehicle_sim.px4.startup import REALISTIC_READY_S


def _p(name: str, default: float, ptype: int, lo: float, hi: float, doc: str, readonly: bool = False) -> ParamDef:
    return ParamDef(name, default, ptype, lo, hi, doc, readonly)


_AP = {d.name: d for d in ap_params.PARAM_DEFS}
SHARED_SIM = ("SIM_SPEEDUP", "SIM_RATE_HZ", "SIM_POS_NOISE", "SIM_VEL_NOISE", "SIM_ATT_NOISE", "SIM_WIND_SPD",
              "SIM_WIND_DIR", "SIM_WIND_TURB", "SIM_WIND_TC", "SIM_SPEED_MAX", "SIM_BATT_VOLTAGE", "SIM_BATT_RES",
              *gpsbias.NAMES, "SIM_GPS_BIAS_T")

PX4_DEFS: tuple[ParamDef, ...] = (
    _p("MAV_SYS_ID", 1, INT32, 1, 250, "This vehicle's MAVLink system id (set by --sysid)", readonly=True),
    _p("MAV_COMP_ID", 1, INT32, 1, 1, "MAVLink component id of the autopilot", readonly=True),
    _p("MAV_TYPE", 2, INT32, 2, 2, "MAV_TYPE: 2 = quadrotor", readonly=True),
    _p("SYS_AUTOSTART", 10040, INT32, 10040, 10040, "Airframe: 10040 = SIH quadrotor X (as PX4 SITL)",
       readonly=True),
    _p("COM_OF_LOSS_T", 1.0, REAL32, 0.0, 60.0,
       "Offboard loss timeout, s: no setpoint for this long and OFFBOARD is not available (failsafe)"),
    _p("COM_OBL_RC_ACT", 0, INT32, 0, 7,
       "Offboard loss action: 0 Position, 1 Altitude, 2 Stabilized (all: NAV_RCL_ACT without RC), 3 Return, "
       "4 Land, 5 Hold, 6 Terminate, 7 Disarm"),
    _p("NAV_RCL_ACT", 2, INT32, 1, 6, "Manual control loss action (used for offboard loss without RC): 1 Hold, "
       "2 Return, 3 Land, 5 Terminate, 6 Disarm"),
    _p("COM_FAIL_ACT_T", 5.0, REAL32, 0.0, 25.0,
       "Hold this long before a failsafe's Return/Land so that the pilot can take over, s (no RC here: never)"),
    _p("NAV_DLL_ACT", 0, INT32, 0, 6, "GCS connection loss action: 0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, "
       "6 Disarm"),
    _p("COM_DL_LOSS_T", 10, INT32, 5, 300, "GCS connection loss timeout (no GCS HEARTBEAT), s"),
    _p("COM_DISARM_LAND", 2.0, REAL32, -1.0, 20.0, "Auto-disarm this long after landing, s (< 0: never)"),
    _p("COM_DISARM_PRFLT", 10.0, REAL32, -1.0, 20.0, "No takeoff this long after arming, s (< 0: never)"),
    _p("COM_ARM_AUTH_REQ", 0, INT32, 0, 1,
       "Arming needs an external authorizer's answer (ARM_AUTHORIZATION_REQUEST): none is simulated, so 1 "
       "refuses every arm with 'Arm auth: No response' (a refusal the pre-arm bit does not show)"),
    _p("COM_ARM_AUTH_TO", 1.0, REAL32, 0.1, 10.0,
       "Arm authorization timeout, s: each arm is answered 2 × this later, one after the other (measured)"),
    _p("COM_TAKEOFF_ACT", 0, INT32, 0, 0, "After a takeoff: 0 Hold (missions are not simulated)"),
    _p("MIS_TAKEOFF_ALT", 2.5, REAL32, 0.0, 10000.0, "Takeoff altitude above home when NAV_TAKEOFF param7 is NaN, m"),
    # Read by the offboard position loop (vehicle_sim.px4.offboard): PX4's defaults and ranges.
    _p("MPC_XY_P", 0.95, REAL32, 0.0, 2.0, "Horizontal position P gain around an offboard velocity, 1/s"),
    _p("MPC_Z_P", 1.0, REAL32, 0.1, 1.5, "Vertical position P gain around an offboard velocity, 1/s"),
    _p("MPC_XY_VEL_MAX", 12.0, REAL32, 0.2, 20.0, "Maximum horizontal velocity, m/s"),
    _p("MPC_Z_VEL_MAX_UP", 3.0, REAL32, 0.5, 8.0, "Maximum ascent velocity, m/s"),
    _p("MPC_Z_VEL_MAX_DN", 1.5, REAL32, 0.5, 4.0, "Maximum descent velocity, m/s"),
    _p("MPC_ACC_HOR", 3.0, REAL32, 2.0, 10.0, "Horizontal acceleration limit (auto and offboard), m/s²"),
    # PX4's default is 45°; this airframe's cascade is tuned at 30° (ANGLE_MAX 3000): at 45° the
    # paper's 7 m form-up limit-cycles (tried: followers 9-12 m off). 30 here, a deviation on purpose.
    _p("MPC_TILTMAX_AIR", 30.0, REAL32, 20.0, 80.0, "Maximum tilt in the air, deg (PX4's default: 45)"),
    _p("MPC_LAND_SPEED", 0.7, REAL32, 0.3, 2.0, "Landing descent speed below MPC_LAND_ALT2, m/s"),
    _p("MPC_LAND_ALT2", 5.0, REAL32, 1.0, 100.0, "Below this height the landing descends at MPC_LAND_SPEED, m"),
    _p("RTL_RETURN_ALT", 60.0, REAL32, 2.0, 3000.0, "Return altitude above home, m"),
    _p("RTL_LAND_DELAY", 0.0, REAL32, 0.0, 60.0, "Hover above home before landing in Return, s"),
    _p("RTL_MIN_DIST", 10.0, REAL32, 0.5, 100.0, "Return: within this of home the return altitude follows the cone, m"),
    _p("RTL_CONE_ANG", 45, INT32, 0, 90, "Return: altitude cone half-angle, deg (0: RTL_RETURN_ALT)"),
    _p("NAV_ACC_RAD", 10.0, REAL32, 0.05, 200.0, "Acceptance radius (Return closer: at 2 × distance), m"),
    _p("SIM_EKF_WARMUP_S", REALISTIC_READY_S, REAL32, 0.0, 120.0,
       "Start-up: sim s from boot to ready to arm (HEARTBEAT STANDBY, pre-arm bit); the earlier stages "
       f"(MAVLink up, home, position) at PX4 SIH's proportions ({REALISTIC_READY_S:g} = PX4 SITL, as measured)"),
    *(replace(_AP[n], ptype=REAL32 if _AP[n].ptype == REAL32 else INT32) for n in SHARED_SIM),  # PX4: 2 types
)

# PX4 name → (the cascade's ArduCopter-named parameter, scale from PX4's unit to it).
LINKS: dict[str, tuple[str, float]] = {
    "MPC_XY_VEL_MAX": ("WPNAV_SPEED", 100.0),
    "MPC_Z_VEL_MAX_UP": ("WPNAV_SPEED_UP", 100.0),
    "MPC_Z_VEL_MAX_DN": ("WPNAV_SPEED_DN", 100.0),
    "MPC_ACC_HOR": ("WPNAV_ACCEL", 100.0),
    "MPC_TILTMAX_AIR": ("ANGLE_MAX", 100.0),
    "MPC_LAND_SPEED": ("LAND_SPEED", 100.0),
    "MPC_LAND_ALT2": ("LAND_ALT_LOW", 100.0),
    "RTL_RETURN_ALT": ("RTL_ALT", 100.0),
    "RTL_LAND_DELAY": ("RTL_LOIT_TIME", 1000.0),
    **{n: (n, 1.0) for n in SHARED_SIM},
}

# The cascade's parameters the personality pins: PX4's own rules replace ArduCopter's.
INNER_FIXED: dict[str, float] = {
    "SIM_EKF_WARMUP_S": 0.0,   # the airframe's estimator is ready at once; PX4's start-up is modelled outside
    "ARMING_CHECK": 0,         # PX4's checks, not ArduCopter's
    "DISARM_DELAY": 0,         # COM_DISARM_LAND / COM_DISARM_PRFLT instead
    "FS_GCS_ENABLE": 0,        # NAV_DLL_ACT instead
    "GUID_TIMEOUT": 5.0,       # offboard setpoints are held (COM_OF_LOSS_T decides); 5 s is the cascade's max
    "BATT_ARM_VOLT": 0.0,
    "BATT_LOW_VOLT": 0.0,
}

SET_BY_FLAGS = ("MAV_SYS_ID", "SIM_SPEEDUP")


def px4_store(overrides: dict[str, float] | None = None) -> ParamStore:
    """A parameter store with the PX4 table (no aliases)."""
    return ParamStore(overrides, defs=PX4_DEFS, aliases={})


def inner_values(px4: ParamStore) -> dict[str, float]:
    """The cascade's (ArduCopter-named) values for the PX4 store's current values."""
    out: dict[str, float] = dict(INNER_FIXED)
    for name, (inner, scale) in LINKS.items():
        d = _AP[inner]
        out[inner] = min(max(px4[name] * scale, d.lo), d.hi)
    return out


def sync_inner(px4: ParamStore, inner: ParamStore) -> None:
    """Write the linked values through to the cascade's store (after any PX4 change)."""
    for name, value in inner_values(px4).items():
        if inner[name] != value and math.isfinite(value):
            inner.force(name, value)
