"""The words for failures and results (``failure_text``, ``result_text``), and the pieces the
notices and replies share (``problems_text``, ``verb``, the land and interrupt causes)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from formation.mission import failures as fd
from formation.mission.actions import Action, ActionKind
from formation.mission.context import MissionResult
from formation.mission.effects import Failure, FailureKind, FellOut, InterruptCause, LandCause
from formation.mission.failures import data_as

HOLD_SAYING = frozenset({FailureKind.LINK_LOST, FailureKind.POSITION_STALE, FailureKind.LEFT_MODE, FailureKind.FELL_OUT,
                         FailureKind.TOO_CLOSE})
"""Failures whose own text already says who holds."""


def _who(leader: bool) -> str:
    return "every follower holds" if leader else "the fleet holds"


VERBS = {"arm": "arm", "disarm": "disarm", "takeoff": "take off", "takeoff_mode": "switch to its take-off mode",
         "velocity_mode": "switch to velocity control", "hold": "hold", "land": "land", "rtl": "return to launch",
         "set_mode": "change mode"}


def command_failed_text(f: Failure) -> str:
    d = data_as(f, fd.CommandFailed)
    if d.said:  # the vehicle's own reason first: that is what the operator can act on
        verb = VERBS.get(d.action, "do it")
        return f"vehicle {f.sysid} refused to {verb}: {d.said} ({d.command}: {d.detail})"
    return f"vehicle {f.sysid}: {d.command} failed: {d.detail}"


def _still(refusals: Sequence[Failure]) -> str:
    return "".join(f"; {command_failed_text(r)}" for r in refusals)


def _link_lost(f: Failure) -> str:
    s, d = f.sysid, data_as(f, fd.LinkLost)
    why = (f"no HEARTBEAT or position for {d.silent_s:.1f} s" if d.position_too
           else f"nothing heard for {d.silent_s:.1f} s")
    if d.leader:
        return f"leader {s} lost ({why}); every follower holds"
    return f"vehicle {s}: link lost ({why}); follower {s} cannot be commanded, the whole fleet holds"


def _stale(f: Failure) -> str:
    d = data_as(f, fd.PositionStale)
    heard = f"last HEARTBEAT {d.heartbeat_age_s:.1f} s ago" if d.heartbeat_age_s != float("inf") else "no HEARTBEAT"
    return (f"{d.role} {f.sysid} position telemetry stale (no GLOBAL_POSITION_INT for {d.age_s:.1f} s, "
            f"{heard}); {_who(d.leader)}")


def _said(f: Failure, said: str | None) -> str:
    return f'; vehicle {f.sysid} said "{said}"' if said else ""


def _left_mode(f: Failure) -> str:
    d = data_as(f, fd.LeftMode)
    return f"{d.role} {f.sysid} left {d.wanted} (now {d.mode}); {_who(d.leader)}{_said(f, d.said)}"


FELL_OUT_TEXT = {FellOut.DISARMED: "disarmed", FellOut.ON_GROUND: "on the ground", FellOut.LANDING: "landing",
                 FellOut.FALLING: "falling"}


def _fell_out(f: Failure) -> str:
    d = data_as(f, fd.FellOutOf)
    what = FELL_OUT_TEXT[d.what]
    if d.what is FellOut.FALLING and d.down_m_s is not None:
        what += f" ({d.down_m_s:.1f} m/s down)"
    where = "in the take-off" if d.in_takeoff else "in the formation"
    return f"{d.role} {f.sysid} {what} {where}; {_who(d.leader)}{_said(f, d.said)}"


def land_cause_text(rtl: bool, cause: LandCause, timeout_s: float | None = None) -> str:
    what = "RTL" if rtl else "land"
    if cause is LandCause.HOLD_TIMEOUT:
        return f"{what} after {timeout_s:.0f} s held with no command"
    if cause is LandCause.REACQUIRED:
        return f"{what} after taking over a flying fleet"
    if cause is LandCause.LEADER_LANDED:
        return f"the external leader is down: the followers {what}"
    return f"{what} requested by the operator"


def interrupt_text(cause: InterruptCause, signal: str | None) -> str:
    if cause is InterruptCause.SIGNAL:
        return f"interrupted ({signal})"
    return "the TUI stopped" if cause is InterruptCause.UI_STOPPED else "operator quit"


def _quit(f: Failure) -> str:
    d = data_as(f, fd.Quit)
    up = list(d.airborne)
    if d.leave:
        what = f"{len(up)} vehicle{'s' if len(up) != 1 else ''} left in the air" if up else "nothing airborne"
        if d.by_signal:
            return f"interrupted before the landing finished ({what})"
        return f"operator quit in phase {d.phase.value} ({what})"
    if d.waited_s is not None:
        return (f"{interrupt_text(d.cause, d.signal)}: vehicle(s) {', '.join(map(str, up))} still airborne after "
                f"{d.waited_s:.0f} s of landing")
    landed = ": the fleet landed first" if d.landed_first else ""
    return f"{interrupt_text(d.cause, d.signal)} in phase {d.phase.value}{landed}"


def _land_timeout(f: Failure) -> str:
    d = data_as(f, fd.LandTimeout)
    within = f" within {d.timeout_s:.0f} s" if d.timeout_s is not None else ""
    return f"landing not complete{within}: vehicles {list(d.airborne)}"


def _not_heard(f: Failure) -> str:
    d = data_as(f, fd.NotHeard)
    return f"vehicles {list(d.missing)} not heard within {d.timeout_s:.0f} s"


def _preflight(f: Failure) -> str:
    d = data_as(f, fd.PreflightTimeout)
    return f"preflight not passed within {d.timeout_s:.0f} s: {problems_text(dict(d.problems))}"


def _arm_timeout(f: Failure) -> str:
    d = data_as(f, fd.ArmTimeout)
    return f"arming did not complete within {d.timeout_s:.0f} s{_still(d.refusals)}"


def _takeoff_timeout(f: Failure) -> str:
    d = data_as(f, fd.TakeoffTimeout)
    return f"takeoff not complete within {d.timeout_s:.0f} s: vehicles {list(d.down)}{_still(d.refusals)}"


def _form_up_timeout(f: Failure) -> str:
    d = data_as(f, fd.FormUpTimeout)
    return f"form-up not reached within {d.timeout_s:.0f} s (vehicle {f.sysid} |e|={d.error_m:.2f} m)"


def _too_close(f: Failure) -> str:
    d = data_as(f, fd.TooClose)
    return (f"vehicles {f.sysid} and {d.other} {d.distance_m:.2f} m apart ({d.soon_m:.2f} m in 0.5 s; "
            f"min_separation_m {d.limit_m:g}): the fleet holds")


def _operator_land(f: Failure) -> str:
    d = data_as(f, fd.OperatorLand)
    return f"{land_cause_text(d.rtl, d.cause)} before the formation flight ended"


def _interrupted(f: Failure) -> str:
    d = data_as(f, fd.Interrupted)
    return interrupt_text(d.cause, d.signal)


def _frame_disagrees(f: Failure) -> str:
    d = data_as(f, fd.FrameDisagrees)
    if d.vertical:
        where = "above" if d.metres > 0 else "below"
        return (f"vehicle {f.sysid} not taken off: on the ground its altitude reads {abs(d.metres):.2f} m {where} "
                f"the leader's (limit {d.limit_m:g} m, [fleet] max_altitude_disagreement_m): it would fly that much "
                f"off the formation's height; check its GPS/baro, or that it stands level with the leader")
    return (f"vehicle {f.sysid} not taken off: it reads {d.metres:.2f} m from its configured home relative to the "
            f"leader (limit {d.limit_m:g} m, [fleet] max_home_disagreement_m): place it at its home_ne_m, or set "
            f"[fleet] align_frames = false if the homes are not where the vehicles stand")


FAILURE_TEXT: dict[FailureKind, Callable[[Failure], str]] = {
    FailureKind.NOT_HEARD: _not_heard,
    FailureKind.UNSUPPORTED_AUTOPILOT: lambda f: f"vehicle {f.sysid}: {data_as(f, fd.UnsupportedAutopilot).error}",
    FailureKind.PREFLIGHT_TIMEOUT: _preflight,
    FailureKind.ARM_TIMEOUT: _arm_timeout,
    FailureKind.TAKEOFF_TIMEOUT: _takeoff_timeout,
    FailureKind.FORM_UP_TIMEOUT: _form_up_timeout,
    FailureKind.LAND_TIMEOUT: _land_timeout,
    FailureKind.COMMAND_FAILED: command_failed_text,
    FailureKind.LINK_LOST: _link_lost,
    FailureKind.POSITION_STALE: _stale,
    FailureKind.LEFT_MODE: _left_mode,
    FailureKind.TOO_CLOSE: _too_close,
    FailureKind.FELL_OUT: _fell_out,
    FailureKind.VEHICLE_EXITED: lambda f: (f"vehicle_sim {f.sysid} exited with status "
                                           f"{data_as(f, fd.VehicleExited).returncode}"),
    FailureKind.OPERATOR_LAND: _operator_land,
    FailureKind.INTERRUPTED: _interrupted,
    FailureKind.QUIT: _quit,
    FailureKind.FRAME_DISAGREES: _frame_disagrees,
    FailureKind.HOLD_TIMEOUT: lambda f: f"held {data_as(f, fd.HoldTimeout).timeout_s:.0f} s with no command: landed",
}


def failure_text(f: Failure) -> str:
    return FAILURE_TEXT[f.kind](f)


def result_text(r: MissionResult) -> str:
    """Why the mission ended: its failure, or how many vehicles it landed."""
    if r.failure is not None:
        return failure_text(r.failure)
    if r.left_to_land:  # found landing by themselves: nothing was flown
        return f"{r.landed} vehicles landed ({r.left_to_land} found landing by themselves, watched until down)"
    return f"formation flown, {r.landed} vehicles landed"



def verb(a: Action) -> str:
    """The bus verb of an action (``arm``, ``takeoff``, ``set_mode``, ...)."""
    return "arm" if a.kind is ActionKind.TAKEOFF_MODE else a.kind.value



def problems_text(problems: dict[int, Sequence[object]]) -> str:
    """``vehicle 2: no GPS 3D fix, pre-arm checks failing; vehicle 3: ...``"""
    return "; ".join(f"vehicle {s}: {', '.join(getattr(w, 'value', str(w)) for w in why)}"
                     for s, why in sorted(problems.items()))

