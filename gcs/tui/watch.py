"""What the TUI works out from bus snapshots over time (pure, no Textual): who is airborne
(asked before quitting), the auto-disarm countdown of vehicles armed on the ground, and how
long the TUI has waited for a ground station.

Times are the snapshot's: ``VehicleState.t_s`` is the ground station's clock (sim time when
simulated, so the countdown runs at the vehicles' speed), ``BusSnapshot.now_s`` the client's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gcs.bus.node import BusSnapshot
from gcs.bus.schema import VehicleState

QUIT_LAND = "land"  # App.return_value: the operator chose "land and quit"
QUIT_LEAVE = "leave"  # ... "quit and leave them flying"
DISARM_DELAY_S = 10.0  # ArduCopter's DISARM_DELAY default: armed and landed this long, it disarms
AIRBORNE_STATES = ("IN_AIR", "TAKEOFF", "LANDING")
AIRBORNE_ALT_M = 0.5  # no landed state reported: armed and above this counts as airborne
AUTO_DISARM_TEXT = "auto disarm"  # in the vehicle's STATUSTEXT ("Auto disarmed")
AUTO_DISARM_GRACE_S = 1.5  # a disarm this close to the delay counts as the auto-disarm (1 Hz HEARTBEAT)
COALESCE_S = 1.5  # client seconds to gather the vehicles of one auto-disarm into one log line


def is_airborne(v: VehicleState) -> bool:
    """As the mission's ``VehicleObs.is_down`` has it: a disarmed vehicle is down (its
    EXTENDED_SYS_STATE, 1 Hz, may still say LANDING for a moment after the disarm)."""
    if not v.armed:
        return False
    if v.landed_state in AIRBORNE_STATES:
        return True
    if v.landed_state == "ON_GROUND":
        return False
    return v.armed and v.alt_m == v.alt_m and v.alt_m > AIRBORNE_ALT_M


def airborne(snap: BusSnapshot | None) -> list[int]:
    """The vehicles in the air, as far as the ground station says (none without a station:
    nothing could be commanded, so quitting needs no question)."""
    if snap is None or not snap.gcs_alive:
        return []
    return sorted(s for s, v in snap.vehicles.items() if is_airborne(v))


def sysids_text(sysids: list[int] | tuple[int, ...]) -> str:
    ids = sorted(sysids)
    if len(ids) == 1:
        return f"vehicle {ids[0]}"
    return "vehicles " + ", ".join(map(str, ids))


@dataclass
class DisarmWatch:
    """Tracks vehicles armed on the ground (armed + ``ON_GROUND``) and notices when they disarm
    by themselves after ``delay_s``. ``update`` once per frame; ``note_statustext`` for each
    STATUSTEXT the vehicle sends (``Auto disarmed`` confirms it)."""

    delay_s: float = DISARM_DELAY_S
    since: dict[int, float] = field(default_factory=dict)  # sysid -> station time armed on the ground
    _pending: dict[int, float] = field(default_factory=dict)  # auto-disarmed, not yet logged: sysid -> client time
    _logged: set[int] = field(default_factory=set)  # already in a log line (this arming)
    _told: set[int] = field(default_factory=set)  # said "Auto disarmed"; its state may show armed a moment more

    def update(self, snap: BusSnapshot) -> None:
        for sysid, v in snap.vehicles.items():
            if sysid in self._told:
                if v.armed:
                    continue
                self._told.discard(sysid)
            if v.armed and v.landed_state == "ON_GROUND":
                self.since.setdefault(sysid, v.t_s)
                self._logged.discard(sysid)
            elif sysid in self.since:
                start = self.since.pop(sysid)
                waited = v.t_s - start
                if not v.armed and v.landed_state == "ON_GROUND" and waited >= self.delay_s - AUTO_DISARM_GRACE_S:
                    self._mark(sysid, snap.now_s)

    def note_statustext(self, sysid: int | None, text: str, now_s: float) -> None:
        if sysid is not None and AUTO_DISARM_TEXT in text.lower():
            self.since.pop(sysid, None)
            self._told.add(sysid)
            self._mark(sysid, now_s)

    def _mark(self, sysid: int, now_s: float) -> None:
        if sysid not in self._logged:
            self._pending.setdefault(sysid, now_s)

    def remaining_s(self, snap: BusSnapshot) -> float | None:
        """Seconds until the first vehicle armed on the ground disarms itself, or None."""
        left = [self.delay_s - (snap.vehicles[s].t_s - t0) for s, t0 in self.since.items() if s in snap.vehicles]
        return max(0.0, min(left)) if left else None

    def countdown_text(self, snap: BusSnapshot) -> str:
        left = self.remaining_s(snap)
        if left is None:
            return ""
        who = sorted(self.since)
        every = set(who) == set(snap.vehicles)
        prefix = "armed on the ground" if every else f"{sysids_text(who)} armed on the ground"
        return f"{prefix}: auto-disarm in {left:.0f} s — take off (t) or disarm (d)"

    def pop_log_line(self, now_s: float) -> str | None:
        """The log line for the vehicles that auto-disarmed, once they are all in (none still
        armed on the ground, or ``COALESCE_S`` after the first)."""
        if not self._pending:
            return None
        if self.since and now_s - min(self._pending.values()) < COALESCE_S:
            return None
        who = sorted(self._pending)
        self._logged.update(who)
        self._pending.clear()
        return f"{sysids_text(who)} disarmed on the ground (auto-disarm after {self.delay_s:g} s)"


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
