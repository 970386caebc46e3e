"""The two ways to run the mission, as data over the one machine (``phases.TRANSITIONS``).

- ``AUTOMATIC`` (``gcs --headless``, the offline simulator): every phase follows by itself;
  the operator can land early, hold (the run pauses: the fleet holds; ``start_formation`` resumes
  the flight where it was, ``land`` lands, and after ``hold_timeout_s`` with no word it lands) or
  command a vehicle directly; the mission finishes by itself;
- ``OPERATOR`` (the TUI's): connect and preflight run by themselves, then each phase waits
  for a request; the mission never finishes by itself (the operator quits).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from formation.mission.phases import STAY, Decision, Phase, Stay, Trigger


@dataclass(frozen=True)
class Policy:
    name: str
    decisions: Mapping[Decision, Phase | Stay]
    requests: frozenset[Trigger]  # the phase requests it takes (others are refused)
    finishes: bool  # ends by itself (done, or failed once the holds are acknowledged)
    only_in: Mapping[Trigger, frozenset[Phase]] = field(default_factory=dict)  # requests taken in these phases only

    def takes(self, trigger: Trigger, phase: Phase) -> bool:
        return trigger in self.requests and phase in self.only_in.get(trigger, frozenset(Phase))


AUTOMATIC = Policy(
    "automatic",
    {
        Decision.AFTER_PREFLIGHT: Phase.ARM,
        Decision.AFTER_ARM: Phase.TAKEOFF,
        Decision.AFTER_TAKEOFF: Phase.FORM_UP,
        Decision.AFTER_FLIGHT: Phase.LAND,
        Decision.AFTER_LANDING: Phase.DONE,
        Decision.ON_LAND_TIMEOUT: Phase.DONE,  # do not hold in the air after a slow landing: report and stop
        Decision.ON_HOLD_REQUEST: Phase.HOLD,
        Decision.ON_HOLD_TIMEOUT: Phase.LAND,  # a hold is never the end state with nobody in charge
        Decision.AFTER_REACQUIRE: Phase.HOLD,  # plan.reacquire "hold" (or "formation" with a vehicle down)
        Decision.AFTER_REACQUIRE_LAND: Phase.LAND,
        Decision.AFTER_REACQUIRE_FLY: Phase.FORM_UP,  # on to the formation at once: nobody is braked first
    },
    frozenset({Trigger.REQ_HOLD, Trigger.REQ_LAND, Trigger.REQ_START}),
    finishes=True,
    only_in={Trigger.REQ_START: frozenset({Phase.HOLD})},  # it starts the formation by itself; this resumes it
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
        Decision.ON_HOLD_TIMEOUT: STAY,  # the operator is there: hover until told
        Decision.AFTER_REACQUIRE: Phase.AIRBORNE,  # start formation, hold or land: the operator's call
        Decision.AFTER_REACQUIRE_LAND: Phase.AIRBORNE,
        Decision.AFTER_REACQUIRE_FLY: Phase.AIRBORNE,
    },
    frozenset({Trigger.REQ_ARM, Trigger.REQ_TAKEOFF, Trigger.REQ_START, Trigger.REQ_HOLD, Trigger.REQ_LAND}),
    finishes=False,
)
