"""One simulated quadrotor: ArduCopter's rules (flight modes, arming, supervision, commands,
telemetry) on the main loop (:mod:`vehicle_sim.mainloop`: airframe + sensors + autopilot).

This is "the drone" without its radio: no sockets, no MAVLink framing. The MAVLink endpoint
(:mod:`vehicle_sim.endpoint`) calls the command methods below and reads ``telemetry()``; the
offline formation simulator uses it directly.

Time: ``time_s`` is sim seconds since boot; ``step()`` advances it by exactly ``dt_s``
(1 / SIM_RATE_HZ). Nothing here reads the wall clock. The checks before arming, a mode change
or a takeoff are :mod:`vehicle_sim.checks`; the land detector :mod:`vehicle_sim.land_detector`.

Command methods return a ``MAV_RESULT_*`` value (what the COMMAND_ACK must carry) and queue any
STATUSTEXT the real autopilot would send (``pop_status_texts``).

Flight-mode semantics follow ArduCopter (shared/reference/mavlink-autopilots.md §1); each mode is a
small pure unit in :mod:`vehicle_sim.flight_modes`, picked from one dispatch table here:
- STABILIZE (boot mode): no pilot is connected, so throttle is zero: motors idle.
- GUIDED: takeoff (NAV_TAKEOFF), then SET_POSITION_TARGET_LOCAL_NED targets; a velocity or
  acceleration target older than GUID_TIMEOUT is replaced by zero velocity (hover, stay in
  GUIDED); a setpoint during takeoff abandons the takeoff; setpoints outside GUIDED are dropped.
- LOITER: stop and hold position, or fly a pilot's sticks (RC_CHANNELS_OVERRIDE, MANUAL_CONTROL from
  MAV_GCS_SYSID; vehicle_sim.pilot). BRAKE: stop and hold with a higher deceleration.
- LAND: hold horizontal position, descend at WPNAV_SPEED_DN above LAND_ALT_LOW, then at
  LAND_SPEED; disarm on touchdown.
- RTL: climb to RTL_ALT (or stay higher), fly home, loiter RTL_LOIT_TIME, land, disarm.
- FOLLOW (§4.3, AP_Follow + mode_follow.cpp): needs FOLL_ENABLE = 1 and a position; the
  leader is FOLL_SYSID (0: the first sysid heard, forgotten after 10 s of silence), fed by
  ``follow_target``; its estimate is extrapolated by velocity and times out after 3 s. The
  velocity request is the leader's velocity plus FOLL_POS_P times the error to leader + offset
  (FOLL_OFS_*, NED or rotated by the leader's heading; all zero at entry: the offset at the first
  valid estimate is captured and kept until the mode is left). No valid estimate, or a leader
  beyond FOLL_DIST_MAX: hold position. Not armable (as ArduCopter).
- AUTO (ModeAuto, AP_Mission): flies the mission uploaded over the mission protocol
  (vehicle_sim.mission_runner, vehicle_sim.flight_modes.auto); MAV_CMD_MISSION_START enters it
  and auto-arms the vehicle (a NAV_TAKEOFF on the ground then lifts off). Not armable.
- Auto-disarm after DISARM_DELAY landed and armed; GCS failsafe per FS_GCS_ENABLE.
"""

from __future__ import annotations

import logging
import math
import random
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim import autopilot as ap
from vehicle_sim import checks, geodesy, gpsbias, land_detector, pilot, startup
from vehicle_sim.battery import remaining_pct
from vehicle_sim.environment import clean_estimate
from vehicle_sim.flight_modes import follow, guided, land, loiter, rtl
from vehicle_sim.flight_modes.common import Inputs
from vehicle_sim.flight_modes.follow import FollowState, LeaderEstimate
from vehicle_sim.flight_modes.guided import GuidedState
from vehicle_sim.flight_modes.rtl import RtlPhase, RtlState
from vehicle_sim.frame import FrameParams
from vehicle_sim.kernels import PURE, Kernels
from vehicle_sim.mainloop import MainLoop
from vehicle_sim.mission_runner import MissionRunner
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import GuidedCommand, Stop
from vehicle_sim.startup import Stage
from vehicle_sim.telemetry import Home, Telemetry, TrueState

logger = logging.getLogger(__name__)

ACCEPTED: int = mavlink2.MAV_RESULT_ACCEPTED
FAILED: int = mavlink2.MAV_RESULT_FAILED
SEV_CRITICAL: int = mavlink2.MAV_SEVERITY_CRITICAL
SEV_WARNING: int = mavlink2.MAV_SEVERITY_WARNING
SEV_INFO: int = mavlink2.MAV_SEVERITY_INFO
LANDED_ON_GROUND: int = mavlink2.MAV_LANDED_STATE_ON_GROUND
LANDED_TAKEOFF: int = mavlink2.MAV_LANDED_STATE_TAKEOFF
LANDED_LANDING: int = mavlink2.MAV_LANDED_STATE_LANDING
LANDED_IN_AIR: int = mavlink2.MAV_LANDED_STATE_IN_AIR
STATE_BOOT: int = mavlink2.MAV_STATE_BOOT
STATE_STANDBY: int = mavlink2.MAV_STATE_STANDBY
STATE_ACTIVE: int = mavlink2.MAV_STATE_ACTIVE
STATE_CRITICAL: int = mavlink2.MAV_STATE_CRITICAL
FIX_3D: int = mavlink2.GPS_FIX_TYPE_3D_FIX
FIX_NONE: int = mavlink2.GPS_FIX_TYPE_NO_FIX
FIX_NO_GPS: int = mavlink2.GPS_FIX_TYPE_NO_GPS

N_STARTUP_EVENTS = len(startup.EVENTS)
ORIGIN_EVENT = next(i for i, e in enumerate(startup.EVENTS) if e.stage == Stage.ORIGIN)

_tuple_new = tuple.__new__


class Vehicle(MainLoop):
    """A simulated ArduCopter-like quadrotor (see module docstring): ArduCopter's rules on the
    main loop (vehicle_sim.mainloop: physics, sensors, battery, the cascade)."""

    def __init__(self, sysid: int, home: Home | None = None, params: ParamStore | None = None,
                 seed: int = 0, frame: FrameParams | None = None, kernels: Kernels = PURE) -> None:
        """``kernels``: how the physics and autopilot run (vehicle_sim.kernels: pure Python by
        default, or compiled; the flight is the same)."""
        if not 1 <= sysid <= 250:
            raise ValueError(f"sysid {sysid} outside 1..250")
        self.sysid = sysid
        # Where the vehicle really is at boot (the local frame of ``truth``); ``home`` is what it
        # reports: the same, unless a GPS bias moves the EKF origin (``_fix_origin``).
        self.true_home = self.home = home or Home()
        params = params or ParamStore()
        params.force("MAV_SYSID", sysid)
        super().__init__(params, random.Random(f"{seed}:{sysid}"), math.radians(self.home.heading_deg), frame,
                         kernels, random.Random(f"{seed}:{sysid}:gps"))
        self.gps_constant_ned_m = gpsbias.constant_ned_m(self.params.values, self.true_home)
        self.mode = Mode.STABILIZE
        self.armed = False
        self.landed = True
        self.failsafe = False
        # ArduCopter disarms the moment LAND/RTL touches down; a personality with its own rule
        # (PX4: COM_DISARM_LAND after the land detector) turns this off and disarms itself.
        self.disarm_on_landing = True
        # ArduCopter flies a GUIDED velocity target at the speed asked (WPNAV_SPEED limits position
        # targets only); PX4 limits offboard velocity to MPC_XY_VEL_MAX: its personality sets this.
        self.guided_velocity_limited = False
        self._ground_s = 0.0
        self._landed_armed_s = 0.0
        self._gcs_heard_s: float | None = None
        self._batt_low_warned = False
        self._texts: list[tuple[int, str]] = []
        self._startup_next = 0    # index of the next start-up event to announce (vehicle_sim.startup)
        # Flight-mode states (vehicle_sim.flight_modes): each mode's unit returns its new state.
        self._takeoff_d_m: float | None = None     # a user takeoff's target height (NED d); None: none
        self._guided = GuidedState()
        self._rtl = RtlState()
        self._follow = FollowState()
        self.missions = MissionRunner(self.home, self._say)
        self.pilot = pilot.Pilot(self.params, lambda: self.time_s)
        # What each mode asks of the autopilot (armed, flying or taking off); STABILIZE: nothing.
        self._mode_requests: dict[Mode, Callable[[Inputs], ap.Request | None]] = {
            Mode.STABILIZE: _no_request,
            Mode.GUIDED: self._guided_request,
            Mode.LOITER: self._loiter_request,
            Mode.BRAKE: loiter.brake,
            Mode.LAND: land.request,
            Mode.RTL: self._rtl_request,
            Mode.FOLLOW: self._follow_request,
            Mode.AUTO: self._auto_request,
        }

    # ------------------------------------------------------------ the main loop's decision
    def _decide(self, p: dict[str, float], now_s: float, dt: float) -> ap.Request | None:
        """Start-up texts, supervision, then what the current mode asks of the autopilot; None =
        motors off/idle. Each mode's unit is in vehicle_sim.flight_modes."""
        if self._startup_next < N_STARTUP_EVENTS:
            self._startup_next, texts = startup.due(self._startup_next, now_s, p["SIM_EKF_WARMUP_S"],
                                                    self.home.alt_msl_m)
            for text in texts:
                self._say(SEV_INFO, text)
            if not self.gps_origin_fixed and self._startup_next > ORIGIN_EVENT:
                self._fix_origin()
        self._supervise(p, dt)
        if self.mode == Mode.AUTO and self.landed and self._takeoff_d_m is None:
            self._auto_liftoff()
        if not self.armed or (self.landed and self._takeoff_d_m is None):
            return None
        return self._mode_requests[self.mode](self._inputs(p, now_s, dt))

    def _inputs(self, p: dict[str, float], now_s: float, dt: float) -> Inputs:
        # tuple.__new__ builds the NamedTuple without its Python-level __new__ (every control step).
        return _tuple_new(Inputs, (self._est, self._ap, p, self._gains, now_s, dt))

    def _params_changed(self) -> None:
        self._guided = self._guided._replace(cache=None)
        self.gps_constant_ned_m = gpsbias.constant_ned_m(self.params.values, self.true_home)

    def _fix_origin(self) -> None:
        """The EKF origin is set where the GPS says the vehicle is (ArduPilot: the first good fix);
        home is the origin. From now on the estimate carries the bias's change since (the local
        frame is about the origin) and what the vehicle reports globally carries the whole bias."""
        self.gps_origin_fixed = True
        self.gps_origin_ned_m = b = self.gps_bias_ned_m
        if b != gpsbias.ZERO:
            h = self.true_home
            self.home = Home(*geodesy.geodetic(h, *b), h.heading_deg)

    @property
    def home_offset_ned_m(self) -> tuple[float, float, float]:
        """Where the reported home is about the true one (NED m): the GPS bias at the origin."""
        return self.gps_origin_ned_m

    def _supervise(self, p: dict[str, float], dt: float) -> None:
        """Land detector, auto-disarm, GCS failsafe, battery warning (``p``: parameter values)."""
        was_landed = self.landed
        self._ground_s, self.landed = land_detector.detect(self._ground_s, was_landed, self.truth, self.armed, dt)
        if self.landed and not was_landed:
            self._takeoff_d_m = None
            if self.armed and self.disarm_on_landing and (self.mode == Mode.LAND or self.mode == Mode.RTL):
                self._disarm("Landed")
            elif self.armed and self.mode == Mode.AUTO and self.missions.touchdown(self._inputs(p, self.time_s, dt)):
                self._disarm("Landed")   # ModeAuto::exit_mission on the ground
        elif self.armed and not self.landed:
            self.missions.auto_armed = True
        if self.armed and self.landed and self._takeoff_d_m is None:
            self._landed_armed_s += dt
            delay = p["DISARM_DELAY"]
            if delay > 0 and self._landed_armed_s >= delay:
                self._disarm("Auto disarmed")
        else:
            self._landed_armed_s = 0.0
        fs = p["FS_GCS_ENABLE"]   # an integer parameter (whole values)
        if (fs and not self.failsafe and self._gcs_heard_s is not None
                and self.time_s - self._gcs_heard_s > p["FS_GCS_TIMEOUT"]):
            self.failsafe = True
            self._say(SEV_CRITICAL, "GCS Failsafe")
            if self.armed and self.landed:
                self._disarm("GCS Failsafe")
            elif self.armed:
                action = Mode.LAND if fs in (4, 5) else Mode.RTL
                if self._enter_mode(action) != ACCEPTED:
                    self._enter_mode(Mode.LAND)
        low = p["BATT_LOW_VOLT"]
        if low > 0 and self._battery.voltage_v < low and not self._batt_low_warned:
            self._batt_low_warned = True
            b = self._battery
            self._say(SEV_CRITICAL, f"Battery 1 is low {b.voltage_v:.2f}V used {b.consumed_mah:.0f} mAh")

    def _say(self, severity: int, text: str) -> None:
        logger.info("sysid %d: %s", self.sysid, text)
        self._texts.append((severity, text[:50]))

    def pop_status_texts(self) -> list[tuple[int, str]]:
        out, self._texts = self._texts, []
        return out

    # ------------------------------------------------------------ flight modes
    def _guided_request(self, inp: Inputs) -> ap.Request:
        if self._takeoff_d_m is not None:
            self._guided, done, req = guided.takeoff(self._guided, self._takeoff_d_m, inp.ref, inp.now_s)
            if done:
                self._takeoff_d_m = None
            return req
        self._guided, req = guided.request(self._guided, inp, self.guided_velocity_limited)
        return req

    def _rtl_request(self, inp: Inputs) -> ap.Request:
        self._rtl, req = rtl.request(self._rtl, inp)
        return req

    def _loiter_request(self, inp: Inputs) -> ap.Request:
        return loiter.loiter(inp, self.pilot.sticks(inp.now_s))

    def _auto_request(self, inp: Inputs) -> ap.Request:
        req = self.missions.request(inp)
        if self._takeoff_d_m is not None and not self.missions.takeoff_pending():
            self._takeoff_d_m = None
        return req

    def _auto_liftoff(self) -> None:
        """On the ground in AUTO: a pending NAV_TAKEOFF lifts off once armed and auto-armed."""
        if self.armed and self.missions.auto_armed and self.missions.takeoff_pending():
            self._takeoff_d_m = self.missions.takeoff_alt_d()
            self._ap = ap.reset(self._est)

    def mission_start(self) -> int:
        """MAV_CMD_MISSION_START (GCS_MAVLINK_Copter): AUTO, auto-armed, the mission started
        unless it runs."""
        if self._enter_mode(Mode.AUTO) != ACCEPTED:
            return FAILED
        self.missions.auto_armed = True
        m = self.missions
        if not m.started or m.state.complete:
            m.enter(self._inputs(self.params.values, self.time_s, self.dt_s * self.control_every))
        return ACCEPTED

    def _follow_request(self, inp: Inputs) -> ap.Request:
        self._follow, req = follow.request(self._follow, inp)
        return req

    @property
    def rtl_phase(self) -> RtlPhase | None:
        """RTL's current sub-phase, None outside RTL."""
        return self._rtl.phase if self.mode == Mode.RTL else None

    @property
    def guided_state(self) -> GuidedState:
        """GUIDED's current target and its bookkeeping (read-only snapshot)."""
        return self._guided

    # ------------------------------------------------------------------ follow
    def follow_target(self, sysid: int, lat_deg: float, lon_deg: float, alt_msl_m: float, vn_m_s: float,
                      ve_m_s: float, vd_m_s: float, hdg_rad: float | None, now_s: float,
                      rel_alt_m: float | None = None) -> None:
        """A position report (GLOBAL_POSITION_INT / FOLLOW_TARGET) from system ``sysid``,
        received at sim time ``now_s`` (AP_Follow::handle_msg). ``hdg_rad`` None: heading unknown.
        ``rel_alt_m`` (GLOBAL_POSITION_INT relative_alt) is used instead of the MSL altitude when
        FOLL_ALT_TYPE = 1: the leader's height above its home becomes ours above our home."""
        p = self.params.values
        if not p["FOLL_ENABLE"] or sysid == self.sysid or (lat_deg == 0.0 and lon_deg == 0.0):
            return
        s = follow.latch_leader(self._follow, p, sysid, now_s)
        if sysid != follow.leader_sysid(s, p):
            self._follow = s
            return
        n, e, d = self.local_ned(lat_deg, lon_deg, alt_msl_m)
        if rel_alt_m is not None and int(p["FOLL_ALT_TYPE"]) == 1:
            d = -rel_alt_m
        self._follow = follow.on_report(s, sysid, (n, e, d), (vn_m_s, ve_m_s, vd_m_s), hdg_rad, now_s)

    def leader_estimate(self) -> LeaderEstimate | None:
        """The leader's position (local NED, extrapolated to now) and velocity, or None when never
        heard, from another sysid than FOLL_SYSID, or older than 3 s."""
        return follow.leader_estimate(self._follow, self.params.values, self.time_s)

    # ---------------------------------------------------------------- commands
    @property
    def startup_stage(self) -> Stage:
        """How far the start-up has come (vehicle_sim.startup; SIM_EKF_WARMUP_S sets the pace)."""
        return startup.stage_at(self.time_s, self.params.values["SIM_EKF_WARMUP_S"])

    @property
    def position_ok(self) -> bool:
        """The EKF has a position estimate ("EKF3 IMU0 is using GPS", SIM_EKF_WARMUP_S after boot)."""
        return self.time_s >= self.params.values["SIM_EKF_WARMUP_S"]

    def prearm_failures(self) -> list[str]:
        """Pre-arm check failures in the current mode (vehicle_sim.checks), empty when ready to arm."""
        return checks.prearm_failures(self.params.values, self.startup_stage, self.mode, self.position_ok,
                                      self._battery.voltage_v)

    def arm(self, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        if not force:
            refusals = checks.arm_refusals(self.params.values, self.startup_stage, self.mode, self.position_ok,
                                           self._battery.voltage_v)
            for text in refusals:
                self._say(SEV_CRITICAL, text)
            if refusals:
                return FAILED
        self.armed = True
        self._landed_armed_s = 0.0
        self._guided = self._guided._replace(cmd=None)
        return ACCEPTED

    def disarm(self, force: bool = False) -> int:
        if not self.armed:
            return ACCEPTED
        if not self.landed and not force:
            self._say(SEV_CRITICAL, "Disarm: vehicle is flying")
            return FAILED
        self._disarm("Disarming motors")
        return ACCEPTED

    def _disarm(self, why: str) -> None:
        self.armed = False
        self._takeoff_d_m = None
        self._guided = self._guided._replace(cmd=None)
        self.missions.auto_armed = False
        self._say(SEV_INFO, why)

    def set_mode(self, mode: int) -> int:
        """DO_SET_MODE / SET_MODE with an ArduCopter mode number."""
        return self._enter_mode(mode)

    def _enter_mode(self, mode: int) -> int:
        try:
            new = Mode(mode)
        except ValueError:
            self._say(SEV_WARNING, f"No such mode {mode}")
            return FAILED
        if new == self.mode:
            return ACCEPTED
        refusal = checks.mode_refusal(new, self.armed, self.position_ok, self.params.values)
        if refusal is not None:
            self._say(SEV_WARNING, refusal)
            return FAILED
        if new == Mode.AUTO:
            auto_refusal = self.missions.refusal(self.armed, self.landed)
            if auto_refusal is not None:
                self._say(*auto_refusal)
                return FAILED
        if self.mode == Mode.AUTO:
            self.missions.leave()
        self.mode = new
        self._takeoff_d_m = None
        self._guided = self._guided._replace(cmd=None)
        self._follow = follow.on_mode_change(self._follow, new == Mode.FOLLOW, self.params.values)
        if new == Mode.RTL:
            self._rtl = rtl.enter(self.params.values, self._est)
        self._say(SEV_INFO, f"Mode {new.name}")
        if new == Mode.AUTO:
            self.missions.enter(self._inputs(self.params.values, self.time_s, self.dt_s * self.control_every))
        return ACCEPTED

    def takeoff(self, alt_rel_m: float) -> int:
        """NAV_TAKEOFF: climb to ``alt_rel_m`` above home (GUIDED or LOITER, armed, landed)."""
        if not checks.takeoff_allowed(self.mode, self.armed, self.landed, alt_rel_m, -self._est.d_m):
            return FAILED
        self._takeoff_d_m = -alt_rel_m
        self._guided = self._guided._replace(cmd=None)
        self.missions.auto_armed = True
        self._ap = ap.reset(self._est)
        self._say(SEV_INFO, f"Takeoff to {alt_rel_m:.1f} m")
        return ACCEPTED

    def guided_setpoint(self, cmd: GuidedCommand | Stop) -> None:
        """A decoded SET_POSITION_TARGET_LOCAL_NED; dropped unless in GUIDED."""
        if self.mode != Mode.GUIDED:
            return
        self._takeoff_d_m = None
        if isinstance(cmd, Stop):
            self._guided = self._guided._replace(cmd=None)
            return
        self._guided = guided.on_setpoint(self._guided, cmd, self._ap, self.time_s)

    def gcs_heartbeat(self, sysid: int) -> None:
        """A HEARTBEAT from a ground station; only MAV_GCS_SYSID feeds the failsafe."""
        if sysid != int(self.params["MAV_GCS_SYSID"]):
            return
        self._gcs_heard_s = self.time_s
        if self.failsafe:
            self.failsafe = False
            self._say(SEV_INFO, "GCS Failsafe Cleared")

    # -------------------------------------------------------------- telemetry
    @property
    def taking_off(self) -> bool:
        return self._takeoff_d_m is not None

    def landed_state(self) -> int:
        """MAV_LANDED_STATE_*."""
        taking_off = self._takeoff_d_m is not None
        if self.landed and not taking_off:
            return LANDED_ON_GROUND
        if taking_off:
            return LANDED_TAKEOFF
        if (self.mode == Mode.LAND or (self.mode == Mode.RTL and self._rtl.phase is RtlPhase.LAND)
                or (self.mode == Mode.AUTO and self.missions.landing())):
            return LANDED_LANDING
        return LANDED_IN_AIR

    def geodetic(self, n_m: float, e_m: float, d_m: float) -> tuple[float, float, float]:
        """Local NED about home → (lat deg, lon deg, alt m MSL) (vehicle_sim.geodesy)."""
        return geodesy.geodetic(self.home, n_m, e_m, d_m)

    def local_ned(self, lat_deg: float, lon_deg: float, alt_msl_m: float) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m MSL) → local NED about home (vehicle_sim.geodesy)."""
        return geodesy.local_ned(self.home, lat_deg, lon_deg, alt_msl_m)

    def telemetry(self) -> Telemetry:
        est = self._est
        lat, lon, alt = self.geodetic(est.n_m, est.e_m, est.d_m)
        stage = self.startup_stage
        locked = stage >= Stage.POSITION
        fix = stage >= Stage.GPS_FIX
        if stage < Stage.BOOTED:
            status = STATE_BOOT
        elif not self.armed:
            status = STATE_STANDBY
        elif self.failsafe:
            status = STATE_CRITICAL
        else:
            status = STATE_STANDBY if self.landed and self._takeoff_d_m is None else STATE_ACTIVE
        target = None
        if self.mode == Mode.GUIDED and self.armed and not self.landed:
            target = (self._ap.ref_vn_m_s, self._ap.ref_ve_m_s, self._ap.ref_vd_m_s)
        b = self._battery
        return Telemetry(
            time_boot_ms=int(self.time_s * 1000.0), mode=int(self.mode), armed=self.armed,
            landed_state=self.landed_state(), system_status=status, failsafe=self.failsafe,
            pos_ned_m=(est.n_m, est.e_m, est.d_m), vel_ned_m_s=(est.vn_m_s, est.ve_m_s, est.vd_m_s),
            attitude_rad=(est.roll_rad, est.pitch_rad, est.yaw_rad),
            rates_rad_s=(est.p_rad_s, est.q_rad_s, est.r_rad_s),
            lat_deg=lat, lon_deg=lon, alt_msl_m=alt, rel_alt_m=-est.d_m,
            gps_fix_type=FIX_3D if fix else FIX_NONE if stage >= Stage.GPS_DETECTED else FIX_NO_GPS,
            satellites=10 if fix else 0, throttle_pct=round(100.0 * self._throttle),
            battery_voltage_v=b.voltage_v, battery_current_a=b.current_a,
            battery_remaining_pct=remaining_pct(b, self.params["BATT_CAPACITY"]), battery_consumed_mah=b.consumed_mah,
            prearm_ok=not self.prearm_failures(), position_ok=locked, target_vel_ned_m_s=target, home=self.home,
            ekf_flags=startup.ekf_flags(stage), origin_set=stage >= Stage.ORIGIN, truth=self.true_state,
            mission=self.missions.status(),
        )

    def true_state(self) -> TrueState:
        """Where the vehicle really is (SIM_STATE): the physics' state about the true home."""
        s = self.truth
        lat, lon, alt = geodesy.geodetic(self.true_home, s.n_m, s.e_m, s.d_m)
        c = clean_estimate(s)
        return TrueState(lat, lon, alt, (s.vn_m_s, s.ve_m_s, s.vd_m_s), (s.qw, s.qx, s.qy, s.qz),
                         (c.roll_rad, c.pitch_rad, c.yaw_rad), (s.p_rad_s, s.q_rad_s, s.r_rad_s))


def _no_request(inp: Inputs) -> None:
    """STABILIZE with no pilot: zero throttle, motors idle."""
    return None
