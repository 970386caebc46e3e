"""English for the typed mission events, failures and results: used only at the edges (the
CLI's progress lines, the bus's events, reports). Nothing decides anything from this text."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from formation.mission.effects import Failure, FailureKind, Notice, NoticeKind

if TYPE_CHECKING:
    from formation.mission.machine import Mission

HOLD_SAYING = frozenset({FailureKind.LINK_LOST, FailureKind.POSITION_STALE, FailureKind.LEFT_MODE,
                         FailureKind.OPERATOR_HOLD})
"""Failures whose own text already says who holds."""


def _who(leader: bool) -> str:
    return "every follower holds" if leader else "the fleet holds"


def failure_text(f: Failure) -> str:
    d, s = f.data, f.sysid
    k = f.kind
    if k is FailureKind.NOT_HEARD:
        return f"vehicles {list(d['missing'])} not heard within {d['timeout_s']:.0f} s"
    if k is FailureKind.UNSUPPORTED_AUTOPILOT:
        return f"vehicle {s}: {d['error']}"
    if k is FailureKind.PREFLIGHT_TIMEOUT:
        return f"preflight not passed within {d['timeout_s']:.0f} s: {problems_text(d['problems'])}"
    if k is FailureKind.ARM_TIMEOUT:
        return "arming did not complete"
    if k is FailureKind.TAKEOFF_TIMEOUT:
        return f"takeoff not complete within {d['timeout_s']:.0f} s: vehicles {list(d['down'])}"
    if k is FailureKind.FORM_UP_TIMEOUT:
        return f"form-up not reached within {d['timeout_s']:.0f} s (vehicle {s} |e|={d['error_m']:.2f} m)"
    if k is FailureKind.LAND_TIMEOUT:
        within = f" within {d['timeout_s']:.0f} s" if d.get("timeout_s") is not None else ""
        return f"landing not complete{within}: vehicles {list(d['airborne'])}"
    if k is FailureKind.COMMAND_FAILED:
        return f"vehicle {s}: {d['command']} failed: {d['detail']}"
    if k is FailureKind.LINK_LOST:
        if d["leader"]:
            return f"leader {s} lost ({d['why']}); every follower holds"
        return f"vehicle {s}: link lost ({d['why']}); follower {s} cannot be commanded, the whole fleet holds"
    if k is FailureKind.POSITION_STALE:
        hb = d["heartbeat_age_s"]
        heard = f"last HEARTBEAT {hb:.1f} s ago" if hb != float("inf") else "no HEARTBEAT"
        return (f"{d['role']} {s} position telemetry stale (no GLOBAL_POSITION_INT for {d['age_s']:.1f} s, "
                f"{heard}); {_who(d['leader'])}")
    if k is FailureKind.LEFT_MODE:
        text = f"{d['role']} {s} left {d['wanted']} (now {d['mode']}); {_who(d['leader'])}"
        return text + (f'; vehicle {s} said "{d["said"]}"' if d.get("said") else "")
    if k is FailureKind.VEHICLE_EXITED:
        return f"vehicle_sim {s} exited with status {d['returncode']}"
    if k is FailureKind.OPERATOR_HOLD:
        return f"hold {d['reason']}"
    if k is FailureKind.OPERATOR_LAND:
        return f"{d['what']} {d['reason']} before the formation flight ended"
    if k is FailureKind.INTERRUPTED:
        return str(d["reason"])
    raise AssertionError(k)  # pragma: no cover


def problems_text(problems: dict[int, Sequence[object]]) -> str:
    """``vehicle 2: no GPS 3D fix, pre-arm checks failing; vehicle 3: ...``"""
    return "; ".join(f"vehicle {s}: {', '.join(getattr(w, 'value', str(w)) for w in why)}"
                     for s, why in sorted(problems.items()))


def describe(n: Notice) -> str:
    """One line for a mission event."""
    d, k = n.data, n.kind
    if k is NoticeKind.PHASE:
        return f"phase {d['phase']}"
    if k is NoticeKind.ALL_HEARD:
        return f"all {d['n']} vehicles heard"
    if k is NoticeKind.PREFLIGHT_PASSED:
        return "preflight passed: ready (arm, take off)" if d.get("waiting") else "preflight passed"
    if k is NoticeKind.ALL_ARMED:
        return f"all {d['n']} vehicles armed"
    if k is NoticeKind.VEHICLE_UP:
        return f"vehicle {n.sysid} up at {d['alt_m']:.1f} m"
    if k is NoticeKind.ALL_UP:
        return "all vehicles up: airborne (start formation, hold, land)" if d.get("waiting") else "all vehicles up"
    if k is NoticeKind.FLIGHT_COMPLETE:
        return f"formation flight of {d['duration_s']:.0f} s complete"
    if k is NoticeKind.ALL_DOWN:
        return f"all {d['n']} vehicles down: ready"
    if k is NoticeKind.DISARMED_ON_GROUND:
        return f"vehicles {list(d['sysids'])} disarmed on the ground: ready"
    if k is NoticeKind.LINK_LOST_WAITING:
        return f"vehicle {n.sysid}: link lost (no HEARTBEAT); waiting for the fleet"
    if k is NoticeKind.HOLD:
        return f"hold: {d['why']}"
    if k is NoticeKind.LANDING:
        return f"{d['what']} {d['reason']}"
    if k is NoticeKind.INTERRUPTED:
        return f"{d['reason']}: landing the fleet"
    if k is NoticeKind.OFFSETS:
        return "offsets now " + ", ".join(f"{s}: ({dx:g}, {dy:g})" for s, (dx, dy) in sorted(d["offsets"].items()))
    if k is NoticeKind.FAILED:
        assert n.failure is not None
        reason = failure_text(n.failure)
        return f"FAILED: {reason}" + ("" if n.failure.kind in HOLD_SAYING else "; every vehicle holds")
    if k is NoticeKind.FINISHED:
        return ("OK: " if d["ok"] else "stopped: ") + str(d["reason"])
    raise AssertionError(k)  # pragma: no cover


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
    for s, e in sorted(mission.record.latest_error_m().items()) if active else ():
        parts.append(f"f{s} |e|={e:6.3f}m")
    if mission.phase in ALTITUDE_PHASES:
        parts.append(altitudes_text(mission))
    return "  ".join(parts)
