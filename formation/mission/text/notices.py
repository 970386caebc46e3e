"""The words for the mission's notices (``describe``) and the progress line (``status_line``)."""

from __future__ import annotations

from collections.abc import Callable

from formation.mission.context import Ctx, MissionResult
from formation.mission.effects import AssignCause, Failure, FailureKind, HoldCause, Notice, NoticeKind
from formation.mission.phases import ACTIVE_CONTROL, ALTITUDE_PHASES, Phase
from formation.mission.text.failures import (
    HOLD_SAYING,
    command_failed_text,
    failure_text,
    interrupt_text,
    land_cause_text,
    problems_text,
    result_text,
    verb,
)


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


def _staged(n: Notice) -> str:
    d = n.data
    if d["what"] == "takeoff":
        layers = d["layers"]
        top = max(layers.values())
        higher = ", ".join(f"{s} +{k * d['layer_m']:g} m" for s, k in layers.items() if k)
        return (f"take-off in {top + 1} layers, the highest first (homes closer than the safety radius "
                f"{d['layer_m']:g} m): {higher}")
    waiting = ", ".join(map(str, d["waiting"]))
    if d["what"] == "rtl":
        return f"RTL in turns: vehicles {waiting} hold until their way home is clear of the others"
    return f"landing in turns: vehicles {waiting} hold until nobody below them is within the safety radius"


def _out_why(f: Failure) -> str:
    """Why a vehicle left the formation, short: its failure's kind (an exited process: its status)."""
    return failure_text(f) if f.kind is FailureKind.VEHICLE_EXITED else f.kind.value.replace("_", " ")


def _reacquired(n: Notice) -> str:
    airborne, landing = n.data["airborne"], n.data.get("landing", {})
    said = f"found vehicles {', '.join(map(str, airborne))} already flying: "
    if landing:
        modes = ", ".join(f"{s} in {mode}" for s, mode in landing.items())
        said += f"{modes}: left to land by themselves, watched until down"
        if len(landing) == len(airborne):
            return said
        said += "; the others "
    return said + f"taken over as they are ({THEN_TEXT.get(n.data['then'], 'hold')})"


def _failed(n: Notice) -> str:
    assert n.failure is not None
    quiet = n.failure.kind in HOLD_SAYING or n.data.get("holding") == []  # said, or nothing flies to hold
    return f"FAILED: {failure_text(n.failure)}" + ("" if quiet else "; every vehicle holds")


ASSIGN_CAUSE_TEXT = {AssignCause.FORM_UP: "form-up", AssignCause.SHAPE_CHANGE: "shape change",
                     AssignCause.OPERATOR: "set_shape", AssignCause.FAILOVER: "failover",
                     AssignCause.READMIT: "readmit"}
SHOWN_MOVES = 8  # a 100-vehicle fleet's notice names this many moved followers, then counts the rest


def _slots_assigned(n: Notice) -> str:
    d = n.data
    head = f"slots assigned ({ASSIGN_CAUSE_TEXT[d['cause']]}, least total squared distance)"
    moved = d["moved"]
    if not moved:
        return f"{head}: every follower keeps its slot ({d['cost_m2']:.0f} m²)"
    shown = ", ".join(f"{s} → ({d['slots'][s][0]:g}, {d['slots'][s][1]:g})" for s in moved[:SHOWN_MOVES])
    more = f" and {len(moved) - SHOWN_MOVES} more" if len(moved) > SHOWN_MOVES else ""
    return (f"{head}: {shown}{more} ({len(moved)} of {len(d['slots'])} followers in another slot than given; "
            f"{d['cost_m2']:.0f} m² instead of {d['given_cost_m2']:.0f} m²)")


def _offsets(n: Notice) -> str:
    return "offsets now " + ", ".join(f"{s}: ({dx:g}, {dy:g})" for s, (dx, dy) in sorted(n.data["offsets"].items()))


def _ned_text(c: tuple[float, float, float]) -> str:
    n, e, d = c
    return f"{abs(n):.2f} m {'north' if n >= 0 else 'south'}, {abs(e):.2f} m {'east' if e >= 0 else 'west'}, " \
           f"{abs(d):.2f} m {'below' if d > 0 else 'above'}"


def _aligned(n: Notice) -> str:
    corr = n.data["corrections"]
    head = f"frames aligned to the leader's ({n.data['samples']} samples over {n.data['window_s']:g} s on the ground)"
    if not corr:
        return f"{head}: every vehicle agrees with its home within 0.1 m, nothing corrected"
    return f"{head}: " + "; ".join(f"vehicle {s} read {_ned_text(c)} where it stands, corrected"
                                    for s, c in sorted(corr.items()))


def _not_aligned(n: Notice) -> str:
    if n.data["why"] == "airborne":
        return "frames not aligned: the fleet was found flying (each vehicle flies on its own GPS datum)"
    if n.data["why"] == "leader_airborne":
        return ("frames not aligned: the external leader was already flying (each vehicle flies on its own "
                "GPS datum; start the gcs before the leader takes off to align them)")
    measured = "; ".join(f"vehicle {s} reads {_ned_text(c)} its home" for s, c in sorted(n.data["measured"].items())
                         if any(abs(x) > 0.1 for x in c))
    return ("frames not aligned ([fleet] align_frames = false): each vehicle flies on its own GPS datum"
            + (f"; measured on the ground: {measured}" if measured else ""))


def _sysids_text(sysids: list[int], most: int = 8) -> str:
    shown = ", ".join(map(str, sysids[:most]))
    return shown + (f" and {len(sysids) - most} more" if len(sysids) > most else "")


def _behind_real_time(n: Notice) -> str:
    d = n.data
    sysids, speedup = d["sysids"], d["speedup"]
    lo, hi = d["slowest"], d["fastest_behind"]
    at = f"{lo:.2f}x" if len(sysids) == 1 or hi - lo < 0.005 else f"{lo:.2f}-{hi:.2f}x"
    who = (f"vehicle {sysids[0]}" if len(sysids) == 1
           else f"{len(sysids)} of {d['n']} vehicles ({_sysids_text(sysids)})")
    said = (f"{who} behind real time: {at} for {d['for_s']:.0f} s and more, asked {speedup:g}x")
    if not d["spawned"]:
        return said + " (by their telemetry clocks)"
    return (said + "; this machine cannot run them this fast: fly fewer vehicles, or "
            f"--speedup {speedup / 2:g}, or a higher [fleet] spawn_nice (the followers yield to the gcs and leader)")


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
    NoticeKind.LANDING: lambda n: land_cause_text(n.data["rtl"], n.data["cause"], n.data.get("timeout_s")),
    NoticeKind.INTERRUPTED: lambda n: f"{interrupt_text(n.data['cause'], n.data['signal'])}: landing the fleet",
    NoticeKind.OFFSETS: _offsets,
    NoticeKind.SLOTS_ASSIGNED: _slots_assigned,
    NoticeKind.SHAPE_CHANGED: lambda n: (f"shape change {n.data['index']} of {n.data['of']} at "
                                         f"{n.data['at_s']:g} s of the flight: {n.data['shape']}"),
    NoticeKind.WAITING: lambda n: "waiting: " + (problems_text(n.data["problems"]) or "nothing"),
    NoticeKind.REFUSED: lambda n: f"{command_failed_text(n.data['refusal'])}; retrying in {n.data['retry_in_s']:g} s",
    NoticeKind.REACQUIRED: lambda n: _reacquired(n),
    NoticeKind.LEADER_CHANGED: lambda n: (f"leader {n.data['old']} out of the formation "
                                          f"({_out_why(n.data['failure'])}): vehicle "
                                          f"{n.data['new']} leads, followers {n.data['followers']} form up around it"),
    NoticeKind.FOLLOWER_DROPPED: lambda n: (f"follower {n.sysid} out of the formation "
                                            f"({_out_why(n.data['failure'])}): its slot stays "
                                            f"empty, followers {n.data['followers']} fly on"),
    NoticeKind.STICK: lambda n: ("virtual stick: the leader flown by hand, the trajectory paused" if n.data["taken"]
                                 else "virtual stick let go: the trajectory resumes from where the leader is"),
    NoticeKind.FOLLOWER_READMITTED: lambda n: (f"vehicle {n.sysid} re-admitted as a follower: its slot is "
                                               f"({n.data['slot'][0]:g}, {n.data['slot'][1]:g}) m, followers "
                                               f"{n.data['followers']}"),
    NoticeKind.FRAMES_ALIGNED: _aligned,
    NoticeKind.FRAMES_NOT_ALIGNED: _not_aligned,
    NoticeKind.STAGED: lambda n: _staged(n),
    NoticeKind.FAILED: _failed,
    NoticeKind.BEHIND_REAL_TIME: _behind_real_time,
    NoticeKind.FINISHED: lambda n: ("OK: " if n.data["ok"] else "stopped: ") + result_text(
        MissionResult(n.data["ok"], n.failure, landed=n.data["landed"], left_to_land=n.data.get("left_to_land", 0))),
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

