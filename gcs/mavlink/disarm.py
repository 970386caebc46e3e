"""The autopilots' auto-disarm, seen from the ground station. Sans-IO.

Armed on the ground without taking off, ArduPilot disarms after DISARM_DELAY and PX4 after
COM_DISARM_PRFLT (``AutopilotAdapter.auto_disarm_delay_s``, both 10 s by default). The watch
counts how long each vehicle has been armed on the ground (station clock: sim seconds when
simulated, so it runs at the vehicles' speed) and says when one disarmed by itself: disarmed
on the ground after about its delay (an operator's disarm well before it is not one). It reads
the vehicle's state, not its STATUSTEXT: the text is English for people, and may be lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field

AUTO_DISARM_GRACE_S = 1.5  # a disarm this close to the delay counts as the auto-disarm (1 Hz HEARTBEAT)


@dataclass(frozen=True)
class DisarmCountdown:
    """One vehicle at one instant: seconds until it disarms itself (None: not armed on the
    ground, or its delay is unknown), and whether it has just done so."""

    remaining_s: float | None = None
    auto_disarmed: bool = False


@dataclass
class AutoDisarmWatch:
    since_s: dict[int, float] = field(default_factory=dict)  # sysid -> station time armed on the ground

    def update(self, sysid: int, now_s: float, *, armed: bool, on_ground: bool,
               delay_s: float | None) -> DisarmCountdown:
        """One vehicle's state at ``now_s`` (call it for every vehicle, in time order)."""
        if armed and on_ground:
            start = self.since_s.setdefault(sysid, now_s)
            if delay_s is None:
                return DisarmCountdown()
            return DisarmCountdown(remaining_s=max(0.0, delay_s - (now_s - start)))
        start_s = self.since_s.pop(sysid, None)
        if start_s is None or armed or not on_ground or delay_s is None:
            return DisarmCountdown()  # took off, or was never armed on the ground
        return DisarmCountdown(auto_disarmed=now_s - start_s >= delay_s - AUTO_DISARM_GRACE_S)
