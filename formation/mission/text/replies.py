"""The words for the answers to operator requests (``reply_text``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from formation.mission.effects import PhaseRefusal, Reply, ReplyKind
from formation.mission.phases import Phase
from formation.mission.text.failures import failure_text, problems_text, verb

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
    ReplyKind.NUDGED: lambda d: f"leader {d['sysid']} flown by the virtual stick",
    ReplyKind.LEADER_EXTERNAL: lambda d: (f"{d['request']}: leader {d['sysid']} flies itself (kind \"external\"): "
                                          "its own pilot or mission flies it"),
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

