"""A PX4 multicopter: PX4's commander and navigator rules over the same airframe and cascade.

:class:`Px4Vehicle` owns a :class:`~vehicle_sim.vehicle.Vehicle` (the 6-DOF airframe, the paper's
PID cascade and the flight-mode units) and decides, as PX4's commander does, which nav state it is
in and which unit flies it (:data:`vehicle_sim.px4.modes.FLIGHT_MODE`). Nothing here reads a clock:
``time_s`` is the airframe's sim time; ``advance(n)`` runs the airframe and, every control step,
PX4's supervision. Command methods return MAV_RESULT_* and queue PX4's STATUSTEXTs (with PX4's
trailing tab: ``mavlink_log_*`` strings end in ``\\t`` on the wire).

Modelled after PX4 (src/modules/commander: Commander.cpp, UserModeIntention.cpp,
failsafe/failsafe.cpp, framework.cpp; navigator/takeoff.cpp):
- mode changes are always allowed while disarmed; armed, only into a nav state that can run
  (position, home, offboard signal; never a stick mode: there is no RC); refusals are
  TEMPORARILY_REJECTED with "Switching to <mode> is currently not available"; AUTO.LAND always;
- arming: "Arming denied: Resolve system health failures first" (TEMPORARILY_REJECTED) until the
  pre-flight checks pass and the current nav state can run and does not prevent arming (Land,
  Return); checks run for MAVLink arming even when forced (PX4: ``cmd.from_external || !forced``);
- OFFBOARD: proof of life = any position/velocity/acceleration setpoint within COM_OF_LOSS_T (in any
  mode); when it stops while armed in OFFBOARD: failsafe per COM_OBL_RC_ACT (Position/Altitude/
  Stabilized need RC: NAV_RCL_ACT instead: Return by default), at once ("Failsafe activated": a
  mode fallback, no COM_FAIL_ACT_T Hold, as measured); the failsafe clears (back to OFFBOARD) when
  the setpoints come back;
- NAV_TAKEOFF: AUTO.TAKEOFF to param7 (AMSL; NaN: MIS_TAKEOFF_ALT above the current altitude), then
  AUTO.LOITER (COM_TAKEOFF_ACT 0); NAV_LAND: AUTO.LAND; RTL: AUTO.RTL (RTL_RETURN_ALT, RTL_LAND_DELAY);
- auto-disarm COM_DISARM_LAND after landing, COM_DISARM_PRFLT without a takeoff; after a disarm the
  nav state returns to the last one chosen that does not prevent arming;
- GCS link loss (NAV_DLL_ACT, COM_DL_LOSS_T): "Connection to ground station lost", Hold (CRITICAL)
  for COM_FAIL_ACT_T, then its action (measured: Land 5 s after the Hold began); with NAV_DLL_ACT
  set, arming needs a GCS heard first ("Preflight Fail: No connection to the GCS");
- COM_ARM_AUTH_REQ = 1: the arm authorization (checked only when arming, so the pre-arm bit stays
  healthy) never gets an answer: "Arm auth: No response", then the arming denial (the endpoint
  answers that ARM late, as PX4 does: :mod:`vehicle_sim.px4.endpoint`).
Not modelled: RC/manual control, missions, geofence, battery failsafes, PX4's own controllers
(MPC_*/MC_* gains; only an offboard position + velocity setpoint's MPC_XY_P / MPC_Z_P loop is,
:mod:`vehicle_sim.px4.offboard`), the land detector's stages (maybe-landed), the events interface.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire import px4mode
from vehicle_sim import autopilot as ap
from vehicle_sim.flight_modes.rtl import RtlPhase
from vehicle_sim.frame import FrameParams
from vehicle_sim.kernels import PURE, Kernels
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.px4 import navigator, startup
from vehicle_sim.px4.failsafe import Cause, Failsafe, link_loss_action, offboard_loss_action
from vehicle_sim.px4.modes import (
    FLIGHT_MODE,
    NAMES,
    PREVENTS_ARMING,
    Nav,
    UnsupportedMode,
    custom_mode,
    requested_nav,
    requirements_met,
)
from vehicle_sim.px4.offboard import with_position_loop
from vehicle_sim.px4.params import inner_values, px4_store, sync_inner
from vehicle_sim.px4.startup import Stage
from vehicle_sim.setpoint import GuidedCommand, Stop, Yaw, YawMode
from vehicle_sim.telemetry import Home, Telemetry
from vehicle_sim.vehicle import Vehicle

M = mavlink2
ACCEPTED: int = M.MAV_RESULT_ACCEPTED
REJECTED: int = M.MAV_RESULT_TEMPORARILY_REJECTED
INFO: int = M.MAV_SEVERITY_INFO
WARNING: int = M.MAV_SEVERITY_WARNING
CRITICAL: int = M.MAV_SEVERITY_CRITICAL
TAKEOFF_ALT_RAD_M = 0.8        # NAV_MC_ALT_RAD: an in-air takeoff is done this close to its altitude
REJECT_TEXT_INTERVAL_S = 1.0   # printRejectMode: at most one "Switching to ..." per second


class Px4Vehicle:
    """A PX4-shaped quadrotor (see module docstring)."""

    def __init__(self, sysid: int, home: Home | None = None, params: ParamStore | None = None,
                 seed: int = 0, frame: FrameParams | None = None, kernels: Kernels = PURE) -> None:
        self.params = params or px4_store()
        self.params.force("MAV_SYS_ID", sysid)
        self.inner = Vehicle(sysid, home, ParamStore(inner_values(self.params)), seed, frame, kernels)
        self.inner.disarm_on_landing = False
        self.inner.guided_velocity_limited = True  # MPC_XY_VEL_MAX limits offboard velocity setpoints
        self._params_version = self.params.version
        self.sysid = sysid
        self.dt_s = self.inner.dt_s
        self.nav = Nav.AUTO_LOITER          # what HEARTBEAT shows (UserModeIntention's initial state)
        self.intent = Nav.AUTO_LOITER       # the user's choice (differs during a failsafe)
        self._after_disarm = Nav.AUTO_LOITER
        self.failsafe: Failsafe | None = None
        self._texts: list[tuple[int, str]] = []
        self._setpoint_s = -math.inf        # last offboard proof of life
        self._takeoff_amsl_m = math.nan     # NAV_TAKEOFF param7 for the next activation
        self._takeoff_d_m: float | None = None   # an in-air takeoff's target (NED d)
        self._was_landed = True
        self._taken_off = False             # since arming
        self._armed_s = 0.0
        self._landed_s = 0.0
        self._gcs_heard_s: float | None = None
        self._gcs_lost = False
        self._reject_text_s = -math.inf
        self._stage = Stage.POWER_ON
        self._rtl_landing = False
        self.inner.set_mode(FLIGHT_MODE[self.nav])
        self.inner.pop_status_texts()

    @property
    def home(self) -> Home:
        """The airframe's home: where its GPS put it when the origin was set (vehicle_sim.gpsbias)."""
        return self.inner.home

    # ------------------------------------------------------------------ time
    @property
    def time_s(self) -> float:
        return self.inner.time_s

    def run(self, seconds: float) -> None:
        self.advance(round(seconds / self.dt_s))

    def step(self) -> None:
        self.advance(1)

    def advance(self, n: int) -> None:
        """``n`` physics steps; PX4's supervision after every control step of the airframe."""
        if self.params.version != self._params_version:
            sync_inner(self.params, self.inner.params)
            self._params_version = self.params.version
        every = self.inner.control_every
        while n > 0:
            steps = round(self.inner.time_s / self.dt_s)
            k = min(n, every - steps % every)
            self.inner.advance(k)
            n -= k
            self._supervise(self.inner.time_s)
        self.inner.pop_status_texts()   # ArduCopter's wording never reaches the wire here

    # ------------------------------------------------------------------ state
    @property
    def stage(self) -> Stage:
        return startup.stage_at(self.time_s, self.params["SIM_EKF_WARMUP_S"])

    @property
    def armed(self) -> bool:
        return self.inner.armed

    @property
    def landed(self) -> bool:
        return self.inner.landed

    @property
    def estimate(self) -> ap.Estimate:
        return self.inner.estimate

    def offboard_signal(self, now_s: float | None = None) -> bool:
        """A setpoint arrived within COM_OF_LOSS_T (OffboardChecks: ``now < timestamp + COM_OF_LOSS_T``)."""
        now = self.time_s if now_s is None else now_s
        return now < self._setpoint_s + self.params["COM_OF_LOSS_T"]

    def can_run(self, nav: Nav) -> bool:
        """Whether ``nav``'s requirements are met now (vehicle_sim.px4.modes.requirements_met)."""
        return requirements_met(nav, self.stage >= Stage.POSITION, self.offboard_signal())

    def can_arm(self) -> bool:
        if self.params["NAV_DLL_ACT"] and (self._gcs_heard_s is None or self._gcs_lost):
            return False   # rcAndDataLinkCheck: "Preflight Fail: No connection to the GCS"
        return self.stage >= Stage.CHECKS_PASS and self.nav not in PREVENTS_ARMING and self.can_run(self.nav)

    def _say(self, severity: int, text: str, tab: bool = True) -> None:
        """Queue a STATUSTEXT; most of PX4's mavlink_log strings end in a tab, the health checks'
        legacy ones ("Preflight Fail: ...", "Arm auth: ...") do not (as measured)."""
        self._texts.append((severity, text + "\t" if tab else text))

    def pop_status_texts(self) -> list[tuple[int, str]]:
        out, self._texts = self._texts, []
        return out

    # ------------------------------------------------------------ supervision
    def _supervise(self, now: float) -> None:
        p = self.params.values
        stage = self.stage
        if stage >= Stage.MAVLINK > self._stage:
            # The health report's legacy text at boot (measured: sent once a GCS is heard).
            self._say(CRITICAL, "Preflight Fail: heading estimate not stable", tab=False)
        self._stage = stage
        inner = self.inner
        landed = inner.landed
        if landed != self._was_landed:
            self._was_landed = landed
            if landed:
                self._say(INFO, "Landing detected")
            else:
                self._taken_off = True
                self._say(INFO, "Takeoff detected")
        if inner.armed:
            self._armed_s += self.dt_s * inner.control_every
            self._landed_s = self._landed_s + self.dt_s * inner.control_every if landed else 0.0
            if self._taken_off and p["COM_DISARM_LAND"] > 0 and self._landed_s >= p["COM_DISARM_LAND"]:
                self._disarmed("landing")
            elif (not self._taken_off and p["COM_DISARM_PRFLT"] > 0 and self._armed_s >= p["COM_DISARM_PRFLT"]
                  and self.nav is not Nav.AUTO_TAKEOFF):
                self._disarmed("auto preflight disarming")
        if self.nav is Nav.AUTO_TAKEOFF and inner.armed:
            self._takeoff_progress()
        rtl_landing = inner.rtl_phase is RtlPhase.LAND
        if rtl_landing and not self._rtl_landing:
            self._say(INFO, "RTL: land at destination")
        self._rtl_landing = rtl_landing
        self._supervise_links(now, p)

    def _supervise_links(self, now: float, p: dict[str, float]) -> None:
        fs = self.failsafe
        if fs is not None:
            if fs.cause is Cause.OFFBOARD and self.intent is Nav.OFFBOARD and self.offboard_signal(now):
                self.failsafe = None                     # WhenConditionClears: back to the user's mode
                self._enter(Nav.OFFBOARD)
            elif fs.act_at_s != -math.inf and now >= fs.act_at_s:
                self.failsafe = Failsafe(fs.cause, fs.action)
                self._say(CRITICAL, "Failsafe activated")
                self._act(fs.action)
            return
        if not self.inner.armed:
            return
        if self.intent is Nav.OFFBOARD and not self.offboard_signal(now):
            self._start_failsafe(Cause.OFFBOARD, offboard_loss_action(p))
        if self._gcs_heard_s is not None and not self._gcs_lost and now - self._gcs_heard_s > p["COM_DL_LOSS_T"]:
            self._gcs_lost = True
            self._say(INFO, "Connection to ground station lost")
            dll = int(p["NAV_DLL_ACT"])
            if dll and self.inner.armed and not self.landed:
                action = link_loss_action(dll)
                delay = p["COM_FAIL_ACT_T"]
                if action is not Nav.AUTO_LOITER and delay > 0:
                    # Measured (NAV_DLL_ACT 3): CRITICAL in Hold for COM_FAIL_ACT_T, then AUTO.LAND.
                    self.failsafe = Failsafe(Cause.DATALINK, action, now + delay)
                    self._say(CRITICAL, f"Failsafe activated: entering Hold for {round(delay)} seconds")
                    self._enter(Nav.AUTO_LOITER)
                else:
                    self._start_failsafe(Cause.DATALINK, action)

    def _start_failsafe(self, cause: Cause, action: Nav | None) -> None:
        # The offboard loss is a mode fallback: no COM_FAIL_ACT_T Hold first (measured: "Failsafe
        # activated" and Return at once); the datalink loss has it (above).
        self.failsafe = Failsafe(cause, action)
        self._say(CRITICAL, "Failsafe activated")
        self._act(action)

    def _act(self, action: Nav | None) -> None:
        if action is None:
            self._disarmed("failsafe", force=True)
        else:
            self._enter(action)

    def _takeoff_progress(self) -> None:
        inner = self.inner
        if self._takeoff_d_m is not None:   # in-air takeoff: a position target
            if abs(inner.estimate.d_m - self._takeoff_d_m) < TAKEOFF_ALT_RAD_M:
                self._takeoff_done()
        elif not inner.taking_off and not inner.landed:
            self._takeoff_done()

    def _takeoff_done(self) -> None:
        self._takeoff_d_m = None
        self._change(Nav.AUTO_LOITER)   # COM_TAKEOFF_ACT 0: Hold

    # ------------------------------------------------------------- nav states
    def _enter(self, nav: Nav) -> None:
        """Fly ``nav`` now (HEARTBEAT shows it); its flight-mode unit takes over."""
        was = self.nav
        self.nav = nav
        self._takeoff_d_m = None if nav is not Nav.AUTO_TAKEOFF else self._takeoff_d_m
        unit = FLIGHT_MODE[nav]
        if unit == Mode.RTL and self.inner.mode != Mode.RTL:
            self._enter_rtl_unit()
        if unit == self.inner.mode == Mode.GUIDED and was is not nav:
            self.inner.set_mode(int(Mode.LOITER))   # OFFBOARD <-> TAKEOFF: the GUIDED unit starts afresh
        self.inner.set_mode(int(unit))
        if nav is Nav.AUTO_TAKEOFF and self.inner.armed:
            self._begin_takeoff()

    def _enter_rtl_unit(self) -> None:
        """The airframe's RTL unit to PX4's return altitude (vehicle_sim.px4.navigator)."""
        ret = navigator.return_height_m(self.params.values, self.inner.estimate)
        self.inner.params.force("RTL_ALT", min(max(ret * 100.0, 200.0), 300000.0))
        self._say(INFO, f"RTL: start return at {math.ceil(self.home.alt_msl_m + ret)} m "
                        f"({math.ceil(ret)} m above destination)")

    def _change(self, nav: Nav) -> None:
        """The user's intention becomes ``nav`` (UserModeIntention::change, accepted)."""
        self.intent = nav
        self.failsafe = None
        if nav not in PREVENTS_ARMING and nav is not Nav.AUTO_TAKEOFF:
            self._after_disarm = nav
        self._enter(nav)

    def _begin_takeoff(self) -> None:
        """navigator Takeoff::set_takeoff_position, then the climb."""
        est = self.inner.estimate
        target, texts = navigator.takeoff_target_amsl_m(self._takeoff_amsl_m, self.home.alt_msl_m - est.d_m,
                                                        self.params["MIS_TAKEOFF_ALT"])
        self._takeoff_amsl_m = math.nan
        for severity, text in texts:
            self._say(severity, text)
        height = target - self.home.alt_msl_m
        if self.inner.landed and self.inner.takeoff(height) == ACCEPTED:
            return
        self._takeoff_d_m = -height
        self.inner.guided_setpoint(GuidedCommand((est.n_m, est.e_m, -height), None, (0.0, 0.0, 0.0),
                                                 Yaw(YawMode.RATE, 0.0)))

    # ---------------------------------------------------------------- commands
    def arm(self, force: bool = False) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM arm from MAVLink (the checks run even when forced)."""
        if self.inner.armed:
            return ACCEPTED
        auth_missing = bool(self.params["COM_ARM_AUTH_REQ"])   # systemCheck: only on an arming request
        if not self.can_arm() or auth_missing:
            if self.params["NAV_DLL_ACT"] and (self._gcs_heard_s is None or self._gcs_lost):
                self._say(WARNING, "Preflight Fail: No connection to the GCS", tab=False)
            if auth_missing and self.can_arm():
                self._say(CRITICAL, "Arm auth: No response", tab=False)   # no authorizer (ArmAuthorization.cpp)
            self._say(CRITICAL, "Arming denied: Resolve system health failures first")
            return REJECTED
        self.inner.arm(force=True)
        self._armed_s = self._landed_s = 0.0
        self._taken_off = False
        self._say(INFO, "Armed by external command")
        if self.nav is Nav.AUTO_TAKEOFF:
            self._begin_takeoff()
        return ACCEPTED

    def disarm(self, force: bool = False) -> int:
        if not self.inner.armed:
            return ACCEPTED
        if not force and not self.inner.landed:
            self._say(CRITICAL, "Disarming denied: not landed")
            return REJECTED
        self._disarmed("external command", force=True)
        return ACCEPTED

    def _disarmed(self, reason: str, force: bool = False) -> None:
        self.inner.disarm(force=True)
        self.inner.pop_status_texts()
        self._taken_off = False
        self.failsafe = None
        self._say(INFO, f"Disarmed by {reason}")
        self.intent = self._after_disarm
        self._enter(self.intent)

    def set_mode(self, mode: int) -> int:
        """SET_MODE / a HEARTBEAT-style custom_mode (main in byte 2, sub in byte 3)."""
        return self.set_px4_mode(*px4mode.main_sub(mode))

    def set_px4_mode(self, main: int, sub: int, announce: bool = True) -> int:
        """DO_SET_MODE with the custom-mode flag: ``main``/``sub`` as param2/param3. ``announce``:
        say why a refusal (PX4 does so for Mission Planner's component id 190 only, which is ours)."""
        try:
            nav = requested_nav(main, sub)
        except UnsupportedMode as e:
            self._say(CRITICAL, str(e))
            return REJECTED
        return self._request(nav, announce)

    def _request(self, nav: Nav, announce: bool = True) -> int:
        force = nav is Nav.AUTO_LAND
        if self.inner.armed and not force and not self.can_run(nav):
            if announce:
                self._reject_text(nav)
            return REJECTED
        self._change(nav)
        return ACCEPTED

    def _reject_text(self, nav: Nav) -> None:
        now = self.time_s
        if now - self._reject_text_s > REJECT_TEXT_INTERVAL_S:
            self._reject_text_s = now
            self._say(CRITICAL, f"Switching to {NAMES[nav]} is currently not available")

    def takeoff_amsl(self, alt_amsl_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF: param7 AMSL (NaN: MIS_TAKEOFF_ALT)."""
        if self.inner.armed and not self.can_run(Nav.AUTO_TAKEOFF):
            self._reject_text(Nav.AUTO_TAKEOFF)
            return REJECTED
        self._takeoff_amsl_m = alt_amsl_m
        if self.nav is Nav.AUTO_TAKEOFF and self.inner.armed:
            self._begin_takeoff()
            return ACCEPTED
        self._change(Nav.AUTO_TAKEOFF)
        return ACCEPTED

    def takeoff(self, alt_rel_m: float) -> int:
        """EndpointVehicle's takeoff (height above home) as PX4's AMSL one."""
        return self.takeoff_amsl(self.home.alt_msl_m + alt_rel_m)

    def land(self) -> int:
        self._change(Nav.AUTO_LAND)   # always allowed
        self._say(INFO, "Landing at current position")
        return ACCEPTED

    def return_to_launch(self) -> int:
        if self.inner.armed and not self.can_run(Nav.AUTO_RTL):
            self._reject_text(Nav.AUTO_RTL)
            return REJECTED
        self._change(Nav.AUTO_RTL)
        self._say(INFO, "Returning to launch")
        return ACCEPTED

    def hold(self) -> int:
        return self._request(Nav.AUTO_LOITER)

    def guided_setpoint(self, cmd: GuidedCommand | Stop) -> None:
        """A valid SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED / BODY_NED) or _GLOBAL_INT: proof of life in
        any mode, flown only in OFFBOARD (a position with a velocity: PX4's position P loop around the
        velocity). Neither yaw nor yaw rate: the heading is held."""
        if isinstance(cmd, Stop):
            return
        self._setpoint_s = self.time_s
        if self.nav is not Nav.OFFBOARD:
            return
        if cmd.yaw.mode is YawMode.DEFAULT:
            cmd = GuidedCommand(cmd.pos_ned_m, cmd.vel_ned_m_s, cmd.acc_ned_m_s2, Yaw(YawMode.RATE, 0.0))
        self.inner.guided_setpoint(with_position_loop(cmd, self.params))

    def gcs_heartbeat(self, sysid: int) -> None:
        """A HEARTBEAT of type GCS (from any system, as PX4's telemetry status)."""
        self._gcs_heard_s = self.time_s
        if self._gcs_lost:
            self._gcs_lost = False
            self._say(INFO, "GCS connection regained")

    def follow_target(self, sysid: int, lat_deg: float, lon_deg: float, alt_msl_m: float, vn_m_s: float,
                      ve_m_s: float, vd_m_s: float, hdg_rad: float | None, now_s: float,
                      rel_alt_m: float | None = None) -> None:
        """PX4's FOLLOW_TARGET mode is not simulated: other systems' positions are ignored."""

    # -------------------------------------------------------------- telemetry
    def telemetry(self) -> Telemetry:
        """The airframe's snapshot with PX4's view: ``mode`` is the custom_mode of the nav state,
        system_status UNINIT → STANDBY (checks pass) → ACTIVE (armed) / CRITICAL (failsafe)."""
        t = self.inner.telemetry()
        stage = self.stage
        if self.inner.armed:
            status = M.MAV_STATE_CRITICAL if self.failsafe is not None else M.MAV_STATE_ACTIVE
        else:
            status = M.MAV_STATE_STANDBY if stage >= Stage.CHECKS_PASS and self.can_arm() else M.MAV_STATE_UNINIT
        position = stage >= Stage.POSITION
        # EXTENDED_SYS_STATE.hpp: ON_GROUND while the land detector says landed (a take-off spooling up
        # too), TAKEOFF / LANDING only in the air with that kind of setpoint, else IN_AIR.
        if self.inner.landed:
            landed_state = M.MAV_LANDED_STATE_ON_GROUND
        elif self.nav is Nav.AUTO_TAKEOFF:
            landed_state = M.MAV_LANDED_STATE_TAKEOFF
        elif self.nav in (Nav.AUTO_LAND, Nav.DESCEND, Nav.AUTO_PRECLAND) or self._rtl_landing:
            landed_state = M.MAV_LANDED_STATE_LANDING
        else:
            landed_state = M.MAV_LANDED_STATE_IN_AIR
        return _replace_telemetry(
            t, landed_state=landed_state, mode=custom_mode(self.nav), system_status=status,
            failsafe=self.failsafe is not None,
            prearm_ok=stage >= Stage.READY and self.can_arm(), position_ok=position, origin_set=stage >= Stage.MAVLINK,
            gps_fix_type=M.GPS_FIX_TYPE_3D_FIX if position else M.GPS_FIX_TYPE_NO_FIX,
            satellites=t.satellites if position else 0,
            target_vel_ned_m_s=t.target_vel_ned_m_s if self.nav is Nav.OFFBOARD else None)


def _replace_telemetry(t: Telemetry, **changes: object) -> Telemetry:
    from dataclasses import replace
    return replace(t, **changes)  # type: ignore[arg-type]
