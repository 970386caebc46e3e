"""The two ways to run the mission, as data over the one machine (``phases.TRANSITIONS``).

- ``AUTOMATIC`` (``gcs --headless``, the offline simulator): every phase follows by itself;
  the operator can only land early, hold (which ends the run: the fleet holds) or command a
  vehicle directly; the mission finishes by itself;
- ``OPERATOR`` (the TUI's): connect and preflight run by themselves, then each phase waits
  for a request; the mission never finishes by itself (the operator quits).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from formation.mission.phases import Decision, Phase, Trigger


@dataclass(frozen=True)
class Policy:
    name: str
    decisions: Mapping[Decision, Phase]
    requests: frozenset[Trigger]  # the phase requests it takes (others are refused)
    finishes: bool  # ends by itself (done, or failed once the holds are acknowledged)


AUTOMATIC = Policy(
    "automatic",
    {
        Decision.AFTER_PREFLIGHT: Phase.ARM,
        Decision.AFTER_ARM: Phase.TAKEOFF,
        Decision.AFTER_TAKEOFF: Phase.FORM_UP,
        Decision.AFTER_FLIGHT: Phase.LAND,
        Decision.AFTER_LANDING: Phase.DONE,
        Decision.ON_LAND_TIMEOUT: Phase.DONE,  # do not hold in the air after a slow landing: report and stop
        Decision.ON_HOLD_REQUEST: Phase.FAILED,
    },
    frozenset({Trigger.REQ_HOLD, Trigger.REQ_LAND}),
    finishes=True,
)

OPERATOR = Policy(
    "operator",
    {
        Decision.AFTER_PREFLIGHT: Phase.READY,
        Decision.AFTER_ARM: Phase.ARMED,
        Decision.AFTER_TAKEOFF: Phase.AIRBORNE,
        Decision.AFTER_FLIGHT: Phase.HOLD,
        Decision.AFTER_LANDING: Phase.READY,
        Decision.ON_LAND_TIMEOUT: Phase.FAILED,
        Decision.ON_HOLD_REQUEST: Phase.HOLD,
    },
    frozenset({Trigger.REQ_ARM, Trigger.REQ_TAKEOFF, Trigger.REQ_START, Trigger.REQ_HOLD, Trigger.REQ_LAND}),
    finishes=False,
)
