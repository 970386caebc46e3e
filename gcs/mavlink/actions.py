"""The mission's autopilot-neutral actions and setpoints as ArduPilot / PX4 MAVLink. Pure.

``command_spec`` turns a ``formation.mission.actions.Action`` into the ``CommandSpec`` this
vehicle's autopilot wants (or None: nothing to send, e.g. PX4 has no separate take-off mode);
``setpoint_message`` turns a ``formation.mission.effects.Setpoint`` into its
SET_POSITION_TARGET_LOCAL_NED (velocity + yaw rate, type_mask 1479), or, for an autopilot that
takes the reference point (PX4), its SET_POSITION_TARGET_GLOBAL_INT (position, velocity,
acceleration, yaw rate); ``mode_spec`` sets a mode by name.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.geodesy import LocalTangentPlane
from formation.kinematics import body_to_ned
from formation.mission.actions import Action, ActionKind
from formation.mission.effects import Setpoint, SetpointFrame
from gcs.mavlink.adapters import (
    ArduPilotAdapter,
    AutopilotAdapter,
    CopterMode,
    PX4Adapter,
    Px4AutoSubMode,
    Px4MainMode,
    Px4Mode,
)
from gcs.mavlink.codec import Message
from gcs.mavlink.commands import CommandSpec
from gcs.mavlink.fleet import Geodetic, VehicleProxy


class UnknownModeError(ValueError):
    """A mode name this autopilot does not have (the text lists the ones it has)."""


def takeoff_spec(adapter: AutopilotAdapter, alt_m: float, home: Geodetic | None) -> CommandSpec:
    """NAV_TAKEOFF to ``alt_m`` above home (PX4 wants AMSL in param7)."""
    if isinstance(adapter, PX4Adapter):
        return adapter.takeoff(alt_m, amsl_alt_m=None if home is None else home.alt_m + alt_m)
    return adapter.takeoff(alt_m)


def hold_spec(adapter: AutopilotAdapter) -> CommandSpec:
    """Stop where you are: BRAKE on ArduPilot, hold (AUTO.LOITER) on PX4."""
    if isinstance(adapter, ArduPilotAdapter):
        return adapter.brake()
    return adapter.hold()


def _px4_modes() -> dict[str, Px4Mode]:
    out = {m.name: Px4Mode(m) for m in Px4MainMode if m is not Px4MainMode.AUTO}
    out.update({Px4Mode(Px4MainMode.AUTO, sub).name: Px4Mode(Px4MainMode.AUTO, sub) for sub in Px4AutoSubMode})
    for alias, sub in (("HOLD", "LOITER"), ("LOITER", "LOITER"), ("LAND", "LAND"), ("RTL", "RTL"),
                       ("TAKEOFF", "TAKEOFF"), ("MISSION", "MISSION")):
        out.setdefault(alias, out[f"AUTO.{sub}"])
    return out


PX4_MODES = _px4_modes()


def mode_spec(adapter: AutopilotAdapter, name: str) -> CommandSpec:
    """DO_SET_MODE for a mode name (ArduCopter: GUIDED, LOITER, …; PX4: OFFBOARD, AUTO.LOITER, HOLD, …)."""
    key = name.strip().upper()
    if isinstance(adapter, ArduPilotAdapter):
        try:
            return adapter.set_mode(CopterMode[key])
        except KeyError:
            names = ", ".join(m.name for m in CopterMode)
            raise UnknownModeError(f"unknown ArduCopter mode {name!r}; one of {names}") from None
    mode = PX4_MODES.get(key)
    if mode is None or not isinstance(adapter, PX4Adapter):
        raise UnknownModeError(f"unknown PX4 mode {name!r}; one of {', '.join(sorted(PX4_MODES))}")
    return adapter.set_mode(mode)


def command_spec(adapter: AutopilotAdapter, action: Action, home: Geodetic | None) -> CommandSpec | None:
    """What to send for ``action``; None when this autopilot needs nothing. Raises UnknownModeError."""
    k = action.kind
    if k is ActionKind.TAKEOFF_MODE:
        return adapter.takeoff_mode()
    if k is ActionKind.ARM:
        return adapter.arm()
    if k is ActionKind.DISARM:
        return adapter.disarm()
    if k is ActionKind.TAKEOFF:
        assert action.alt_m is not None
        return takeoff_spec(adapter, action.alt_m, home)
    if k is ActionKind.VELOCITY_MODE:
        return adapter.velocity_control_mode()
    if k is ActionKind.HOLD:
        return hold_spec(adapter)
    if k is ActionKind.LAND:
        return adapter.land()
    if k is ActionKind.RTL:
        return adapter.return_to_launch()
    assert k is ActionKind.SET_MODE and action.mode is not None
    return mode_spec(adapter, action.mode)


def confirmed_by_telemetry(proxy: VehicleProxy, action: Action, spec: CommandSpec) -> bool:
    """Whether the vehicle's own telemetry shows ``action`` done (its COMMAND_ACK was lost, not
    the command): armed/disarmed from HEARTBEAT, a mode from HEARTBEAT.custom_mode, a take-off
    from EXTENDED_SYS_STATE (taking off or in the air)."""
    k = action.kind
    if k is ActionKind.ARM:
        return proxy.armed
    if k is ActionKind.DISARM:
        return proxy.heard and not proxy.armed
    if k is ActionKind.TAKEOFF:
        return proxy.landed_state in (mavlink2.MAV_LANDED_STATE_TAKEOFF, mavlink2.MAV_LANDED_STATE_IN_AIR)
    hb, adapter = proxy.heartbeat, proxy.adapter
    if spec.command != mavlink2.MAV_CMD_DO_SET_MODE or hb is None or adapter is None:
        return False
    if isinstance(adapter, PX4Adapter):
        mode = Px4Mode.from_custom_mode(int(hb.custom_mode))
        return int(mode.main) == int(spec.params[1]) and (int(spec.params[1]) != Px4MainMode.AUTO
                                                          or mode.sub == int(spec.params[2]))
    return int(hb.custom_mode) == int(spec.params[1])


def setpoint_message(proxy: VehicleProxy, sp: Setpoint, plane: LocalTangentPlane | None = None) -> Message | None:
    """The SET_POSITION_TARGET_* for ``sp`` (None if the autopilot is unknown): with a reference point
    and an autopilot that takes one (PX4), its position (through ``plane``, the formation frame),
    velocity and acceleration; otherwise the velocity (LOCAL_NED / BODY_NED, as configured)."""
    adapter = proxy.adapter
    if adapter is None:
        return None
    if (adapter.takes_reference and sp.pos_ned_m is not None and sp.acc_ned_m_s2 is not None
            and plane is not None):
        if sp.frame is SetpointFrame.NED:
            vel = (sp.vx_m_s, sp.vy_m_s, sp.vz_m_s)
        else:  # the law's body velocity, turned by the follower's measured yaw as for LOCAL_NED
            vel = (*body_to_ned(sp.vx_m_s, sp.vy_m_s, sp.yaw_rad), sp.vz_m_s)
        return adapter.reference_setpoint(sp.sysid, proxy.time_boot_ms, plane.to_geodetic(*sp.pos_ned_m), vel,
                                          sp.acc_ned_m_s2, sp.yaw_rate_rad_s)
    if sp.frame is SetpointFrame.NED:
        return adapter.velocity_setpoint_ned(sp.sysid, proxy.time_boot_ms, sp.vx_m_s, sp.vy_m_s, sp.vz_m_s,
                                             sp.yaw_rate_rad_s, acc_ned_m_s2=sp.acc_ned_m_s2)
    return adapter.velocity_setpoint(sp.sysid, proxy.time_boot_ms, sp.vx_m_s, sp.vy_m_s, sp.vz_m_s,
                                     sp.yaw_rate_rad_s, sp.yaw_rad, acc_ned_m_s2=sp.acc_ned_m_s2)

