"""What the TUI works out from bus snapshots over time (pure, no Textual): who is airborne
(asked before quitting), the auto-disarm countdown and log line, and how long the TUI has
waited for a ground station. It decides none of the vehicles' state: airborne, the countdown
and the auto-disarm itself are the station's (``VehicleState``, ``EventKind.AUTO_DISARM``).

Times: the countdown is the station's seconds (sim time when simulated, so it runs at the
vehicles' speed), ``BusSnapshot.now_s`` the client's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gcs.bus.node import BusSnapshot
from gcs.bus.schema import Event, EventKind

QUIT_LAND = "land"  # App.return_value: the operator chose "land and quit"
QUIT_LEAVE = "leave"  # ... "quit and leave them flying"
COALESCE_S = 1.5  # client seconds to gather the vehicles of one auto-disarm into one log line


def airborne(snap: BusSnapshot | None) -> list[int]:
    """The vehicles in the air, as the ground station says (``VehicleState.airborne``: the
    mission's definition); none without a station: nothing could be commanded, so quitting needs
    no question."""
    if snap is None or not snap.gcs_alive:
        return []
    return sorted(s for s, v in snap.vehicles.items() if v.airborne)


def sysids_text(sysids: list[int] | tuple[int, ...]) -> str:
    ids = sorted(sysids)
    if len(ids) == 1:
        return f"vehicle {ids[0]}"
    return "vehicles " + ", ".join(map(str, ids))


@dataclass
class DisarmWatch:
    """The autopilots' auto-disarm as the ground station reports it: the countdown of the
    vehicles armed on the ground (``VehicleState.auto_disarm_in_s``) and the ``AUTO_DISARM``
    events, gathered into one log line. ``update`` once per frame; ``note_event`` for each new event."""

    _pending: dict[int, float] = field(default_factory=dict)  # auto-disarmed, not yet logged: sysid -> client time
    _delay_s: dict[int, float] = field(default_factory=dict)  # sysid -> its autopilot's delay (last reported)
    _counting: list[int] = field(default_factory=list)  # armed on the ground, counting down (last update)

    def update(self, snap: BusSnapshot) -> None:
        self._counting = sorted(s for s, v in snap.vehicles.items() if v.auto_disarm_in_s is not None)
        for sysid, v in snap.vehicles.items():
            if v.auto_disarm_delay_s is not None:
                self._delay_s[sysid] = v.auto_disarm_delay_s

    def note_event(self, event: Event, now_s: float) -> None:
        if event.kind is EventKind.AUTO_DISARM and event.sysid is not None:
            self._pending.setdefault(event.sysid, now_s)

    def remaining_s(self, snap: BusSnapshot) -> float | None:
        """Seconds until the first vehicle armed on the ground disarms itself, or None."""
        left = [v.auto_disarm_in_s for v in snap.vehicles.values() if v.auto_disarm_in_s is not None]
        return max(0.0, min(left)) if left else None

    def countdown_text(self, snap: BusSnapshot) -> str:
        left = self.remaining_s(snap)
        if left is None:
            return ""
        who = [s for s, v in snap.vehicles.items() if v.auto_disarm_in_s is not None]
        every = set(who) == set(snap.vehicles)
        prefix = "armed on the ground" if every else f"{sysids_text(who)} armed on the ground"
        return f"{prefix}: auto-disarm in {left:.0f} s — take off (t) or disarm (d)"

    def pop_log_line(self, now_s: float) -> str | None:
        """The log line for the vehicles that auto-disarmed, once they are all in (none still
        counting down, or ``COALESCE_S`` after the first)."""
        if not self._pending:
            return None
        if self._counting and now_s - min(self._pending.values()) < COALESCE_S:
            return None
        who = sorted(self._pending)
        self._pending.clear()
        delays = sorted({self._delay_s[s] for s in who if s in self._delay_s})
        after = f" (auto-disarm after {delays[0]:g} s)" if len(delays) == 1 else " (auto-disarm)"
        return f"{sysids_text(who)} disarmed on the ground{after}"


@dataclass
class StationWait:
    """How long the TUI has been without a ground station (client clock)."""

    endpoint: str
    seen: bool = False  # a ground station was there at some point
    _since_s: float | None = None

    def update(self, snap: BusSnapshot) -> None:
        if snap.gcs_alive:
            self.seen = True
            self._since_s = None
        elif self._since_s is None:
            self._since_s = snap.now_s

    def waited_s(self, snap: BusSnapshot) -> float:
        return 0.0 if self._since_s is None else max(0.0, snap.now_s - self._since_s)

    def text(self, snap: BusSnapshot) -> str:
        if snap.gcs_alive:
            return ""
        waited = self.waited_s(snap)
        if self.seen:
            return f"ground station at {self.endpoint} lost — retrying ({waited:.0f} s)"
        return f"no ground station answers at {self.endpoint} — retrying ({waited:.0f} s)"
