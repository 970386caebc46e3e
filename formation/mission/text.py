"""English for the typed mission events, failures, replies and results: THE one place that
renders every kind, used only at the edges (the CLI's progress lines, the bus's events and
answers, reports). Nothing decides anything from this text."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from formation.mission import failures as fd
from formation.mission.actions import Action, ActionKind
from formation.mission.context import Ctx, MissionResult
from formation.mission.effects import (
    Failure,
    FailureKind,
    FellOut,
    HoldCause,
    InterruptCause,
    LandCause,
    Notice,
    NoticeKind,
    PhaseRefusal,
    Reply,
    ReplyKind,
)
from formation.mission.failures import data_as
from formation.mission.phases import ACTIVE_CONTROL, ALTITUDE_PHASES, Phase

HOLD_SAYING = frozenset({FailureKind.LINK_LOST, FailureKind.POSITION_STALE, FailureKind.LEFT_MODE, FailureKind.FELL_OUT,
                         FailureKind.TOO_CLOSE})
"""Failures whose own text already says who holds."""


def _who(leader: bool) -> str:
    return "every follower holds" if leader else "the fleet holds"


VERBS = {"arm": "arm", "disarm": "disarm", "takeoff": "take off", "takeoff_mode": "switch to its take-off mode",
         "velocity_mode": "switch to velocity control", "hold": "hold", "land": "land", "rtl": "return to launch",
         "set_mode": "change mode"}


def _command_failed(f: Failure) -> str:
    d = data_as(f, fd.CommandFailed)
    if d.said:  # the vehicle's own reason first: that is what the operator can act on
        verb = VERBS.get(d.action, "do it")
        return f"vehicle {f.sysid} refused to {verb}: {d.said} ({d.command}: {d.detail})"
    return f"vehicle {f.sysid}: {d.command} failed: {d.detail}"


def _still(refusals: Sequence[Failure]) -> str:
    return "".join(f"; {_command_failed(r)}" for r in refusals)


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


def _land_cause(d: Mapping[str, Any]) -> str:
    what = "RTL" if d["rtl"] else "land"
    cause = d["cause"]
    if cause is LandCause.HOLD_TIMEOUT:
        return f"{what} after {d['timeout_s']:.0f} s held with no command"
    if cause is LandCause.REACQUIRED:
        return f"{what} after taking over a flying fleet"
    return f"{what} requested by the operator"


def _interrupt(cause: InterruptCause, signal: str | None) -> str:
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
        return (f"{_interrupt(d.cause, d.signal)}: vehicle(s) {', '.join(map(str, up))} still airborne after "
                f"{d.waited_s:.0f} s of landing")
    landed = ": the fleet landed first" if d.landed_first else ""
    return f"{_interrupt(d.cause, d.signal)} in phase {d.phase.value}{landed}"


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
    return f"{_land_cause({'rtl': d.rtl, 'cause': d.cause})} before the formation flight ended"


def _interrupted(f: Failure) -> str:
    d = data_as(f, fd.Interrupted)
    return _interrupt(d.cause, d.signal)


FAILURE_TEXT: dict[FailureKind, Callable[[Failure], str]] = {
    FailureKind.NOT_HEARD: _not_heard,
    FailureKind.UNSUPPORTED_AUTOPILOT: lambda f: f"vehicle {f.sysid}: {data_as(f, fd.UnsupportedAutopilot).error}",
    FailureKind.PREFLIGHT_TIMEOUT: _preflight,
    FailureKind.ARM_TIMEOUT: _arm_timeout,
    FailureKind.TAKEOFF_TIMEOUT: _takeoff_timeout,
    FailureKind.FORM_UP_TIMEOUT: _form_up_timeout,
    FailureKind.LAND_TIMEOUT: _land_timeout,
    FailureKind.COMMAND_FAILED: _command_failed,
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
    FailureKind.HOLD_TIMEOUT: lambda f: f"held {data_as(f, fd.HoldTimeout).timeout_s:.0f} s with no command: landed",
}


def failure_text(f: Failure) -> str:
    return FAILURE_TEXT[f.kind](f)


def result_text(r: MissionResult) -> str:
    """Why the mission ended: its failure, or how many vehicles it landed."""
    if r.failure is not None:
        return failure_text(r.failure)
    return f"formation flown, {r.landed} vehicles landed"


def verb(a: Action) -> str:
    """The bus verb of an action (``arm``, ``takeoff``, ``set_mode``, ...)."""
    return "arm" if a.kind is ActionKind.TAKEOFF_MODE else a.kind.value


def _hold_cause(n: Notice) -> str:
    d, cause = n.data, n.data["cause"]
    if cause is HoldCause.TAKEN_OVER:
        sysids, v = d["sysids"], verb(d["action"])
        return (f"vehicle {sysids[0]} taken over by the operator ({v})" if len(sysids) == 1
                else f"{v} for every vehicle by the operator")
    return {HoldCause.OPERATOR: "requested by the operator",
            HoldCause.FLIGHT_COMPLETE: "the formation holds (land, RTL or start again)",
            HoldCause.REACQUIRED: "vehicles found flying when the ground station started"}[cause]


THEN_TEXT = {Phase.HOLD: "hold", Phase.LAND: "land", Phase.FORM_UP: "formation",
             Phase.AIRBORNE: "start formation, hold or land"}

def problems_text(problems: dict[int, Sequence[object]]) -> str:
    """``vehicle 2: no GPS 3D fix, pre-arm checks failing; vehicle 3: ...``"""
    return "; ".join(f"vehicle {s}: {', '.join(getattr(w, 'value', str(w)) for w in why)}"
                     for s, why in sorted(problems.items()))


def _failed(n: Notice) -> str:
    assert n.failure is not None
    quiet = n.failure.kind in HOLD_SAYING or n.data.get("holding") == []  # said, or nothing flies to hold
    return f"FAILED: {failure_text(n.failure)}" + ("" if quiet else "; every vehicle holds")


def _offsets(n: Notice) -> str:
    return "offsets now " + ", ".join(f"{s}: ({dx:g}, {dy:g})" for s, (dx, dy) in sorted(n.data["offsets"].items()))


NOTICE_TEXT: dict[NoticeKind, Callable[[Notice], str]] = {
    NoticeKind.PHASE: lambda n: f"phase {n.data['phase']}",
    NoticeKind.ALL_HEARD: lambda n: f"all {n.data['n']} vehicles heard",
    NoticeKind.PREFLIGHT_PASSED: lambda n: ("preflight passed: ready (arm, take off)" if n.data.get("waiting")
                                            else "preflight passed"),
    NoticeKind.ALL_ARMED: lambda n: f"all {n.data['n']} vehicles armed",
    NoticeKind.VEHICLE_UP: lambda n: f"vehicle {n.sysid} up at {n.data['alt_m']:.1f} m",
    NoticeKind.ALL_UP: lambda n: ("all vehicles up: airborne (start formation, hold, land)" if n.data.get("waiting")
                                  else "all vehicles up"),
    NoticeKind.FLIGHT_COMPLETE: lambda n: f"formation flight of {n.data['duration_s']:.0f} s complete",
    NoticeKind.ALL_DOWN: lambda n: f"all {n.data['n']} vehicles down: ready",
    NoticeKind.DISARMED_ON_GROUND: lambda n: (f"vehicle{'s' if len(n.data['sysids']) > 1 else ''} "
                                              f"{', '.join(map(str, n.data['sysids']))} disarmed on the ground: ready"),
    NoticeKind.LINK_LOST_WAITING: lambda n: f"vehicle {n.sysid}: link lost (no HEARTBEAT); waiting for the fleet",
    NoticeKind.HOLD: lambda n: f"hold: {_hold_cause(n)}" + (
        f"; landing in {n.data['timeout_s']:.0f} s unless told (start_formation resumes, land lands)"
        if n.data.get("timeout_s") is not None else ""),
    NoticeKind.LANDING: lambda n: _land_cause(n.data),
    NoticeKind.INTERRUPTED: lambda n: f"{_interrupt(n.data['cause'], n.data['signal'])}: landing the fleet",
    NoticeKind.OFFSETS: _offsets,
    NoticeKind.WAITING: lambda n: "waiting: " + (problems_text(n.data["problems"]) or "nothing"),
    NoticeKind.REFUSED: lambda n: f"{_command_failed(n.data['refusal'])}; retrying in {n.data['retry_in_s']:g} s",
    NoticeKind.REACQUIRED: lambda n: (f"found vehicles {', '.join(map(str, n.data['airborne']))} already flying: "
                                      f"taken over as they are ({THEN_TEXT.get(n.data['then'], 'hold')})"),
    NoticeKind.LEADER_CHANGED: lambda n: (f"leader {n.data['old']} out of the formation "
                                          f"({n.data['failure'].kind.value.replace('_', ' ')}): vehicle "
                                          f"{n.data['new']} leads, followers {n.data['followers']} form up around it"),
    NoticeKind.FOLLOWER_DROPPED: lambda n: (f"follower {n.sysid} out of the formation "
                                            f"({n.data['failure'].kind.value.replace('_', ' ')}): its slot stays "
                                            f"empty, followers {n.data['followers']} fly on"),
    NoticeKind.FOLLOWER_READMITTED: lambda n: (f"vehicle {n.sysid} re-admitted as a follower: its slot is "
                                               f"({n.data['slot'][0]:g}, {n.data['slot'][1]:g}) m, followers "
                                               f"{n.data['followers']}"),
    NoticeKind.FAILED: _failed,
    NoticeKind.FINISHED: lambda n: ("OK: " if n.data["ok"] else "stopped: ") + result_text(
        MissionResult(n.data["ok"], n.failure, landed=n.data["landed"])),
}


def describe(n: Notice) -> str:
    """One line for a mission event."""
    return NOTICE_TEXT[n.kind](n)


def altitudes_text(mission: Ctx) -> str:
    """Per-vehicle altitude above home for progress lines: ``v1 3.2m v2 3.0m v3 -``."""
    out = []
    for s in mission.roster.sysids:
        alt = mission.obs[s].relative_alt_m
        out.append(f"v{s} -" if alt is None else f"v{s} {max(alt, 0.0) + 0.0:.1f}m")
    return " ".join(out)


def status_line(mission: Ctx, now_s: float) -> str:
    """The progress line: time, phase, formation time and errors, or altitudes."""
    t = 0.0 if mission.started_s is None else now_s - mission.started_s
    parts = [f"t={t:7.1f}s", f"{mission.phase.value:<9}"]
    active = mission.phase in ACTIVE_CONTROL
    start = mission.flight.formation_start_s
    if start is not None and active:
        parts.append(f"formation {now_s - start:6.1f}s")
    for s, e in sorted(mission.flight.record.latest_error_m(mission.roster.followers).items()) if active else ():
        parts.append(f"f{s} |e|={e:6.3f}m")
    if mission.phase in ALTITUDE_PHASES:
        parts.append(altitudes_text(mission))
    return "  ".join(parts)


# -- replies -------------------------------------------------------------------------------------
_REQUEST = {"arm": "arm", "takeoff": "takeoff", "start_formation": "start_formation", "hold": "hold", "land": "land",
            "rtl": "RTL", "set_shape": "set_shape", "readmit": "readmit"}
_ALREADY = {("arm", Phase.ARMED): "already armed", ("arm", Phase.ARM): "arming already",
            ("land", Phase.LAND): "landing already", ("rtl", Phase.LAND): "returning already"}
_WRONG_PHASE: dict[PhaseRefusal, Callable[[str], str]] = {
    PhaseRefusal.NOT_ON_GROUND: lambda r: ("not on the ground and ready" if r == "arm"
                                           else "the fleet is not on the ground"),
    PhaseRefusal.FLYING_FORMATION: lambda r: "already flying in formation",
    PhaseRefusal.NOT_AIRBORNE: lambda r: "take off first",
    PhaseRefusal.OVER: lambda r: "the mission is over",
    PhaseRefusal.NOTHING_FLYING: lambda r: "nothing is flying",
    PhaseRefusal.NOTHING_TO_LAND: lambda r: "nothing to land",
    PhaseRefusal.NOT_IN_FORMATION: lambda r: "the formation is not flying",
}


def _done(d: Mapping[str, Any]) -> str:
    r, n = d["request"], d.get("n")
    if r == "arm":
        return f"arming {n} vehicles: all vehicles armed"
    if r == "takeoff":
        alts = "/".join(f"{a:g}" for a in d["alt_m"])
        return f"taking off {n} vehicles to {alts} m: NAV_TAKEOFF accepted by every vehicle"
    if r == "hold":
        return f"holding {n} vehicles: every vehicle holds"
    if r in ("land", "rtl"):
        what = "RTL" if r == "rtl" else "LAND"
        return f"{'returning' if r == 'rtl' else 'landing'} {n} vehicles: {what} accepted by every vehicle"
    sysids = d.get("sysids", ())
    return f"{verb(d['action'])} accepted by vehicle{'s' if len(sysids) > 1 else ''} {', '.join(map(str, sysids))}"


def _not_ready(d: Mapping[str, Any]) -> str:
    why = (f"vehicles {d['missing']} not heard" if d["missing"] else problems_text(dict(d["problems"])) or "preflight")
    return f"{_REQUEST[d['request']]}: not ready ({why})"


REPLY_TEXT: dict[ReplyKind, Callable[[Mapping[str, Any]], str]] = {
    ReplyKind.DONE: _done,
    ReplyKind.STARTED: lambda d: f"{d['request']} (in progress)",
    ReplyKind.ALREADY: lambda d: _ALREADY.get((d["request"], d["phase"]), "already"),
    ReplyKind.FORMATION_STARTED: lambda d: (f"{'formation resumed' if d['resumed'] else 'formation started'}: "
                                            f"{d['followers']} followers forming up on leader {d['leader']}"),
    ReplyKind.OFFSETS_SET: lambda d: "offsets set",
    ReplyKind.READMITTED: lambda d: (f"vehicle {d['sysid']} re-admitted: flying to its slot "
                                     f"({d['slot'][0]:g}, {d['slot'][1]:g}) m"),
    ReplyKind.AUTOMATIC: lambda d: (f"{_REQUEST[d['request']]}: the mission runs automatically (headless); "
                                    "start gcs with the TUI for an operator-driven mission"),
    ReplyKind.NOT_READY: _not_ready,
    ReplyKind.FAILED_AIRBORNE: lambda d: (f"{_REQUEST[d['request']]}: the mission failed with vehicles in the air; "
                                          "land or RTL first"),
    ReplyKind.WRONG_PHASE: lambda d: (f"{_REQUEST[d['request']]}: {_WRONG_PHASE[d['why']](d['request'])} "
                                      f"(phase {d['phase'].value})"),
    ReplyKind.VEHICLES_DOWN: lambda d: f"{d['request']}: vehicles {list(d['sysids'])} are not flying",
    ReplyKind.NO_OFFSETS: lambda d: f"set_shape: no offset for followers {list(d['missing'])}",
    ReplyKind.BAD_SLOTS: lambda d: (f"readmit: vehicle {d['sysid']}: {d['problem']}" if d["request"] == "readmit"
                                    else f"{d['request']}: {d['problem']}"),
    ReplyKind.IN_FORMATION: lambda d: f"readmit: vehicle {d['sysid']} is in the formation",
    ReplyKind.NEVER_FLEW: lambda d: f"readmit: vehicle {d['sysid']} never flew in this formation",
    ReplyKind.NOT_IN_FLEET: lambda d: (f"vehicle {d['sysid']} is not in this fleet "
                                       f"(vehicles {', '.join(map(str, d['fleet']))})"),
    ReplyKind.NOT_HEARD: lambda d: f"vehicle {d['sysid']}: not heard yet (no HEARTBEAT)",
    ReplyKind.NO_AUTOPILOT: lambda d: f"vehicle {d['sysid']}: {d['error']}",
    ReplyKind.LINK_LOST: lambda d: f"vehicle {d['sysid']}: link lost (no HEARTBEAT)",
    ReplyKind.NOT_FLYING: lambda d: (f"readmit: vehicle {d['sysid']} is not flying (take it off first: takeoff for "
                                     f"vehicle {d['sysid']})"),
    ReplyKind.COMMAND_FAILED: lambda d: "; ".join(failure_text(f) for f in d["failures"]),
    ReplyKind.MISSION_FAILED: lambda d: failure_text(d["failure"]) if d.get("failure") else "the mission failed",
}


def reply_text(r: Reply) -> str:
    """The answer to an operator request, in one line."""
    return REPLY_TEXT[r.kind](r.data)
