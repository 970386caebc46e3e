"""One simulated quadrotor: airframe + sensors + autopilot + flight modes, stepped in sim time.

This is "the drone" without its radio: no sockets, no MAVLink framing. The MAVLink endpoint
(:mod:`vehicle_sim.endpoint`) calls the command methods below and reads ``telemetry()``; the
offline formation simulator uses it directly.

Time: ``time_s`` is sim seconds since boot; ``step()`` advances it by exactly ``dt_s``
(1 / SIM_RATE_HZ). Nothing here reads the wall clock.

Command methods return a ``MAV_RESULT_*`` value (what the COMMAND_ACK must carry) and queue any
STATUSTEXT the real autopilot would send (``pop_status_texts``).

Flight-mode semantics follow ArduCopter (shared/reference/mavlink-autopilots.md §1):
- STABILIZE (boot mode): no pilot is connected, so throttle is zero: motors idle.
- GUIDED: takeoff (NAV_TAKEOFF), then SET_POSITION_TARGET_LOCAL_NED targets; a velocity or
  acceleration target older than GUID_TIMEOUT is replaced by zero velocity (hover, stay in
  GUIDED); a setpoint during takeoff abandons the takeoff; setpoints outside GUIDED are dropped.
- LOITER: stop and hold position. BRAKE: the same with a higher deceleration.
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
- Auto-disarm after DISARM_DELAY landed and armed; GCS failsafe per FS_GCS_ENABLE.
"""

from __future__ import annotations

import math
import random
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim import autopilot as ap
from vehicle_sim.battery import BatteryState, battery_step, remaining_pct
from vehicle_sim.dynamics import RigidBodyState, at_rest, integrate, step_constants
from vehicle_sim.environment import NoiseState, WindState, estimate, wind_step
from vehicle_sim.frame import GRAVITY_M_S2, FrameParams
from vehicle_sim.modes import ARMABLE, HAS_USER_TAKEOFF, REQUIRES_GPS, Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import GuidedCommand, Stop, Yaw, YawMode
from vehicle_sim.telemetry import Home, Telemetry

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
FAILED = mavlink2.MAV_RESULT_FAILED
SEV_CRITICAL = mavlink2.MAV_SEVERITY_CRITICAL
SEV_WARNING = mavlink2.MAV_SEVERITY_WARNING
SEV_INFO = mavlink2.MAV_SEVERITY_INFO

LAND_DETECT_S = 1.0          # ArduCopter LAND_DETECTOR_TRIGGER_SEC
BRAKE_ACCEL_SCALE = 2.5      # BRAKE decelerates harder than LOITER
YAW_FOLLOWS_VEL_FRACTION = 0.05   # WP_YAW_BEHAVIOR: nose along velocity above 5 % of max speed
WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3
FOLLOW_TIMEOUT_S = 3.0       # AP_FOLLOW_TIMEOUT_MS: the leader's estimate is stale after this
FOLLOW_SYSID_TIMEOUT_S = 10.0   # AP_FOLLOW_SYSID_TIMEOUT_MS: forget an automatically chosen leader
FOLLOW_YAW_MIN_DIST_M = 1.0     # FOLL_YAW_BEHAVE 1: face the leader only when farther than this
FOLLOW_YAW_MIN_SPEED_M_S = 1.0  # FOLL_YAW_BEHAVE 3: nose along the velocity only above this


class _Leader(NamedTuple):
    """The last position report of the leader, in our local NED, and when it arrived."""

    sysid: int
    n_m: float
    e_m: float
    d_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    t_s: float


class Vehicle:
    """A simulated ArduCopter-like quadrotor (see module docstring)."""

    def __init__(self, sysid: int, home: Home | None = None, params: ParamStore | None = None,
                 seed: int = 0, frame: FrameParams | None = None) -> None:
        if not 1 <= sysid <= 250:
            raise ValueError(f"sysid {sysid} outside 1..250")
        self.sysid = sysid
        self.home = home or Home()
        self.params = params or ParamStore()
        self.params.force("MAV_SYSID", sysid)
        self.frame = frame or FrameParams()
        self.dt_s = 1.0 / self.params["SIM_RATE_HZ"]
        self._step_consts = step_constants(self.frame, self.dt_s)
        self._airframe = ap.airframe_constants(self.frame)
        self._k_thrust = self.frame.k_thrust
        self._hover_thrust_n = self.frame.mass_kg * GRAVITY_M_S2
        # Control steps happen every `control_every` physics steps (SCHED_LOOP_RATE).
        self.control_every = max(1, round(self.params["SIM_RATE_HZ"] / self.params["SCHED_LOOP_RATE"]))
        self._rotors = (0.0, 0.0, 0.0, 0.0)
        self._steps = 0
        self.truth: RigidBodyState = at_rest(yaw_rad=math.radians(self.home.heading_deg))
        self._rng = random.Random(f"{seed}:{sysid}")
        self._wind = WindState()
        self.wind_ned_m_s = (0.0, 0.0, 0.0)
        self._noise = NoiseState()
        self._noise, self._est = self._estimate()
        self._ap = ap.reset(self._est)
        self._gains = ap.Gains.from_params(self.params)
        self._gains_version = self.params.version
        self._battery = BatteryState(voltage_v=self.params["SIM_BATT_VOLTAGE"])
        self._throttle = 0.0
        self._thrust_n = 0.0
        self.mode = Mode.STABILIZE
        self.armed = False
        self.landed = True
        self.failsafe = False
        self._ground_s = 0.0
        self._landed_armed_s = 0.0
        self._taking_off = False
        self._takeoff_d_m = 0.0
        self._guided: GuidedCommand | None = None
        self._guided_t_s = 0.0
        # (velocity command, the Request it maps to): rebuilt only when the command or the
        # gains change (see _guided_request).
        self._guided_req: tuple[GuidedCommand | None, ap.Request | None] = (None, None)
        self._accel_vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._rtl_phase = "climb"
        self._rtl_alt_m = 0.0
        self._rtl_loiter_until_s = 0.0
        self._gcs_heard_s: float | None = None
        self._batt_low_warned = False
        self._texts: list[tuple[int, str]] = []
        self._leader: _Leader | None = None
        self._leader_hdg: tuple[float, float] | None = None   # (heading rad, arrival time s)
        self._foll_auto_sysid = 0          # FOLL_SYSID = 0: the sysid latched on first hearing
        self._follow_ofs: tuple[float, float, float] | None = None   # offsets captured at entry
        self._follow_capture = False

    # ------------------------------------------------------------------ time
    @property
    def time_s(self) -> float:
        return self._steps * self.dt_s

    def run(self, seconds: float) -> None:
        self.advance(round(seconds / self.dt_s))

    def step(self) -> None:
        """One physics step of ``dt_s`` (see ``advance``)."""
        self.advance(1)

    def advance(self, n: int) -> None:
        """``n`` physics steps of ``dt_s``; every ``control_every`` steps also a control step.

        Physics runs at SIM_RATE_HZ (400 Hz); the autopilot, like a flight controller's main
        loop, runs at SCHED_LOOP_RATE and its rotor command is held in between. Nothing outside
        can change the vehicle during the call, so parameters are read once (hot loop).
        """
        p = self.params.values
        dt = self.dt_s
        every = self.control_every
        consts = self._step_consts
        windy = p["SIM_WIND_SPD"] > 0.0 or p["SIM_WIND_TURB"] > 0.0
        while n > 0:
            phase = self._steps % every
            if phase == 0:
                self._control(p, dt * every)
            # Physics up to the next control step (the rotor command is held) in one call.
            k = every - phase
            if k > n:
                k = n
            if windy:
                truth = self.truth
                for _ in range(k):
                    self._wind, self.wind_ned_m_s = wind_step(self._wind, p["SIM_WIND_SPD"], p["SIM_WIND_DIR"],
                                                              p["SIM_WIND_TURB"], p["SIM_WIND_T"], self._rng, dt)
                    truth = integrate(truth, self._rotors, consts, self.wind_ned_m_s, 1)
                self.truth = truth
            else:
                self.truth = integrate(self.truth, self._rotors, consts, self.wind_ned_m_s, k)
            self._steps += k
            n -= k

    def _control(self, p: dict[str, float], dt: float) -> None:
        """Estimator, supervision, flight mode and autopilot: one main-loop iteration of ``dt``."""
        if self.params.version != self._gains_version:
            self._gains = ap.Gains.from_params(self.params)
            self._gains_version = self.params.version
            self._guided_req = (None, None)
        truth = self.truth
        self._noise, self._est = estimate(truth, self._noise, p["SIM_POS_NOISE"], p["SIM_VEL_NOISE"],
                                          p["SIM_ATT_NOISE"], self._rng, self._steps * self.dt_s)
        self._supervise(p, dt)
        req = self._request(p)
        if req is None:
            # Disarmed: motors stopped; armed on the ground: spinning at idle. The reference
            # follows the vehicle so that control starts from where it is.
            self._ap = ap.reset(self._est)
            idle = self.frame.rotor_min_rad_s if self.armed else 0.0
            self._rotors = (idle, idle, idle, idle)
            self._throttle = 0.0
        else:
            self._ap, self._rotors, self._throttle = ap.update(self._ap, req, self._est, self._gains,
                                                               self._airframe, dt)
        w1, w2, w3, w4 = truth.rotor_rad_s
        self._thrust_n = self._k_thrust * (w1 * w1 + w2 * w2 + w3 * w3 + w4 * w4)
        self._battery = battery_step(self._battery, self._thrust_n, self._hover_thrust_n, self.armed,
                                     p["BATT_CAPACITY"], p["SIM_BATT_VOLTAGE"], p["SIM_BATT_RES"], dt)

    def _estimate(self):
        p = self.params.values
        return estimate(self.truth, self._noise, p["SIM_POS_NOISE"], p["SIM_VEL_NOISE"], p["SIM_ATT_NOISE"],
                        self._rng, self.time_s)

    # ------------------------------------------------------------ supervision
    def _supervise(self, p: dict[str, float], dt: float) -> None:
        """Land detector, auto-disarm, GCS failsafe, battery warning (``p``: parameter values)."""
        on_ground = self.truth.on_ground
        self._ground_s = self._ground_s + dt if on_ground else 0.0
        if self.landed:
            if not on_ground and self.truth.d_m < -0.1:
                self.landed = False
        elif self._ground_s >= LAND_DETECT_S or (not self.armed and on_ground):
            self.landed = True
            self._taking_off = False
            if self.armed and (self.mode == Mode.LAND or self.mode == Mode.RTL):
                self._disarm("Landed")
        if self.armed and self.landed and not self._taking_off:
            self._landed_armed_s += dt
            delay = p["DISARM_DELAY"]
            if delay > 0 and self._landed_armed_s >= delay:
                self._disarm("Auto disarmed")
        else:
            self._landed_armed_s = 0.0
        fs = int(p["FS_GCS_ENABLE"])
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
        self._texts.append((severity, text[:50]))

    def pop_status_texts(self) -> list[tuple[int, str]]:
        out, self._texts = self._texts, []
        return out

    # ------------------------------------------------------------ flight modes
    def _hold(self, yaw_rad: float | None = None, **kw) -> ap.Request:
        return ap.Request(vel_ne_m_s=(0.0, 0.0), vel_d_m_s=0.0, yaw_rad=yaw_rad, **kw)

    def _request(self, p: dict[str, float]) -> ap.Request | None:
        """What the current mode asks of the autopilot (``p``: parameter values); None = motors
        off/idle."""
        mode = self.mode
        if not self.armed or (self.landed and not self._taking_off) or mode == Mode.STABILIZE:
            return None
        est = self._est
        if mode == Mode.GUIDED:
            return self._guided_request(p)
        if mode == Mode.LOITER:
            return self._hold()
        if mode == Mode.BRAKE:
            return self._hold(accel_scale=BRAKE_ACCEL_SCALE)
        if mode == Mode.LAND:
            return self._land_request()
        if mode == Mode.RTL:
            if self._rtl_phase == "climb":
                if -est.d_m >= self._rtl_alt_m - 0.5:
                    self._rtl_phase = "return"
                return ap.Request(vel_ne_m_s=(0.0, 0.0), pos_d_m=-self._rtl_alt_m)
            if self._rtl_phase == "return":
                speed = p["RTL_SPEED"] / 100.0 or None
                if math.hypot(est.n_m, est.e_m) < 0.5 and math.hypot(self._ap.ref_vn_m_s, self._ap.ref_ve_m_s) < 0.1:
                    self._rtl_phase = "loiter"
                    self._rtl_loiter_until_s = self.time_s + p["RTL_LOIT_TIME"] / 1000.0
                return ap.Request(pos_ne_m=(0.0, 0.0), pos_d_m=-self._rtl_alt_m, speed_xy_m_s=speed)
            if self._rtl_phase == "loiter":
                if self.time_s >= self._rtl_loiter_until_s:
                    self._rtl_phase = "land"
                return ap.Request(pos_ne_m=(0.0, 0.0), pos_d_m=-self._rtl_alt_m)
            return self._land_request(pos_ne_m=(0.0, 0.0))
        if mode == Mode.FOLLOW:
            return self._follow_request(p)
        return None

    def _land_request(self, pos_ne_m: tuple[float, float] | None = None) -> ap.Request:
        p = self.params
        alt = -self._est.d_m
        rate = p["WPNAV_SPEED_DN"] / 100.0 if alt > p["LAND_ALT_LOW"] / 100.0 else p["LAND_SPEED"] / 100.0
        return ap.Request(pos_ne_m=pos_ne_m, vel_ne_m_s=(0.0, 0.0), vel_d_m_s=rate)

    def _guided_request(self, p: dict[str, float]) -> ap.Request:
        if self._taking_off:
            s = self._ap
            if abs(s.ref_d_m - self._takeoff_d_m) < 0.01 and abs(s.ref_vd_m_s) < 0.05:
                self._taking_off = False
                self._guided = GuidedCommand((s.ref_n_m, s.ref_e_m, self._takeoff_d_m), None, (0.0, 0.0, 0.0),
                                             _HOLD_YAW)
                self._guided_t_s = self.time_s
            return ap.Request(vel_ne_m_s=(0.0, 0.0), pos_d_m=self._takeoff_d_m)
        cmd = self._guided
        if cmd is None:
            return self._hold()
        if cmd.pos_ned_m is None and self._steps * self.dt_s - self._guided_t_s > p["GUID_TIMEOUT"]:
            # ArduCopter: zero the velocity/accel target and hold yaw; stay in GUIDED.
            self._guided = None
            return self._hold()
        cached_cmd, cached_req = self._guided_req
        if cmd is cached_cmd:
            return cached_req  # the same velocity command and gains give the same Request
        yaw_rad, yaw_rate = None, 0.0
        if cmd.yaw.mode is YawMode.ANGLE:
            yaw_rad = cmd.yaw.value
        elif cmd.yaw.mode is YawMode.RATE:
            yaw_rate = cmd.yaw.value
        if cmd.pos_ned_m is not None:
            n, e, d = cmd.pos_ned_m
            if cmd.yaw.mode is YawMode.DEFAULT:
                dn, de = n - self._est.n_m, e - self._est.e_m
                yaw_rad = math.atan2(de, dn) if math.hypot(dn, de) > 2.0 else None
            return ap.Request(pos_ne_m=(n, e), pos_d_m=d, yaw_rad=yaw_rad, yaw_rate_rad_s=yaw_rate)
        if cmd.vel_ned_m_s is not None:
            vn, ve, vd = cmd.vel_ned_m_s
        else:  # acceleration only: the autopilot flies the integrated velocity
            a = cmd.acc_ned_m_s2
            v = self._accel_vel
            dt = self.dt_s * self.control_every  # this runs once per control step
            self._accel_vel = v = (v[0] + a[0] * dt, v[1] + a[1] * dt, v[2] + a[2] * dt)
            vn, ve, vd = v
        if cmd.yaw.mode is YawMode.DEFAULT and math.hypot(vn, ve) > YAW_FOLLOWS_VEL_FRACTION * self._gains.speed_xy_m_s:
            yaw_rad = math.atan2(ve, vn)
        req = ap.Request(vel_ne_m_s=(vn, ve), vel_d_m_s=vd, yaw_rad=yaw_rad, yaw_rate_rad_s=yaw_rate)
        if cmd.vel_ned_m_s is not None:  # a function of cmd and gains only: keep it
            self._guided_req = (cmd, req)
        return req

    def _follow_request(self, p: dict[str, float]) -> ap.Request:
        """ModeFollow::run: guided velocity = leader velocity + FOLL_POS_P × (leader + offset − us)."""
        lead = self.leader_estimate()
        if lead is None:
            return self._hold()
        est = self._est
        ln, le, ld, lvn, lve, lvd = lead
        dn, de, dd = ln - est.n_m, le - est.e_m, ld - est.d_m     # us → leader
        dist_max = p["FOLL_DIST_MAX"]
        if dist_max > 0.0 and math.sqrt(dn * dn + de * de + dd * dd) > dist_max:
            return self._hold()
        hdg = self._leader_heading()
        relative = int(p["FOLL_OFS_TYPE"]) == 1
        if self._follow_capture:   # AP_Follow::init_offsets_if_required
            if relative and hdg is None:
                return self._hold()
            on, oe = -dn, -de
            if relative:
                on, oe = _rotate(on, oe, -hdg)
            self._follow_ofs = (on, oe, -dd)
            self._follow_capture = False
        ox, oy, oz = self._follow_ofs if self._follow_ofs is not None else (
            p["FOLL_OFS_X"], p["FOLL_OFS_Y"], p["FOLL_OFS_Z"])
        if relative and (ox or oy or oz):   # AP_Follow::get_offsets_ned: needs the leader's heading
            if hdg is None:
                return self._hold()
            ox, oy = _rotate(ox, oy, hdg)
        en, ee, ed = dn + ox, de + oy, dd + oz   # us → target
        kp = p["FOLL_POS_P"]
        vn, ve, vd = lvn + kp * en, lve + kp * ee, lvd + kp * ed
        speed, speed_max = math.hypot(vn, ve), p["WPNAV_SPEED"] / 100.0
        if speed > speed_max:
            vn, ve = vn * speed_max / speed, ve * speed_max / speed
        vd = min(max(vd, -p["WPNAV_SPEED_UP"] / 100.0), p["WPNAV_SPEED_DN"] / 100.0)
        behave = int(p["FOLL_YAW_BEHAVE"])
        yaw_rad = None
        if behave == 1 and math.hypot(dn, de) > FOLLOW_YAW_MIN_DIST_M:
            yaw_rad = math.atan2(de, dn)
        elif behave == 2:
            yaw_rad = hdg
        elif behave == 3 and math.hypot(vn, ve) > FOLLOW_YAW_MIN_SPEED_M_S:
            yaw_rad = math.atan2(ve, vn)
        return ap.Request(vel_ne_m_s=(vn, ve), vel_d_m_s=vd, yaw_rad=yaw_rad)

    # ------------------------------------------------------------------ follow
    def _leader_sysid(self) -> int:
        return int(self.params["FOLL_SYSID"]) or self._foll_auto_sysid

    def follow_target(self, sysid: int, lat_deg: float, lon_deg: float, alt_msl_m: float, vn_m_s: float,
                      ve_m_s: float, vd_m_s: float, hdg_rad: float | None, now_s: float,
                      rel_alt_m: float | None = None) -> None:
        """A position report (GLOBAL_POSITION_INT / FOLLOW_TARGET) from system ``sysid``,
        received at sim time ``now_s`` (AP_Follow::handle_msg). ``hdg_rad`` None: heading unknown.
        ``rel_alt_m`` (GLOBAL_POSITION_INT relative_alt) is used instead of the MSL altitude when
        FOLL_ALT_TYPE = 1: the leader's height above its home becomes ours above our home."""
        p = self.params
        if not p["FOLL_ENABLE"] or sysid == self.sysid or (lat_deg == 0.0 and lon_deg == 0.0):
            return
        if not int(p["FOLL_SYSID"]):
            last = self._leader
            if self._foll_auto_sysid and (last is None or now_s - last.t_s > FOLLOW_SYSID_TIMEOUT_S):
                self._foll_auto_sysid = 0
            if not self._foll_auto_sysid:
                self._foll_auto_sysid = sysid
        if sysid != self._leader_sysid():
            return
        n, e, d = self.local_ned(lat_deg, lon_deg, alt_msl_m)
        if rel_alt_m is not None and int(p["FOLL_ALT_TYPE"]) == 1:
            d = -rel_alt_m
        if not all(math.isfinite(x) for x in (n, e, d, vn_m_s, ve_m_s, vd_m_s)):
            return
        if self._leader is not None and self._leader.sysid != sysid:
            self._leader_hdg = None
        self._leader = _Leader(sysid, n, e, d, vn_m_s, ve_m_s, vd_m_s, now_s)
        if hdg_rad is not None and math.isfinite(hdg_rad):
            self._leader_hdg = (hdg_rad, now_s)

    def leader_estimate(self) -> tuple[float, float, float, float, float, float] | None:
        """The leader's position (local NED, extrapolated to now) and velocity, or None when never
        heard, from another sysid than FOLL_SYSID, or older than 3 s."""
        lead = self._leader
        if lead is None or lead.sysid != self._leader_sysid():
            return None
        dt = self.time_s - lead.t_s
        if dt > FOLLOW_TIMEOUT_S:
            return None
        dt = max(dt, 0.0)
        return (lead.n_m + lead.vn_m_s * dt, lead.e_m + lead.ve_m_s * dt, lead.d_m + lead.vd_m_s * dt,
                lead.vn_m_s, lead.ve_m_s, lead.vd_m_s)

    def _leader_heading(self) -> float | None:
        h = self._leader_hdg
        if h is None or self.time_s - h[1] > FOLLOW_TIMEOUT_S:
            return None
        return h[0]

    # ---------------------------------------------------------------- commands
    @property
    def position_ok(self) -> bool:
        """A position estimate exists (GPS 3D fix after SIM_GPS_LOCK_S)."""
        return self.time_s >= self.params["SIM_GPS_LOCK_S"]

    def prearm_failures(self) -> list[str]:
        """Pre-arm check failures (ArduPilot wording), empty when ready to arm."""
        if not self.params["ARMING_CHECK"]:
            return []
        out = []
        if not self.position_ok:
            out.append("GPS 1: Bad fix")
            out.append("Need Position Estimate")
        arm_v = self.params["BATT_ARM_VOLT"]
        if arm_v > 0 and self._battery.voltage_v < arm_v:
            out.append("Battery 1 below minimum arming voltage")
        return out

    def arm(self, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        if not force:
            if self.mode not in ARMABLE:
                self._say(SEV_CRITICAL, "Arm: Mode not armable")
                return FAILED
            failures = self.prearm_failures()
            if failures:
                for f in failures:
                    self._say(SEV_CRITICAL, f"PreArm: {f}")
                return FAILED
        self.armed = True
        self._landed_armed_s = 0.0
        self._guided = None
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
        self._taking_off = False
        self._guided = None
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
        if new in REQUIRES_GPS and not self.position_ok:
            self._say(SEV_WARNING, f"Mode change failed: {new.name} requires position")
            return FAILED
        if new == Mode.FOLLOW and not self.params["FOLL_ENABLE"]:
            self._say(SEV_WARNING, "Set FOLL_ENABLE = 1")   # ModeFollow::init
            return FAILED
        self.mode = new
        self._taking_off = False
        self._guided = None
        # Offsets captured in FOLLOW are reset when it is left (AP_Follow::clear_offsets_if_required).
        self._follow_ofs = None
        self._follow_capture = new == Mode.FOLLOW and not any(
            self.params[k] for k in ("FOLL_OFS_X", "FOLL_OFS_Y", "FOLL_OFS_Z"))
        if new == Mode.RTL:
            self._rtl_phase = "climb"
            self._rtl_alt_m = max(self.params["RTL_ALT"] / 100.0, -self._est.d_m)
        self._say(SEV_INFO, f"Mode {new.name}")
        return ACCEPTED

    def takeoff(self, alt_rel_m: float) -> int:
        """NAV_TAKEOFF: climb to ``alt_rel_m`` above home (GUIDED or LOITER, armed, landed)."""
        if (self.mode not in HAS_USER_TAKEOFF or not self.armed or not self.landed
                or not math.isfinite(alt_rel_m) or alt_rel_m <= -self._est.d_m):
            return FAILED
        self._taking_off = True
        self._takeoff_d_m = -alt_rel_m
        self._guided = None
        self._ap = ap.reset(self._est)
        self._say(SEV_INFO, f"Takeoff to {alt_rel_m:.1f} m")
        return ACCEPTED

    def guided_setpoint(self, cmd: GuidedCommand | Stop) -> None:
        """A decoded SET_POSITION_TARGET_LOCAL_NED; dropped unless in GUIDED."""
        if self.mode != Mode.GUIDED:
            return
        self._taking_off = False
        if isinstance(cmd, Stop):
            self._guided = None
            return
        accel_only = cmd.vel_ned_m_s is None and cmd.pos_ned_m is None
        if accel_only and (self._guided is None or self._guided.vel_ned_m_s is not None):
            # Acceleration control starts from the current reference velocity.
            self._accel_vel = (self._ap.ref_vn_m_s, self._ap.ref_ve_m_s, self._ap.ref_vd_m_s)
        self._guided = cmd
        self._guided_t_s = self.time_s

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
    def estimate(self) -> ap.Estimate:
        return self._est

    @property
    def taking_off(self) -> bool:
        return self._taking_off

    def landed_state(self) -> int:
        if self.landed and not self._taking_off:
            return mavlink2.MAV_LANDED_STATE_ON_GROUND
        if self._taking_off:
            return mavlink2.MAV_LANDED_STATE_TAKEOFF
        if self.mode == Mode.LAND or (self.mode == Mode.RTL and self._rtl_phase == "land"):
            return mavlink2.MAV_LANDED_STATE_LANDING
        return mavlink2.MAV_LANDED_STATE_IN_AIR

    def geodetic(self, n_m: float, e_m: float, d_m: float) -> tuple[float, float, float]:
        """Local NED about home → (lat deg, lon deg, alt m MSL), WGS-84 local tangent plane."""
        h = self.home
        lat0 = math.radians(h.lat_deg)
        s2 = math.sin(lat0) ** 2
        rn = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s2)
        rm = rn * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2)
        lat = h.lat_deg + math.degrees(n_m / (rm + h.alt_msl_m))
        lon = h.lon_deg + math.degrees(e_m / ((rn + h.alt_msl_m) * math.cos(lat0)))
        return lat, lon, h.alt_msl_m - d_m

    def local_ned(self, lat_deg: float, lon_deg: float, alt_msl_m: float) -> tuple[float, float, float]:
        """The inverse of ``geodetic``: (lat deg, lon deg, alt m MSL) → local NED about home."""
        h = self.home
        lat0 = math.radians(h.lat_deg)
        s2 = math.sin(lat0) ** 2
        rn = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s2)
        rm = rn * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2)
        n = math.radians(lat_deg - h.lat_deg) * (rm + h.alt_msl_m)
        e = math.radians(lon_deg - h.lon_deg) * ((rn + h.alt_msl_m) * math.cos(lat0))
        return n, e, h.alt_msl_m - alt_msl_m

    def telemetry(self) -> Telemetry:
        est = self._est
        lat, lon, alt = self.geodetic(est.n_m, est.e_m, est.d_m)
        locked = self.position_ok
        if not self.armed:
            status = mavlink2.MAV_STATE_STANDBY
        elif self.failsafe:
            status = mavlink2.MAV_STATE_CRITICAL
        else:
            status = mavlink2.MAV_STATE_STANDBY if self.landed and not self._taking_off else mavlink2.MAV_STATE_ACTIVE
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
            gps_fix_type=mavlink2.GPS_FIX_TYPE_3D_FIX if locked else mavlink2.GPS_FIX_TYPE_NO_FIX,
            satellites=10 if locked else 3, throttle_pct=round(100.0 * self._throttle),
            battery_voltage_v=b.voltage_v, battery_current_a=b.current_a,
            battery_remaining_pct=remaining_pct(b, self.params["BATT_CAPACITY"]), battery_consumed_mah=b.consumed_mah,
            prearm_ok=not self.prearm_failures(), position_ok=locked, target_vel_ned_m_s=target, home=self.home,
        )


_HOLD_YAW = Yaw(YawMode.RATE, 0.0)


def _rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    """(forward, right) of a body at heading ``yaw`` → (north, east)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return x * c - y * s, x * s + y * c
