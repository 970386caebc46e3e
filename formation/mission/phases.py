"""The mission's phases, what moves it between them, and THE transition table.

    connect → preflight → arm → takeoff → form_up → fly → land → done        (automatic)
    connect → preflight → ready ⇄ arm/armed → takeoff → airborne ⇄ form_up → fly → hold → land → ready
                                                                                     (operator)
    any failure → failed (every airborne vehicle holds: BRAKE / AUTO.LOITER)

``TRANSITIONS[(phase, trigger)]`` is either the next phase, ``STAY`` (the request changes the
phase's data, not the phase) or a ``Decision``: one of the few points where the automatic and
the operator-driven missions differ; a ``policy.Policy`` maps each decision to a phase (or STAY). A
request whose ``(phase, trigger)`` is not in the table is refused.
"""

from __future__ import annotations

import enum
from typing import Final


class Phase(enum.Enum):
    CONNECT = "connect"  # every configured vehicle heard (HEARTBEAT from its autopilot)
    PREFLIGHT = "preflight"  # every vehicle ready to arm; then the formation frame is frozen
    READY = "ready"  # operator: preflight passed, on the ground, waiting
    ARM = "arm"  # take-off mode and ARM, per vehicle
    ARMED = "armed"  # operator: armed on the ground, waiting
    TAKEOFF = "takeoff"  # NAV_TAKEOFF, each after its stagger; no setpoint before everyone is up
    AIRBORNE = "airborne"  # operator: everyone up, hovering, no setpoints
    FORM_UP = "form_up"  # the law runs, the leader holds the trajectory's start at rest
    FLY = "fly"  # the leader tracks the trajectory, the followers run the law
    HOLD = "hold"  # operator: told to hold (BRAKE / AUTO.LOITER)
    LAND = "land"  # LAND (or RTL) on every vehicle
    DONE = "done"
    FAILED = "failed"


ACTIVE_CONTROL: Final = frozenset({Phase.FORM_UP, Phase.FLY})
"""Phases that send setpoints (and check positions and modes)."""

LINK_CHECKED: Final = frozenset(Phase) - {Phase.CONNECT, Phase.LAND, Phase.DONE, Phase.FAILED}
"""Phases in which a lost vehicle is a failure (READY: wait for it again instead)."""

ALTITUDE_PHASES: Final = frozenset({Phase.ARM, Phase.TAKEOFF, Phase.LAND, Phase.AIRBORNE, Phase.HOLD, Phase.FAILED})
"""Phases whose progress lines show altitudes."""


class Trigger(enum.Enum):
    ALL_HEARD = "all_heard"
    PREFLIGHT_PASSED = "preflight_passed"
    ARMED = "armed"
    ARMED_FOR_TAKEOFF = "armed_for_takeoff"  # armed, and the operator asked to take off meanwhile
    ALL_UP = "all_up"
    FORMED = "formed"
    FLIGHT_COMPLETE = "flight_complete"
    ALL_DOWN = "all_down"
    DISARMED = "disarmed"
    LINK_LOST = "link_lost"
    LAND_TIMEOUT = "land_timeout"
    HOLD_TIMEOUT = "hold_timeout"
    FOUND_AIRBORNE = "found_airborne"  # preflight found vehicles already flying (a restarted gcs): hold them
    FOUND_AIRBORNE_LAND = "found_airborne_land"  # ... and the plan lands them
    FOUND_AIRBORNE_FLY = "found_airborne_fly"  # ... all of them, and the plan flies the formation
    FAILOVER = "failover"  # the leader was lost and a successor leads: form up again around it
    LEADER_LANDED = "leader_landed"  # an external leader is down and the plan lands the followers
    FAILURE = "failure"
    INTERRUPT = "interrupt"
    REQ_ARM = "arm"
    REQ_TAKEOFF = "takeoff"
    REQ_START = "start_formation"
    REQ_HOLD = "hold"
    REQ_LAND = "land"


class Decision(enum.Enum):
    AFTER_PREFLIGHT = "after_preflight"  # automatic: arm; operator: ready
    AFTER_ARM = "after_arm"  # automatic: take off; operator: armed (or take off if asked)
    AFTER_TAKEOFF = "after_takeoff"  # automatic: form up; operator: airborne
    AFTER_FLIGHT = "after_flight"  # automatic: land; operator: hold
    AFTER_LANDING = "after_landing"  # automatic: done; operator: ready
    ON_LAND_TIMEOUT = "on_land_timeout"  # automatic: done (failed); operator: failed (holds)
    ON_HOLD_REQUEST = "on_hold_request"  # both: hold (the automatic run pauses, it does not fail)
    AFTER_REACQUIRE = "after_reacquire"  # found flying: automatic: hold; operator: airborne
    AFTER_REACQUIRE_LAND = "after_reacquire_land"  # found flying, the plan lands: automatic: land; operator: airborne
    AFTER_REACQUIRE_FLY = "after_reacquire_fly"  # found flying, the plan flies: automatic: form up; operator: airborne
    ON_HOLD_TIMEOUT = "on_hold_timeout"  # automatic: land (nobody said anything); operator: stay


class Stay(enum.Enum):
    STAY = "stay"


STAY: Final = Stay.STAY
Target = Phase | Decision | Stay

_FLYING = (Phase.TAKEOFF, Phase.AIRBORNE, Phase.FORM_UP, Phase.FLY, Phase.LAND, Phase.HOLD, Phase.FAILED)
_LANDABLE = (Phase.ARM, Phase.ARMED, Phase.TAKEOFF, Phase.AIRBORNE, Phase.FORM_UP, Phase.FLY, Phase.HOLD,
             Phase.FAILED, Phase.LAND)


def _table() -> dict[tuple[Phase, Trigger], Target]:
    t: dict[tuple[Phase, Trigger], Target] = {
        (Phase.CONNECT, Trigger.ALL_HEARD): Phase.PREFLIGHT,
        (Phase.PREFLIGHT, Trigger.PREFLIGHT_PASSED): Decision.AFTER_PREFLIGHT,
        (Phase.PREFLIGHT, Trigger.FOUND_AIRBORNE): Decision.AFTER_REACQUIRE,
        (Phase.PREFLIGHT, Trigger.FOUND_AIRBORNE_LAND): Decision.AFTER_REACQUIRE_LAND,
        (Phase.PREFLIGHT, Trigger.FOUND_AIRBORNE_FLY): Decision.AFTER_REACQUIRE_FLY,
        (Phase.READY, Trigger.LINK_LOST): Phase.CONNECT,
        (Phase.READY, Trigger.REQ_ARM): Phase.ARM,
        (Phase.FAILED, Trigger.REQ_ARM): Phase.ARM,
        (Phase.READY, Trigger.REQ_TAKEOFF): Phase.ARM,
        (Phase.FAILED, Trigger.REQ_TAKEOFF): Phase.ARM,
        (Phase.ARM, Trigger.REQ_TAKEOFF): STAY,  # arming already: take off once armed
        (Phase.ARM, Trigger.ARMED): Decision.AFTER_ARM,
        (Phase.ARM, Trigger.ARMED_FOR_TAKEOFF): Phase.TAKEOFF,
        (Phase.ARMED, Trigger.REQ_TAKEOFF): Phase.TAKEOFF,
        (Phase.ARMED, Trigger.DISARMED): Phase.READY,
        (Phase.TAKEOFF, Trigger.ALL_UP): Decision.AFTER_TAKEOFF,
        (Phase.AIRBORNE, Trigger.REQ_START): Phase.FORM_UP,
        (Phase.HOLD, Trigger.REQ_START): Phase.FORM_UP,
        (Phase.FORM_UP, Trigger.FORMED): Phase.FLY,
        (Phase.FORM_UP, Trigger.FAILOVER): Phase.FORM_UP,
        (Phase.FLY, Trigger.FAILOVER): Phase.FORM_UP,
        (Phase.FORM_UP, Trigger.LEADER_LANDED): Phase.LAND,
        (Phase.FLY, Trigger.LEADER_LANDED): Phase.LAND,
        (Phase.FLY, Trigger.FLIGHT_COMPLETE): Decision.AFTER_FLIGHT,
        (Phase.LAND, Trigger.ALL_DOWN): Decision.AFTER_LANDING,
        (Phase.LAND, Trigger.LAND_TIMEOUT): Decision.ON_LAND_TIMEOUT,
        (Phase.HOLD, Trigger.HOLD_TIMEOUT): Decision.ON_HOLD_TIMEOUT,
        (Phase.CONNECT, Trigger.INTERRUPT): Phase.DONE,
        (Phase.PREFLIGHT, Trigger.INTERRUPT): Phase.DONE,
    }
    for p in _FLYING:
        t[(p, Trigger.REQ_HOLD)] = Decision.ON_HOLD_REQUEST
    for p in _LANDABLE:
        t[(p, Trigger.REQ_LAND)] = Phase.LAND
    for p in Phase:
        if p not in (Phase.FAILED, Phase.DONE):
            t[(p, Trigger.FAILURE)] = Phase.FAILED
        if p not in (Phase.CONNECT, Phase.PREFLIGHT, Phase.LAND, Phase.DONE):
            t[(p, Trigger.INTERRUPT)] = Phase.LAND
    return t


TRANSITIONS: Final[dict[tuple[Phase, Trigger], Target]] = _table()
