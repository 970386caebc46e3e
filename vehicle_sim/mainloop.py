"""The vehicle's main loop: physics, sensors, battery and the PID cascade, stepped in sim time. Pure.

:class:`MainLoop` is what a simulated flight controller runs on, without the firmware's rules:
the 6-DOF body (vehicle_sim.dynamics) at SIM_RATE_HZ, wind and estimator noise
(vehicle_sim.environment) drawn from the random generator it is given, the battery, and every
``control_every`` physics steps (SCHED_LOOP_RATE) one main-loop iteration: the state estimate,
then ``_decide`` (the firmware: :class:`~vehicle_sim.vehicle.Vehicle` for ArduCopter) says what
the autopilot is asked (an ``autopilot.Request``, or None: motors stopped, idle when armed), then
the cascade and the physics up to the next iteration. The kernels (vehicle_sim.kernels: pure
Python or compiled, the flight is the same) run the hot part; a whole calm control period is one
kernel call (vehicle_sim.control_period).

Time: ``time_s`` is sim seconds since boot; ``step()`` advances it by exactly ``dt_s``
(1 / SIM_RATE_HZ). Nothing here reads the wall clock. Frames: NED about home, SI units.
"""

from __future__ import annotations

import random

from vehicle_sim import autopilot as ap
from vehicle_sim import gpsbias
from vehicle_sim.battery import BatteryState, battery_step_at_rotors
from vehicle_sim.control_period import PeriodConstants
from vehicle_sim.dynamics import RigidBodyState, at_rest, step_constants
from vehicle_sim.environment import NO_NOISE, NoiseState, WindState, clean_estimate, estimate, wind_step
from vehicle_sim.frame import GRAVITY_M_S2, FrameParams
from vehicle_sim.kernels import PURE, Kernels
from vehicle_sim.mixer import Rotors
from vehicle_sim.params import ParamStore


class MainLoop:
    """The loop a firmware runs on (see module docstring). ``armed`` is set by the firmware and
    read by the loop: armed, motors the firmware stops spin at idle, and the battery is drawn."""

    def __init__(self, params: ParamStore, rng: random.Random, yaw_rad: float = 0.0,
                 frame: FrameParams | None = None, kernels: Kernels = PURE,
                 gps_rng: random.Random | None = None) -> None:
        self.params = params
        # The GPS bias (vehicle_sim.gpsbias) draws from its own generator, so turning it on leaves
        # the wind and noise sequences as they were.
        self._gps_rng = gps_rng or random.Random(0)
        self._gps = gpsbias.GpsBias()
        self.gps_constant_ned_m = gpsbias.ZERO   # ArduPilot's constant offsets (set by the firmware: home)
        self.gps_bias_ned_m = gpsbias.ZERO       # the whole bias b(t) now, NED m
        self.gps_origin_ned_m = gpsbias.ZERO     # b at the EKF origin: the estimate is truth + b - this
        self.gps_origin_fixed = False            # the firmware fixed the origin (then the bias applies)
        self.frame = frame or FrameParams()
        self.dt_s = 1.0 / self.params["SIM_RATE_HZ"]
        self._step_consts = step_constants(self.frame, self.dt_s)
        self._airframe = ap.airframe_constants(self.frame)
        self.kernels = kernels
        self._integrate = kernels.integrate
        self._update = kernels.update
        self._period = kernels.period
        self._k_thrust = self.frame.k_thrust
        self._hover_thrust_n = self.frame.mass_kg * GRAVITY_M_S2
        # Control steps happen every `control_every` physics steps (SCHED_LOOP_RATE).
        self.control_every = max(1, round(self.params["SIM_RATE_HZ"] / self.params["SCHED_LOOP_RATE"]))
        self._rotors: Rotors = (0.0, 0.0, 0.0, 0.0)
        self._steps = 0
        self.truth: RigidBodyState = at_rest(yaw_rad=yaw_rad)
        self._rng = rng
        self._wind = WindState()
        self.wind_ned_m_s = (0.0, 0.0, 0.0)
        self._noise = NO_NOISE
        self._clean_of: RigidBodyState | None = self.truth   # the state whose clean_estimate is _clean
        self._clean = clean_estimate(self.truth)
        self._noise, self._est = self._estimate()
        self._ap = ap.reset(self._est)
        self._refresh_params()
        self._battery = BatteryState(voltage_v=self.params["SIM_BATT_VOLTAGE"])
        self._throttle = 0.0
        self.armed = False

    # --- what the firmware decides ------------------------------------------------------------
    def _decide(self, p: dict[str, float], now_s: float, dt: float) -> ap.Request | None:
        """What the autopilot is asked in this main-loop iteration (``p``: parameter values,
        ``dt``: the control period), after the estimate; None: motors stopped (idle if armed)."""
        return None

    def _params_changed(self) -> None:
        """The parameters changed (told as ``advance`` starts, after the loop's own constants)."""

    @property
    def estimate(self) -> ap.Estimate:
        return self._est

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
        integrate = self._integrate   # a local: a call of an instance attribute is not specialised
        if self.params.version != self._gains_version:
            self._refresh_params()
            self._params_changed()
        windy = self._windy
        while n > 0:
            phase = self._steps % every
            # Physics up to the next control step (the rotor command is held) in one call.
            k = every - phase
            if k > n:
                k = n
            if phase == 0:
                # A whole period when calm is the control step's own kernel call (which also makes
                # the next period's clean estimate); wind changes every physics step, and a period
                # cut short here is finished by the next call.
                whole = k if k == every and not windy else 0
                self._control(p, dt * every, whole)
                if whole:
                    self._steps += k
                    n -= k
                    continue
            if windy:
                truth = self.truth
                for _ in range(k):
                    self._wind, self.wind_ned_m_s = wind_step(self._wind, p["SIM_WIND_SPD"], p["SIM_WIND_DIR"],
                                                              p["SIM_WIND_TURB"], p["SIM_WIND_TC"], self._rng, dt)
                    truth = integrate(truth, self._rotors, consts, self.wind_ned_m_s, 1)
                self.truth = truth
            else:
                self.truth = integrate(self.truth, self._rotors, consts, self.wind_ned_m_s, k)
            self._steps += k
            n -= k

    def _control(self, p: dict[str, float], dt: float, n: int) -> None:
        """Estimator, the firmware's decision (``_decide``) and autopilot: one main-loop iteration
        of ``dt``, then ``n`` physics steps with its rotor command."""
        truth = self.truth
        now_s = self._steps * self.dt_s
        # The control period that ended in this state made its clean estimate (unless the state has
        # moved on since: wind, or an advance that stopped within a period).
        clean = self._clean if self._clean_of is truth else clean_estimate(truth)
        if self._noiseless and self._noise is NO_NOISE:
            self._est = clean   # what estimate returns without noise, without the call
        else:
            self._noise, self._est = estimate(clean, self._noise, p["SIM_POS_NOISE"], p["SIM_VEL_NOISE"],
                                              p["SIM_ATT_NOISE"], self._rng, now_s)
        if self._gps_on:
            self._est = self._gps_biased(p, now_s)
        req = self._decide(p, now_s, dt)
        if req is not None and n > 0:
            period = self._period   # update, battery, physics, clean estimate (vehicle_sim.control_period)
            self._ap, self._rotors, self._throttle, self._battery, self.truth, self._clean = period(
                self._ap, req, self._est, self._period_consts, dt, truth, self.wind_ned_m_s, n, self._battery,
                self.armed)
            self._clean_of = self.truth
            return
        if req is not None:   # the physics is stepped by the caller (wind, or a period cut short)
            update = self._update
            self._ap, self._rotors, self._throttle = update(self._ap, req, self._est, self._kernel_gains,
                                                            self._airframe, dt)
        else:
            # Disarmed: motors stopped; armed on the ground: spinning at idle. The reference
            # follows the vehicle so that control starts from where it is.
            self._ap = ap.reset(self._est)
            idle = self.frame.rotor_min_rad_s if self.armed else 0.0
            self._rotors = (idle, idle, idle, idle)
            self._throttle = 0.0
        self._battery = battery_step_at_rotors(self._battery, truth.rotor_rad_s, self._k_thrust, self._hover_thrust_n,
                                               self.armed, p["BATT_CAPACITY"], p["SIM_BATT_VOLTAGE"],
                                               p["SIM_BATT_RES"], dt)
        if n > 0:
            self.truth = self._integrate(truth, self._rotors, self._step_consts, self.wind_ned_m_s, n)

    def _period_constants(self) -> object:
        """What the control period needs of the parameters and airframe, in the kernels' form."""
        p = self.params
        return self.kernels.constants(PeriodConstants(
            self._gains, self._airframe, self._step_consts, self._k_thrust, self._hover_thrust_n,
            p["BATT_CAPACITY"], p["SIM_BATT_VOLTAGE"], p["SIM_BATT_RES"]))

    def _refresh_params(self) -> None:
        """What the control loop derives from the parameters, made again after any change
        (``params.version``; checked as ``advance`` starts: nothing changes them during it)."""
        p = self.params.values
        self._gains = ap.Gains.from_params(self.params)
        self._kernel_gains = self.kernels.gains(self._gains)
        self._period_consts = self._period_constants()
        # No SIM_*_NOISE: ``estimate`` adds nothing to a clean estimate (while no noise is held).
        self._noiseless = not (p["SIM_POS_NOISE"] > 0.0 or p["SIM_VEL_NOISE"] > 0.0 or p["SIM_ATT_NOISE"] > 0.0)
        self._windy = p["SIM_WIND_SPD"] > 0.0 or p["SIM_WIND_TURB"] > 0.0
        self._gps_on = gpsbias.enabled(p)
        self._gains_version = self.params.version

    def _gps_biased(self, p: dict[str, float], now_s: float) -> ap.Estimate:
        """The estimate with the GPS bias since the EKF origin (none before the origin is fixed):
        the autopilot flies on it and the telemetry reports it, as a real EKF's."""
        self._gps = gpsbias.step(self._gps, p, self._gps_rng, now_s)
        self.gps_bias_ned_m = b = gpsbias.bias_ned_m(self._gps, p, self.gps_constant_ned_m, now_s)
        if not self.gps_origin_fixed:
            return self._est
        on, oe, od = self.gps_origin_ned_m
        e = self._est
        return e._replace(n_m=e.n_m + b[0] - on, e_m=e.e_m + b[1] - oe, d_m=e.d_m + b[2] - od)

    def _estimate(self) -> tuple[NoiseState, ap.Estimate]:
        p = self.params.values
        return estimate(clean_estimate(self.truth), self._noise, p["SIM_POS_NOISE"], p["SIM_VEL_NOISE"],
                        p["SIM_ATT_NOISE"], self._rng, self.time_s)

