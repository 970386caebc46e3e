"""English for the typed mission events, failures and results: used only at the edges (the
CLI's progress lines, the bus's events, reports). Nothing decides anything from this text."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from formation.mission.effects import Failure, FailureKind, Notice, NoticeKind

if TYPE_CHECKING:
    from formation.mission.machine import Mission

HOLD_SAYING = frozenset({FailureKind.LINK_LOST, FailureKind.POSITION_STALE, FailureKind.LEFT_MODE, FailureKind.FELL_OUT,
                         FailureKind.TOO_CLOSE,
                         FailureKind.OPERATOR_HOLD})
"""Failures whose own text already says who holds."""


def _who(leader: bool) -> str:
    return "every follower holds" if leader else "the fleet holds"


VERBS = {"arm": "arm", "disarm": "disarm", "takeoff": "take off", "takeoff_mode": "switch to its take-off mode",
         "velocity_mode": "switch to velocity control", "hold": "hold", "land": "land", "rtl": "return to launch",
         "set_mode": "change mode"}


def _command_failed(f: Failure) -> str:
    d = f.data
    if d.get("said"):  # the vehicle's own reason first: that is what the operator can act on
        verb = VERBS.get(str(d.get("action")), "do it")
        return f"vehicle {f.sysid} refused to {verb}: {d['said']} ({d['command']}: {d['detail']})"
    return f"vehicle {f.sysid}: {d['command']} failed: {d['detail']}"


def _still(f: Failure) -> str:
    refusals = f.data.get("refusals") or []
    return "".join(f"; {_command_failed(r)}" for r in refusals)


def _link_lost(f: Failure) -> str:
    s, d = f.sysid, f.data
    if d["leader"]:
        return f"leader {s} lost ({d['why']}); every follower holds"
    return f"vehicle {s}: link lost ({d['why']}); follower {s} cannot be commanded, the whole fleet holds"


def _stale(f: Failure) -> str:
    d, hb = f.data, f.data["heartbeat_age_s"]
    heard = f"last HEARTBEAT {hb:.1f} s ago" if hb != float("inf") else "no HEARTBEAT"
    return (f"{d['role']} {f.sysid} position telemetry stale (no GLOBAL_POSITION_INT for {d['age_s']:.1f} s, "
            f"{heard}); {_who(d['leader'])}")


def _left_mode(f: Failure) -> str:
    d = f.data
    text = f"{d['role']} {f.sysid} left {d['wanted']} (now {d['mode']}); {_who(d['leader'])}"
    return text + (f'; vehicle {f.sysid} said "{d["said"]}"' if d.get("said") else "")


def _land_timeout(f: Failure) -> str:
    within = f" within {f.data['timeout_s']:.0f} s" if f.data.get("timeout_s") is not None else ""
    return f"landing not complete{within}: vehicles {list(f.data['airborne'])}"


FAILURE_TEXT: dict[FailureKind, Callable[[Failure], str]] = {
    FailureKind.NOT_HEARD: lambda f: f"vehicles {list(f.data['missing'])} not heard within {f.data['timeout_s']:.0f} s",
    FailureKind.UNSUPPORTED_AUTOPILOT: lambda f: f"vehicle {f.sysid}: {f.data['error']}",
    FailureKind.PREFLIGHT_TIMEOUT: lambda f: (f"preflight not passed within {f.data['timeout_s']:.0f} s: "
                                              f"{problems_text(f.data['problems'])}"),
    FailureKind.ARM_TIMEOUT: lambda f: "arming did not complete" + (
        f" within {f.data['timeout_s']:.0f} s" if f.data.get("timeout_s") is not None else "") + _still(f),
    FailureKind.TAKEOFF_TIMEOUT: lambda f: (f"takeoff not complete within {f.data['timeout_s']:.0f} s: "
                                            f"vehicles {list(f.data['down'])}{_still(f)}"),
    FailureKind.FORM_UP_TIMEOUT: lambda f: (f"form-up not reached within {f.data['timeout_s']:.0f} s "
                                            f"(vehicle {f.sysid} |e|={f.data['error_m']:.2f} m)"),
    FailureKind.LAND_TIMEOUT: _land_timeout,
    FailureKind.COMMAND_FAILED: lambda f: _command_failed(f),
    FailureKind.LINK_LOST: _link_lost,
    FailureKind.POSITION_STALE: _stale,
    FailureKind.LEFT_MODE: _left_mode,
    FailureKind.TOO_CLOSE: lambda f: (f"vehicles {f.sysid} and {f.data['other']} {f.data['distance_m']:.2f} m apart "
                                      f"({f.data['soon_m']:.2f} m in 0.5 s; min_separation_m "
                                      f"{f.data['limit_m']:g}): the fleet holds"),
    FailureKind.FELL_OUT: lambda f: (f"{f.data['role']} {f.sysid} {f.data['what']} "
                                     f"{f.data.get('where', 'in the formation')}; "
                                     f"{_who(f.data['leader'])}"
                                     + (f'; vehicle {f.sysid} said "{f.data["said"]}"' if f.data.get("said") else "")),
    FailureKind.VEHICLE_EXITED: lambda f: f"vehicle_sim {f.sysid} exited with status {f.data['returncode']}",
    FailureKind.OPERATOR_HOLD: lambda f: f"hold {f.data['reason']}",
    FailureKind.OPERATOR_LAND: lambda f: f"{f.data['what']} {f.data['reason']} before the formation flight ended",
    FailureKind.INTERRUPTED: lambda f: str(f.data["reason"]),
    FailureKind.HOLD_TIMEOUT: lambda f: f"held {f.data['timeout_s']:.0f} s with no command: landed",
}


def failure_text(f: Failure) -> str:
    return FAILURE_TEXT[f.kind](f)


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
    NoticeKind.HOLD: lambda n: f"hold: {n.data['why']}" + (
        f"; landing in {n.data['timeout_s']:.0f} s unless told (start_formation resumes, land lands)"
        if n.data.get("timeout_s") is not None else ""),
    NoticeKind.LANDING: lambda n: f"{n.data['what']} {n.data['reason']}",
    NoticeKind.INTERRUPTED: lambda n: f"{n.data['reason']}: landing the fleet",
    NoticeKind.OFFSETS: _offsets,
    NoticeKind.WAITING: lambda n: "waiting: " + (problems_text(n.data["problems"]) or "nothing"),
    NoticeKind.REFUSED: lambda n: f"{_command_failed(n.data['refusal'])}; retrying in {n.data['retry_in_s']:g} s",
    NoticeKind.REACQUIRED: lambda n: (f"found vehicles {', '.join(map(str, n.data['airborne']))} already flying: "
                                      f"taken over as they are ({n.data['then']})"),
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
    NoticeKind.FINISHED: lambda n: ("OK: " if n.data["ok"] else "stopped: ") + str(n.data["reason"]),
}


def describe(n: Notice) -> str:
    """One line for a mission event."""
    return NOTICE_TEXT[n.kind](n)


def altitudes_text(mission: Mission) -> str:
    """Per-vehicle altitude above home for progress lines: ``v1 3.2m v2 3.0m v3 -``."""
    out = []
    for s in mission.plan.sysids:
        alt = mission.obs[s].relative_alt_m
        out.append(f"v{s} -" if alt is None else f"v{s} {max(alt, 0.0) + 0.0:.1f}m")
    return " ".join(out)


def status_line(mission: Mission, now_s: float) -> str:
    """The progress line: time, phase, formation time and errors, or altitudes."""
    from formation.mission.phases import ACTIVE_CONTROL, ALTITUDE_PHASES

    t = 0.0 if mission.started_s is None else now_s - mission.started_s
    parts = [f"t={t:7.1f}s", f"{mission.phase.value:<9}"]
    active = mission.phase in ACTIVE_CONTROL
    if mission.formation_start_s is not None and active:
        parts.append(f"formation {now_s - mission.formation_start_s:6.1f}s")
    for s, e in sorted(mission.record.latest_error_m(mission.plan.followers).items()) if active else ():
        parts.append(f"f{s} |e|={e:6.3f}m")
    if mission.phase in ALTITUDE_PHASES:
        parts.append(altitudes_text(mission))
    return "  ".join(parts)
