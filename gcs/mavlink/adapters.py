"""Autopilot adapters: how to ask ArduPilot or PX4 for the same thing. Pure, no IO.

An adapter turns intentions (velocity control mode, arm, take off to ``alt_m``, land,
return, hold) into ``CommandSpec``s, decodes HEARTBEAT.custom_mode into named modes, and
builds the velocity + yaw-rate setpoint (SET_POSITION_TARGET_LOCAL_NED, type_mask 1479)
that both autopilots accept in LOCAL_NED and BODY_NED. PX4 (``takes_reference``) gets the law's
acceleration too, and with a reference point SET_POSITION_TARGET_GLOBAL_INT (position + velocity +
acceleration), so that its own position loop closes at its rate. Pick one with ``adapter_for``.

The mission layer must respect ``setpoint_prestream`` before ``velocity_control_mode``:
PX4 refuses OFFBOARD unless setpoints are already streaming (≥ 2 Hz, "proof of life").
"""

from __future__ import annotations

import contextlib
import enum
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.kinematics import body_to_ned
from gcs.mavlink.codec import Message
from gcs.mavlink.commands import CommandSpec
from mavwire import px4mode

NAN = math.nan
PREARM_BIT = mavlink2.MAV_SYS_STATUS_PREARM_CHECK

VELOCITY_YAW_RATE_TYPE_MASK = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
)
assert VELOCITY_YAW_RATE_TYPE_MASK == 1479
VELOCITY_ACCEL_YAW_RATE_TYPE_MASK = VELOCITY_YAW_RATE_TYPE_MASK & ~(
    mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
assert VELOCITY_ACCEL_YAW_RATE_TYPE_MASK == 1031
REFERENCE_TYPE_MASK = mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE  # position, velocity, acceleration, yaw rate


class MavFrame(enum.IntEnum):
    """The MAV_FRAME a velocity setpoint goes out in (the two both autopilots accept). Not the
    mission's ``effects.SetpointFrame``, which says in which axes the mission gives a velocity."""

    LOCAL_NED = mavlink2.MAV_FRAME_LOCAL_NED
    BODY_NED = mavlink2.MAV_FRAME_BODY_NED


class CopterMode(enum.IntEnum):
    """ArduCopter HEARTBEAT.custom_mode numbers (pymavlink's COPTER_MODE enum)."""

    STABILIZE = mavlink2.COPTER_MODE_STABILIZE
    ACRO = mavlink2.COPTER_MODE_ACRO
    ALT_HOLD = mavlink2.COPTER_MODE_ALT_HOLD
    AUTO = mavlink2.COPTER_MODE_AUTO
    GUIDED = mavlink2.COPTER_MODE_GUIDED
    LOITER = mavlink2.COPTER_MODE_LOITER
    RTL = mavlink2.COPTER_MODE_RTL
    CIRCLE = mavlink2.COPTER_MODE_CIRCLE
    LAND = mavlink2.COPTER_MODE_LAND
    DRIFT = mavlink2.COPTER_MODE_DRIFT
    SPORT = mavlink2.COPTER_MODE_SPORT
    FLIP = mavlink2.COPTER_MODE_FLIP
    AUTOTUNE = mavlink2.COPTER_MODE_AUTOTUNE
    POSHOLD = mavlink2.COPTER_MODE_POSHOLD
    BRAKE = mavlink2.COPTER_MODE_BRAKE
    THROW = mavlink2.COPTER_MODE_THROW
    AVOID_ADSB = mavlink2.COPTER_MODE_AVOID_ADSB
    GUIDED_NOGPS = mavlink2.COPTER_MODE_GUIDED_NOGPS
    SMART_RTL = mavlink2.COPTER_MODE_SMART_RTL
    FLOWHOLD = mavlink2.COPTER_MODE_FLOWHOLD
    FOLLOW = mavlink2.COPTER_MODE_FOLLOW
    ZIGZAG = mavlink2.COPTER_MODE_ZIGZAG
    SYSTEMID = mavlink2.COPTER_MODE_SYSTEMID
    AUTOROTATE = mavlink2.COPTER_MODE_AUTOROTATE
    AUTO_RTL = mavlink2.COPTER_MODE_AUTO_RTL
    TURTLE = mavlink2.COPTER_MODE_TURTLE


class Px4MainMode(enum.IntEnum):
    """px4_custom_mode.h main modes."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE_LEGACY = 8
    SIMPLE = 9
    TERMINATION = 10
    ALTITUDE_CRUISE = 11


class Px4AutoSubMode(enum.IntEnum):
    """px4_custom_mode.h AUTO sub modes."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    FOLLOW_TARGET = 8
    PRECLAND = 9
    VTOL_TAKEOFF = 10


@dataclass(frozen=True)
class Px4Mode:
    main: Px4MainMode | int
    sub: int = 0

    @property
    def custom_mode(self) -> int:
        return px4mode.custom_mode(self.main, self.sub)

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> Px4Mode:
        main, sub = px4mode.main_sub(custom_mode)
        with contextlib.suppress(ValueError):
            main = Px4MainMode(main)
        return cls(main, sub)

    @property
    def name(self) -> str:
        main = self.main.name if isinstance(self.main, Px4MainMode) else f"MAIN_{int(self.main)}"
        if self.main == Px4MainMode.AUTO:
            try:
                return f"AUTO.{Px4AutoSubMode(self.sub).name}"
            except ValueError:
                return f"AUTO.SUB_{self.sub}"
        return main if self.sub == 0 else f"{main}.{self.sub}"


PX4_OFFBOARD = Px4Mode(Px4MainMode.OFFBOARD)
PX4_TAKEOFF = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.TAKEOFF)
COPTER_LANDING_MODES = frozenset({CopterMode.LAND, CopterMode.RTL, CopterMode.SMART_RTL, CopterMode.AUTO_RTL})
PX4_LANDING_SUBMODES = frozenset({Px4AutoSubMode.LAND, Px4AutoSubMode.RTL, Px4AutoSubMode.PRECLAND})
PX4_LAND = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.LAND)
PX4_RTL = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.RTL)
PX4_LOITER = Px4Mode(Px4MainMode.AUTO, Px4AutoSubMode.LOITER)


@dataclass(frozen=True)
class SetpointPrestream:
    """Stream setpoints at ``rate_hz`` for at least ``duration_s`` and ``count`` messages
    before asking for the velocity-control mode."""

    duration_s: float
    count: int
    rate_hz: float


DEFAULT_SETPOINT_RATE_HZ = 20.0  # MAVSDK offboard; ArduPilot needs < GUID_TIMEOUT 3 s, PX4 >= 2 Hz


def is_armed(heartbeat: Message) -> bool:
    return bool(heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


class AutopilotAdapter(ABC):
    autopilot: int
    name: str
    unused_param: float
    setpoint_prestream: SetpointPrestream
    # The first COMMAND_ACK of DO_SET_MODE is provisional: the autopilot's own result may follow.
    provisional_mode_ack: bool = False
    # The autopilot may answer a command after the ground station's retries gave up.
    late_acks: bool = False
    velocity_mode_name: str  # the mode ``velocity_control_mode`` asks for, for messages
    # Whether setpoints carry the reference point and the law's acceleration (``reference_setpoint``):
    # PX4, whose velocity-only offboard control is a plain PID (~0.5 s behind a changing command,
    # measured on PX4 SITL), not ArduPilot, whose GUIDED velocity control shapes and integrates the
    # velocity into its own position target (its path is left as it was).
    takes_reference: bool = False
    # Armed on the ground without taking off this long, the autopilot disarms itself (its default;
    # a vehicle may be configured otherwise). ArduPilot: DISARM_DELAY; PX4: COM_DISARM_PRFLT.
    auto_disarm_delay_s: float = 10.0

    def __init__(self, setpoint_frame: MavFrame = MavFrame.LOCAL_NED) -> None:
        self.setpoint_frame = setpoint_frame

    # -- commands ----------------------------------------------------------------------------
    def _cmd(self, command: int, *params: float) -> CommandSpec:
        return CommandSpec.make(command, *params, fill=self.unused_param)

    def arm(self) -> CommandSpec:
        return self._cmd(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def disarm(self) -> CommandSpec:
        return self._cmd(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0)

    @abstractmethod
    def velocity_control_mode(self) -> CommandSpec:
        """Mode in which velocity setpoints are obeyed: GUIDED / OFFBOARD."""

    @abstractmethod
    def takeoff(self, alt_m: float) -> CommandSpec: ...

    @abstractmethod
    def land(self) -> CommandSpec: ...

    @abstractmethod
    def return_to_launch(self) -> CommandSpec: ...

    @abstractmethod
    def hold(self) -> CommandSpec: ...

    def takeoff_mode(self) -> CommandSpec | None:
        """Mode to be in before NAV_TAKEOFF, if any (ArduPilot: GUIDED)."""
        return None

    # -- modes -------------------------------------------------------------------------------
    @abstractmethod
    def mode_name(self, custom_mode: int) -> str: ...

    @abstractmethod
    def in_velocity_control(self, heartbeat: Message) -> bool: ...

    @abstractmethod
    def in_landing_mode(self, heartbeat: Message) -> bool:
        """The autopilot lands or returns the vehicle (LAND, RTL and their kin): someone else's
        decision the station leaves to finish."""

    # -- readiness -----------------------------------------------------------------------------
    def prearm_ok(self, sys_status: Message) -> bool | None:
        """SYS_STATUS's MAV_SYS_STATUS_PREARM_CHECK as this autopilot reports it (None: not reported)."""
        present = sys_status.onboard_control_sensors_present & PREARM_BIT
        if not present:
            return None
        # Enabled == ARMING_CHECK on; when disabled the checks are skipped: healthy.
        enabled = bool(sys_status.onboard_control_sensors_enabled & PREARM_BIT)
        return (not enabled) or bool(sys_status.onboard_control_sensors_health & PREARM_BIT)

    def position_estimate_ok(self, ekf_flags: int | None) -> bool | None:
        """Whether the autopilot's own estimator has the position it needs to arm and take off in
        the mission's mode (None: this autopilot does not report it that way)."""
        return None

    def system_ready(self, heartbeat: Message) -> bool:
        """HEARTBEAT.system_status says the autopilot has finished booting."""
        return True

    def heartbeat_mode_name(self, heartbeat: Message) -> str:
        if not heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return "UNKNOWN"
        return self.mode_name(heartbeat.custom_mode)

    # -- setpoints -----------------------------------------------------------------------------
    def velocity_setpoint(
        self,
        target_system: int,
        time_boot_ms: int,
        forward_m_s: float,
        right_m_s: float,
        down_m_s: float,
        yaw_rate_rad_s: float,
        measured_yaw_rad: float,
        *,
        target_component: int = mavlink2.MAV_COMP_ID_AUTOPILOT1,
        acc_ned_m_s2: tuple[float, float, float] | None = None,
    ) -> Message:
        """Body-frame (forward, right, down) velocity + yaw rate, in the configured frame.

        LOCAL_NED: rotated here by the follower's measured yaw. BODY_NED: sent as is; the
        autopilot rotates it by its own heading at receipt. ``acc_ned_m_s2``: see ``_acceleration``.
        """
        acc = self._acceleration(acc_ned_m_s2)
        if self.setpoint_frame is MavFrame.LOCAL_NED or acc is not None:
            vx, vy = body_to_ned(forward_m_s, right_m_s, measured_yaw_rad)
            frame = MavFrame.LOCAL_NED
        else:
            vx, vy = forward_m_s, right_m_s
            frame = self.setpoint_frame
        return self._setpoint(target_system, target_component, time_boot_ms, frame,
                              vx, vy, down_m_s, yaw_rate_rad_s, acc)

    def velocity_setpoint_ned(
        self,
        target_system: int,
        time_boot_ms: int,
        north_m_s: float,
        east_m_s: float,
        down_m_s: float,
        yaw_rate_rad_s: float,
        *,
        target_component: int = mavlink2.MAV_COMP_ID_AUTOPILOT1,
        acc_ned_m_s2: tuple[float, float, float] | None = None,
    ) -> Message:
        """NED velocity + yaw rate, always in LOCAL_NED."""
        return self._setpoint(target_system, target_component, time_boot_ms, MavFrame.LOCAL_NED,
                              north_m_s, east_m_s, down_m_s, yaw_rate_rad_s, self._acceleration(acc_ned_m_s2))

    def _acceleration(self, acc_ned_m_s2: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        """The acceleration feed-forward to send (NED, m/s²), None to send velocity alone."""
        return None

    def reference_setpoint(self, target_system: int, time_boot_ms: int, geodetic: tuple[float, float, float],
                           vel_ned_m_s: tuple[float, float, float], acc_ned_m_s2: tuple[float, float, float],
                           yaw_rate_rad_s: float, *, target_component: int = mavlink2.MAV_COMP_ID_AUTOPILOT1,
                           ) -> Message:
        """Position + velocity + acceleration setpoint (only where ``takes_reference``)."""
        raise NotImplementedError(f"{self.name}: no reference setpoints")

    @staticmethod
    def _setpoint(target_system: int, target_component: int, time_boot_ms: int, frame: MavFrame,
                  vx: float, vy: float, vz: float, yaw_rate_rad_s: float,
                  acc: tuple[float, float, float] | None = None) -> Message:
        if acc is None:
            return mavlink2.MAVLink_set_position_target_local_ned_message(
                time_boot_ms, target_system, target_component, int(frame), VELOCITY_YAW_RATE_TYPE_MASK,
                0.0, 0.0, 0.0, vx, vy, vz, 0.0, 0.0, 0.0, 0.0, yaw_rate_rad_s,
            )
        return mavlink2.MAVLink_set_position_target_local_ned_message(
            time_boot_ms, target_system, target_component, int(frame), VELOCITY_ACCEL_YAW_RATE_TYPE_MASK,
            0.0, 0.0, 0.0, vx, vy, vz, acc[0], acc[1], acc[2], 0.0, yaw_rate_rad_s,
        )


class ArduPilotAdapter(AutopilotAdapter):
    autopilot = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
    name = "ArduPilot"
    unused_param = 0.0
    velocity_mode_name = "GUIDED"
    setpoint_prestream = SetpointPrestream(duration_s=0.0, count=0, rate_hz=DEFAULT_SETPOINT_RATE_HZ)

    def position_estimate_ok(self, ekf_flags: int | None) -> bool | None:
        """GUIDED requires a position estimate to arm (``Arm: Need Position Estimate``):
        ``Copter::ekf_has_absolute_position`` accepts, disarmed, a current or predicted absolute
        horizontal position; armed (the take-off right after) a current one outside constant
        position mode. The ground station waits for the stricter one, from EKF_STATUS_REPORT."""
        if ekf_flags is None:
            return False  # ArduPilot sends EKF_STATUS_REPORT when asked: none yet is not ready
        return bool(ekf_flags & mavlink2.EKF_POS_HORIZ_ABS) and not ekf_flags & mavlink2.EKF_CONST_POS_MODE

    def set_mode(self, mode: CopterMode) -> CommandSpec:
        return self._cmd(mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(mode))

    def velocity_control_mode(self) -> CommandSpec:
        return self.set_mode(CopterMode.GUIDED)

    def takeoff_mode(self) -> CommandSpec:
        return self.set_mode(CopterMode.GUIDED)

    def takeoff(self, alt_m: float) -> CommandSpec:
        # param7: altitude above home (COMMAND_LONG is read as GLOBAL_RELATIVE_ALT).
        return self._cmd(mavlink2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)

    def land(self) -> CommandSpec:
        return self.set_mode(CopterMode.LAND)

    def return_to_launch(self) -> CommandSpec:
        return self.set_mode(CopterMode.RTL)

    def hold(self) -> CommandSpec:
        return self.set_mode(CopterMode.LOITER)

    def brake(self) -> CommandSpec:
        return self.set_mode(CopterMode.BRAKE)

    def decode_mode(self, custom_mode: int) -> CopterMode | None:
        try:
            return CopterMode(custom_mode)
        except ValueError:
            return None

    def mode_name(self, custom_mode: int) -> str:
        mode = self.decode_mode(custom_mode)
        return mode.name if mode is not None else f"MODE_{custom_mode}"

    def in_velocity_control(self, heartbeat: Message) -> bool:
        return self.is_guided(heartbeat)

    def in_landing_mode(self, heartbeat: Message) -> bool:
        return bool(heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and (
            heartbeat.custom_mode in COPTER_LANDING_MODES)

    def is_guided(self, heartbeat: Message) -> bool:
        return bool(heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and (
            heartbeat.custom_mode == CopterMode.GUIDED
        )


class PX4Adapter(AutopilotAdapter):
    autopilot = mavlink2.MAV_AUTOPILOT_PX4
    name = "PX4"
    unused_param = NAN
    velocity_mode_name = "OFFBOARD"
    # PX4's MAVLink receiver ACCEPTs DO_SET_MODE at once (mavlink_receiver.cpp publishes it with
    # send_ack left true), then the commander sends its own result, e.g. TEMPORARILY_REJECTED with
    # "Switching to Offboard is currently not available" (both seen on PX4 SITL's wire).
    provisional_mode_ack = True
    takes_reference = True
    # PX4 queues commands: with arm authorization (COM_ARM_AUTH_REQ) each ARM is answered ~2 s later
    # (after COM_ARM_AUTH_TO), one after the other (measured on SITL): wait for such a late answer.
    late_acks = True

    def prearm_ok(self, sys_status: Message) -> bool | None:
        """PX4 (mavlink streams/SYS_STATUS.hpp) sets PREARM_CHECK only in ``_health``, never in
        ``_present``/``_enabled``: healthy = it can arm in the current navigation state."""
        return bool(sys_status.onboard_control_sensors_health & PREARM_BIT)

    def system_ready(self, heartbeat: Message) -> bool:
        """PX4 reports BOOT/UNINIT until its commander runs, then STANDBY on the ground."""
        return int(heartbeat.system_status) not in (mavlink2.MAV_STATE_UNINIT, mavlink2.MAV_STATE_BOOT)
    # PX4 wants a 2 Hz proof of life before OFFBOARD; MAVROS examples stream ~1 s first.
    setpoint_prestream = SetpointPrestream(duration_s=1.0, count=20, rate_hz=DEFAULT_SETPOINT_RATE_HZ)

    def set_mode(self, mode: Px4Mode) -> CommandSpec:
        return self._cmd(mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                         int(mode.main), int(mode.sub))

    def _acceleration(self, acc_ned_m_s2: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        return acc_ned_m_s2

    def reference_setpoint(
        self,
        target_system: int,
        time_boot_ms: int,
        geodetic: tuple[float, float, float],
        vel_ned_m_s: tuple[float, float, float],
        acc_ned_m_s2: tuple[float, float, float],
        yaw_rate_rad_s: float,
        *,
        target_component: int = mavlink2.MAV_COMP_ID_AUTOPILOT1,
    ) -> Message:
        """SET_POSITION_TARGET_GLOBAL_INT, frame GLOBAL_INT (altitude AMSL): the reference point
        ``geodetic`` (lat deg, lon deg, alt m), the law's NED velocity and acceleration and the yaw
        rate (type_mask 1024: yaw ignored). PX4's position controller then flies the velocity plus
        MPC_XY_P / MPC_Z_P × the position error, with the acceleration as feed-forward, at its own
        rate. GLOBAL_INT, not LOCAL_NED: PX4 projects the point into its local frame itself, with
        the same projection its GLOBAL_POSITION_INT comes from (the formation frame is built from
        those), so no vehicle's local origin is needed (1e-7° ≈ 1 cm resolution)."""
        lat, lon, alt = geodetic
        return mavlink2.MAVLink_set_position_target_global_int_message(
            time_boot_ms, target_system, target_component, mavlink2.MAV_FRAME_GLOBAL_INT, REFERENCE_TYPE_MASK,
            round(lat * 1e7), round(lon * 1e7), alt, *vel_ned_m_s, *acc_ned_m_s2, 0.0, yaw_rate_rad_s,
        )

    def velocity_control_mode(self) -> CommandSpec:
        return self.set_mode(PX4_OFFBOARD)

    def takeoff(self, alt_m: float, *, amsl_alt_m: float | None = None) -> CommandSpec:
        """PX4's NAV_TAKEOFF param7 is AMSL; with ``amsl_alt_m`` unknown it is NaN and PX4
        climbs to MIS_TAKEOFF_ALT (set that parameter to ``alt_m``, as MAVSDK does)."""
        return self._cmd(mavlink2.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN,
                         NAN if amsl_alt_m is None else amsl_alt_m)

    def land(self) -> CommandSpec:
        return self.set_mode(PX4_LAND)

    def return_to_launch(self) -> CommandSpec:
        return self.set_mode(PX4_RTL)

    def hold(self) -> CommandSpec:
        return self.set_mode(PX4_LOITER)

    def decode_mode(self, custom_mode: int) -> Px4Mode:
        return Px4Mode.from_custom_mode(custom_mode)

    def mode_name(self, custom_mode: int) -> str:
        return self.decode_mode(custom_mode).name

    def in_velocity_control(self, heartbeat: Message) -> bool:
        return bool(heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and (
            self.decode_mode(heartbeat.custom_mode).main == Px4MainMode.OFFBOARD
        )

    def in_landing_mode(self, heartbeat: Message) -> bool:
        mode = self.decode_mode(heartbeat.custom_mode)
        return bool(heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and (
            mode.main == Px4MainMode.AUTO and mode.sub in PX4_LANDING_SUBMODES)


class UnsupportedAutopilotError(ValueError):
    pass


_ADAPTERS: dict[int, type[AutopilotAdapter]] = {
    mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA: ArduPilotAdapter,
    mavlink2.MAV_AUTOPILOT_PX4: PX4Adapter,
}


def adapter_for(autopilot: int, setpoint_frame: MavFrame = MavFrame.LOCAL_NED) -> AutopilotAdapter:
    """The adapter for HEARTBEAT.autopilot; ``UnsupportedAutopilotError`` names the autopilot."""
    cls = _ADAPTERS.get(autopilot)
    if cls is None:
        entry = mavlink2.enums["MAV_AUTOPILOT"].get(autopilot)
        raise UnsupportedAutopilotError(f"no adapter for {entry.name if entry else autopilot}")
    return cls(setpoint_frame)
