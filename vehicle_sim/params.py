"""The vehicle's parameter table, with ArduPilot names where ArduPilot has them.

Values are kept as Python floats/ints; on the wire ArduPilot encodes every parameter as a
C-cast float (PARAM_VALUE.param_value = float(value)) with the parameter's declared type, and
so do we. ``ParamStore.set`` applies at once: the vehicle reads gains and limits from the store
every control step (through ``ParamStore.version`` it rebuilds only what changed).

Gains named PSC_*/ATC_* follow ArduPilot's names but carry the seed paper's meaning:
- PSC_POSXY_P, PSC_VELXY_P, PSC_POSXY_I are kp, kd, ki of eq. (10) for the horizontal axes
  (a_d = a_T + kd (v_T − v) + kp (r_T − r) + ki ∫(r_T − r)), units 1/s², 1/s, 1/s³;
  PSC_POSZ_P, PSC_VELZ_P, PSC_POSZ_I the same for the vertical axis.
- ATC_ANG_RLL_P and ATC_RAT_RLL_P are kp,φ (N·m/rad) and kd,φ (N·m·s/rad) of eq. (7);
  likewise PIT (eq. 8) and YAW (eq. 9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

INT8, INT16, INT32, REAL32 = (mavlink2.MAV_PARAM_TYPE_INT8, mavlink2.MAV_PARAM_TYPE_INT16,
                              mavlink2.MAV_PARAM_TYPE_INT32, mavlink2.MAV_PARAM_TYPE_REAL32)


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One parameter: name (≤ 16 chars), default, MAV_PARAM_TYPE, range, read-only flag, doc."""

    name: str
    default: float
    ptype: int
    lo: float
    hi: float
    doc: str
    readonly: bool = False


def _p(name: str, default: float, ptype: int, lo: float, hi: float, doc: str, readonly: bool = False) -> ParamDef:
    return ParamDef(name, default, ptype, lo, hi, doc, readonly)


def _stream_params() -> list[ParamDef]:
    # Stream rates per channel (Hz), as ArduPilot's SRn_*. Channel 0 is the configured ground
    # station output(s); peers that talk to us later get channels 1–3 in order of arrival.
    # Unlike ArduPilot (all 0) channel 0 streams by default, so a plain pymavlink client sees
    # telemetry without asking; QGC, MAVProxy and our gcs request their own rates anyway.
    defaults0 = {"RAW_SENS": 0, "EXT_STAT": 2, "RC_CHAN": 0, "POSITION": 4, "EXTRA1": 4,
                 "EXTRA2": 4, "EXTRA3": 2, "PARAMS": 0, "ADSB": 0}
    out = []
    for n in range(4):
        for group, d0 in defaults0.items():
            out.append(_p(f"SR{n}_{group}", d0 if n == 0 else 0, INT16, 0, 50,
                          f"Stream rate of group {group} on channel {n}, Hz"))
    return out


PARAM_DEFS: tuple[ParamDef, ...] = (
    _p("MAV_SYSID", 1, INT16, 1, 250, "This vehicle's MAVLink system id (set by --sysid)", readonly=True),
    _p("MAV_GCS_SYSID", 255, INT16, 1, 255, "System id of the ground station watched by the GCS failsafe"),
    _p("FRAME_CLASS", 1, INT8, 1, 1, "Frame class: 1 = Quad", readonly=True),
    _p("FRAME_TYPE", 0, INT8, 0, 0, "Frame type: 0 = Plus", readonly=True),
    _p("ARMING_CHECK", 1, INT32, 0, 1, "1: run pre-arm checks; 0: skip them"),
    _p("GUID_TIMEOUT", 3.0, REAL32, 0.1, 5.0, "Guided velocity/accel setpoint timeout, s"),
    _p("FS_GCS_ENABLE", 0, INT8, 0, 7,
       "GCS failsafe: 0 off, 1/2/3/6 RTL, 4/5 LAND (ArduCopter's options, SmartRTL as RTL)"),
    _p("FS_GCS_TIMEOUT", 5.0, REAL32, 2.0, 120.0, "GCS heartbeat loss before the failsafe, s"),
    _p("DISARM_DELAY", 10, INT8, 0, 127, "Auto-disarm after this long landed and armed, s (0 = never)"),
    _p("ANGLE_MAX", 3000, INT16, 1000, 8000, "Maximum lean angle, cdeg"),
    # ArduCopter 4.7 limits position targets (LOITER, RTL, GUIDED positions) to WPNAV_SPEED, not a GUIDED
    # velocity target: with WPNAV_SPEED 200 a 6 m/s GUIDED velocity flies at 6.0 m/s (measured on its SITL).
    _p("WPNAV_SPEED", 1000.0, REAL32, 20.0, 2000.0,
       "Maximum horizontal speed to a position target (auto, RTL, guided positions), cm/s"),
    _p("WPNAV_SPEED_UP", 250.0, REAL32, 10.0, 1000.0, "Maximum climb rate, cm/s"),
    _p("WPNAV_SPEED_DN", 150.0, REAL32, 10.0, 500.0, "Maximum descent rate, cm/s"),
    _p("WPNAV_ACCEL", 250.0, REAL32, 50.0, 1000.0, "Horizontal acceleration limit, cm/s²"),
    _p("WPNAV_RADIUS", 200.0, REAL32, 5.0, 1000.0, "Waypoint radius: reached within it, corners rounded from it, cm"),
    _p("LOIT_SPEED", 1250.0, REAL32, 20.0, 3500.0, "LOITER: the pilot's top horizontal speed, cm/s"),
    _p("LOIT_ACC_MAX", 500.0, REAL32, 100.0, 981.0, "LOITER: the pilot's horizontal acceleration, cm/s²"),
    _p("PILOT_SPEED_UP", 250.0, REAL32, 50.0, 500.0, "The pilot's top climb rate, cm/s"),
    _p("PILOT_SPEED_DN", 0.0, REAL32, 0.0, 500.0, "The pilot's top descent rate, cm/s (0: PILOT_SPEED_UP)"),
    _p("PILOT_Y_RATE", 202.5, REAL32, 1.0, 500.0, "The pilot's top yaw rate, deg/s"),
    _p("THR_DZ", 100, INT16, 0, 300, "Throttle dead zone around mid-stick (0..1000 scale)"),
    _p("RC_OVERRIDE_TIME", 3.0, REAL32, -1.0, 120.0, "An RC override lapses after this long un-renewed, s (-1: never)"),
    _p("MIS_RESTART", 0, INT8, 0, 1, "AUTO entered again: 0 resume the mission, 1 restart it"),
    _p("WPNAV_ACCEL_Z", 100.0, REAL32, 50.0, 500.0, "Vertical acceleration limit, cm/s²"),
    _p("LAND_SPEED", 50, INT16, 30, 200, "Final descent rate in LAND, cm/s"),
    _p("LAND_ALT_LOW", 1000, INT16, 100, 10000, "Below this altitude LAND slows to LAND_SPEED, cm"),
    _p("RTL_ALT", 1500, INT32, 200, 300000, "RTL return altitude, cm above home"),
    _p("RTL_SPEED", 0.0, REAL32, 0.0, 2000.0, "RTL horizontal speed, cm/s (0 = WPNAV_SPEED)"),
    _p("RTL_LOIT_TIME", 5000, INT32, 0, 60000, "Loiter above home before the final descent, ms"),
    _p("FOLL_ENABLE", 0, INT8, 0, 1, "Follow mode enable"),
    _p("FOLL_SYSID", 0, INT16, 0, 255, "Follow target's sysid (0 = first heard)"),
    _p("FOLL_DIST_MAX", 100.0, REAL32, 1.0, 1000.0, "Follow: target farther than this is ignored, m"),
    _p("FOLL_OFS_TYPE", 0, INT8, 0, 1, "Follow offsets: 0 NED, 1 relative to the leader's heading"),
    _p("FOLL_OFS_X", 0.0, REAL32, -100.0, 100.0, "Follow offset north/forward, m"),
    _p("FOLL_OFS_Y", 0.0, REAL32, -100.0, 100.0, "Follow offset east/right, m"),
    _p("FOLL_OFS_Z", 0.0, REAL32, -100.0, 100.0, "Follow offset down, m"),
    _p("FOLL_YAW_BEHAVE", 1, INT8, 0, 3, "Follow yaw: 0 none, 1 face leader, 2 same as leader, 3 flight dir"),
    _p("FOLL_POS_P", 0.1, REAL32, 0.01, 1.0, "Follow position gain"),
    _p("FOLL_ALT_TYPE", 1, INT8, 0, 1, "Follow altitude: 0 absolute, 1 relative"),
    # Position/velocity PID, eq. (10).
    _p("PSC_POSXY_P", 2.0, REAL32, 0.0, 50.0, "Horizontal kp of eq. 10, 1/s²"),
    _p("PSC_VELXY_P", 2.8, REAL32, 0.0, 50.0, "Horizontal kd of eq. 10, 1/s"),
    _p("PSC_POSXY_I", 0.1, REAL32, 0.0, 10.0, "Horizontal ki of eq. 10, 1/s³"),
    _p("PSC_POSXY_IMAX", 100.0, REAL32, 0.0, 500.0, "Horizontal integrator limit (as accel), cm/s²"),
    _p("PSC_POSZ_P", 4.0, REAL32, 0.0, 50.0, "Vertical kp of eq. 10, 1/s²"),
    _p("PSC_VELZ_P", 4.0, REAL32, 0.0, 50.0, "Vertical kd of eq. 10, 1/s"),
    _p("PSC_POSZ_I", 0.5, REAL32, 0.0, 10.0, "Vertical ki of eq. 10, 1/s³"),
    _p("PSC_POSZ_IMAX", 200.0, REAL32, 0.0, 800.0, "Vertical integrator limit (as accel), cm/s²"),
    _p("PSC_JERK_XY", 5.0, REAL32, 1.0, 50.0, "Horizontal jerk limit of the velocity reference, m/s³"),
    _p("PSC_JERK_Z", 5.0, REAL32, 1.0, 50.0, "Vertical jerk limit of the velocity reference, m/s³"),
    _p("PSC_LEASH_XY", 2.0, REAL32, 0.1, 20.0, "Max horizontal distance of the reference ahead of the vehicle, m"),
    # Attitude PD, eqs (7)-(9).
    _p("ATC_ANG_RLL_P", 11.5, REAL32, 0.0, 100.0, "Roll kp,φ of eq. 7, N·m/rad"),
    _p("ATC_RAT_RLL_P", 1.8, REAL32, 0.0, 20.0, "Roll kd,φ of eq. 7, N·m·s/rad"),
    _p("ATC_ANG_PIT_P", 11.5, REAL32, 0.0, 100.0, "Pitch kp,θ of eq. 8, N·m/rad"),
    _p("ATC_RAT_PIT_P", 1.8, REAL32, 0.0, 20.0, "Pitch kd,θ of eq. 8, N·m·s/rad"),
    _p("ATC_ANG_YAW_P", 1.9, REAL32, 0.0, 50.0, "Yaw kp,ψ of eq. 9, N·m/rad"),
    _p("ATC_RAT_YAW_P", 0.55, REAL32, 0.0, 10.0, "Yaw kd,ψ of eq. 9, N·m·s/rad"),
    _p("ATC_ACCEL_RP_MAX", 25000.0, REAL32, 1000.0, 180000.0, "Roll/pitch angular acceleration limit, cdeg/s²"),
    _p("ATC_RATE_RP_MAX", 120.0, REAL32, 10.0, 720.0, "Roll/pitch rate limit of the shaped attitude, deg/s"),
    _p("ATC_RATE_Y_MAX", 90.0, REAL32, 5.0, 720.0, "Maximum yaw rate, deg/s"),
    # Battery.
    _p("BATT_CAPACITY", 2200, INT32, 100, 100000, "Battery capacity, mAh"),
    _p("BATT_ARM_VOLT", 10.5, REAL32, 0.0, 100.0, "Minimum voltage to arm, V (0 = no check)"),
    _p("BATT_LOW_VOLT", 10.5, REAL32, 0.0, 100.0, "Low-battery warning voltage, V"),
    # Simulation knobs (SITL style). Noise and wind are off by default.
    _p("SIM_SPEEDUP", 1.0, REAL32, 0.01, 1000.0, "Sim time / wall time (set by --speedup)", readonly=True),
    _p("SIM_RATE_HZ", 400, INT16, 400, 2000, "Physics integration rate, Hz", readonly=True),
    _p("SCHED_LOOP_RATE", 100, INT16, 50, 400,
       "Autopilot main-loop rate, Hz (physics always runs at SIM_RATE_HZ; the rotor command is held between "
       "control steps)", readonly=True),
    _p("SIM_EKF_WARMUP_S", 2.0, REAL32, 0.0, 120.0,
       "Start-up: sim s from boot to the EKF position estimate; the earlier stages (attitude, GPS fix, EKF "
       "origin + home, pre-arm checks) at ArduCopter's proportions (41.6 = ArduCopter 4.7 SITL, as measured)"),
    _p("SIM_POS_NOISE", 0.0, REAL32, 0.0, 10.0, "Position noise σ on estimate and telemetry, m (held at 10 Hz)"),
    _p("SIM_VEL_NOISE", 0.0, REAL32, 0.0, 5.0, "Velocity noise σ, m/s (held at 10 Hz)"),
    _p("SIM_ATT_NOISE", 0.0, REAL32, 0.0, 0.2, "Attitude noise σ, rad (per control step)"),
    _p("SIM_WIND_SPD", 0.0, REAL32, 0.0, 40.0, "Mean wind speed, m/s"),
    # Defaults as real ArduCopter SITL's (4.7: SIM_WIND_DIR 180, SIM_WIND_TC 5; its SIM_WIND_T is the
    # wind's altitude profile type, which this model does not have).
    _p("SIM_WIND_DIR", 180.0, REAL32, 0.0, 360.0, "Direction the wind blows from, deg (0 = from north)"),
    _p("SIM_WIND_TURB", 0.0, REAL32, 0.0, 10.0, "Gust σ per horizontal axis, m/s"),
    _p("SIM_WIND_TC", 5.0, REAL32, 0.1, 60.0, "Gust correlation time (turbulence time constant), s"),
    _p("SIM_SPEED_MAX", 0.0, REAL32, 0.0, 50.0,
       "The airframe's top horizontal speed, m/s (0 = none): no mode flies it faster, whatever it is asked "
       "(a slower airframe; real ArduCopter clamps no GUIDED velocity target)"),
    # GPS position bias (vehicle_sim.gpsbias), off by default. ArduPilot SITL's names and units where
    # it has them (SIM_GPS.cpp): GLTCH_X/Y in degrees of latitude/longitude, the altitude ones in m.
    _p("SIM_GPS1_GLTCH_X", 0.0, REAL32, -1.0, 1.0, "GPS glitch offset added to the latitude, deg"),
    _p("SIM_GPS1_GLTCH_Y", 0.0, REAL32, -1.0, 1.0, "GPS glitch offset added to the longitude, deg"),
    _p("SIM_GPS1_GLTCH_Z", 0.0, REAL32, -1000.0, 1000.0, "GPS glitch offset added to the altitude, m"),
    _p("SIM_GPS1_ALT_OFS", 0.0, REAL32, -1000.0, 1000.0, "GPS altitude offset, m"),
    _p("SIM_GPS1_NOISE", 0.0, REAL32, 0.0, 100.0, "Amplitude of the GPS altitude error sin(0.5 t), m"),
    _p("SIM_GPS1_DRFTALT", 0.0, REAL32, 0.0, 100.0, "Amplitude of the GPS altitude drift sin(0.02 t), m"),
    _p("SIM_GPS_BIAS_H", 0.0, REAL32, 0.0, 100.0,
       "σ of the wandering GPS bias per horizontal axis (Gauss-Markov, seeded per vehicle), m"),
    _p("SIM_GPS_BIAS_V", 0.0, REAL32, 0.0, 100.0, "σ of the wandering GPS bias, vertical, m"),
    _p("SIM_GPS_BIAS_T", 300.0, REAL32, 1.0, 100000.0, "Time constant of the wandering GPS bias, s"),
    _p("SIM_BATT_VOLTAGE", 12.6, REAL32, 1.0, 60.0, "Full-charge battery voltage, V (3S)"),
    _p("SIM_BATT_RES", 0.02, REAL32, 0.0, 1.0, "Battery internal resistance, ohm"),
    *_stream_params(),
)

# Older names still answered by name (ArduPilot 4.7 renamed the SYSID ones).
# SIM_GPS_LOCK_S is this simulator's former name of SIM_EKF_WARMUP_S (GPS lock = position, then).
ALIASES = {"SYSID_THISMAV": "MAV_SYSID", "SYSID_MYGCS": "MAV_GCS_SYSID", "SIM_GPS_LOCK_S": "SIM_EKF_WARMUP_S"}


class ParamStore:
    """Ordered parameter values with ArduPilot's set semantics.

    ``index`` order is the table order and stable for the life of the process. ``version``
    increments on every change so readers can cache derived values. ``defs`` and ``aliases``
    are the table (default: ArduCopter's, above; the PX4 personality has its own,
    :mod:`vehicle_sim.px4.params`).
    """

    def __init__(self, overrides: dict[str, float] | None = None, *,
                 defs: tuple[ParamDef, ...] = PARAM_DEFS, aliases: dict[str, str] | None = None) -> None:
        self._defs = {d.name: d for d in defs}
        self._names = [d.name for d in defs]
        self._values: dict[str, float] = {d.name: d.default for d in defs}
        self._aliases = ALIASES if aliases is None else aliases
        self.version = 0
        for name, value in (overrides or {}).items():
            self.force(name, value)

    @property
    def values(self) -> dict[str, float]:
        """Canonical name → value; for hot loops (read it, never write it)."""
        return self._values

    def __len__(self) -> int:
        return len(self._names)

    def __getitem__(self, name: str) -> float:
        return self._values[self._aliases.get(name, name)]

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and self._aliases.get(name, name) in self._values

    def names(self) -> list[str]:
        return list(self._names)

    def definition(self, name: str) -> ParamDef:
        return self._defs[self._aliases.get(name, name)]

    def index_of(self, name: str) -> int:
        return self._names.index(self._aliases.get(name, name))

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def set(self, name: str, value: float) -> bool:
        """PARAM_SET semantics: False (and no change) for unknown names, NaN/Inf and read-only.

        Values are clamped into the parameter's range and rounded for integer types, as the
        float-on-the-wire encoding requires.
        """
        name = self._aliases.get(name, name)
        d = self._defs.get(name)
        if d is None or d.readonly or not math.isfinite(value):
            return False
        self._store(d, value)
        return True

    def force(self, name: str, value: float) -> None:
        """Set any parameter, read-only included (start-up configuration). KeyError if unknown,
        ValueError if out of range or not finite."""
        name = self._aliases.get(name, name)
        d = self._defs[name]
        if not math.isfinite(value) or not d.lo <= value <= d.hi:
            raise ValueError(f"{name} = {value} is outside [{d.lo:g}, {d.hi:g}]")
        self._store(d, value)

    def _store(self, d: ParamDef, value: float) -> None:
        v = min(max(float(value), d.lo), d.hi)
        if d.ptype != REAL32:
            v = float(round(v))
        if self._values[d.name] != v:
            self._values[d.name] = v
            self.version += 1
