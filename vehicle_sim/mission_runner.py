"""The mission on the vehicle: the store, AUTO's state and what the mission tells the world.

:class:`MissionRunner` is what :class:`~vehicle_sim.vehicle.Vehicle` holds for AUTO: the
:class:`~vehicle_sim.mission_store.MissionStore` the mission protocol writes, the local plan made
from it (remade whenever the store changes: the mission then starts again from its first
command), the AUTO state (:mod:`vehicle_sim.flight_modes.auto`), ArduCopter's *auto-armed*
flag, and the mission's events as MAVLink messages for every peer (MISSION_CURRENT when the
current command changes, MISSION_ITEM_REACHED, and the STATUSTEXTs "Mission: N <type>",
"Reached command #N", said through the vehicle); :meth:`pop_messages` has the messages.
:meth:`status` is what MISSION_CURRENT streams.

AP_Mission's rules kept here: entering AUTO starts or resumes the mission (MIS_RESTART 0: a
mission left before its end resumes at its current command, flown again from where the vehicle
is; 1, or a completed mission: from the first); it is refused with no mission ("Mode change
to AUTO failed: no mission" is ours; ArduCopter fails its init quietly) and, armed on the ground,
without a NAV_TAKEOFF first ("Auto: Missing Takeoff Cmd"). On the ground the vehicle lifts off
for a NAV_TAKEOFF only when auto-armed: MAV_CMD_MISSION_START, a user takeoff or flight set it,
disarming clears it (ArduCopter: a pilot's throttle would too).
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.autopilot import Request
from vehicle_sim.flight_modes import auto
from vehicle_sim.flight_modes.auto import AutoState, Cmd, Event, EventKind, Kind
from vehicle_sim.flight_modes.common import Inputs
from vehicle_sim.messages import Message
from vehicle_sim.mission_store import MissionStore
from vehicle_sim.telemetry import Home, MissionStatus

M = mavlink2


class MissionRunner:
    def __init__(self, home: Home, say: Callable[[int, str], None]) -> None:
        """``say(severity, text)``: the vehicle's STATUSTEXT queue."""
        self._say = say
        self.store = MissionStore()
        self._home = home
        self._version = -1
        self._plan: tuple[Cmd, ...] = ()
        self.state = AutoState()
        self.started = False          # a mission start or resume happened since the last upload
        self.auto_armed = False
        self.in_auto = False
        self._out: list[Message] = []

    @property
    def plan(self) -> tuple[Cmd, ...]:
        """The stored mission as local commands (remade after an upload)."""
        if self.store.version != self._version:
            self._version = self.store.version
            self._plan = auto.plan(self.store.commands, self._home)
            self.state, self.started = AutoState(), False
        return self._plan

    def refusal(self, armed: bool, landed: bool) -> tuple[int, str] | None:
        """Why AUTO cannot be entered now (severity, text), None if it can (ModeAuto::init)."""
        cmds = self.plan
        if not cmds:
            return M.MAV_SEVERITY_WARNING, "Mode change to AUTO failed: no mission"
        first = next((c for c in cmds if c.is_nav), None)
        if armed and landed and (first is None or first.kind is not Kind.TAKEOFF):
            return M.MAV_SEVERITY_CRITICAL, "Auto: Missing Takeoff Cmd"
        return None

    def enter(self, inp: Inputs) -> None:
        """AUTO entered: start or resume (see module docstring)."""
        cmds = self.plan
        self.in_auto = True
        restart = inp.p["MIS_RESTART"] != 0 or not self.started or self.state.complete
        index = 0 if restart else self.state.current
        self.started = True
        self.state, events = auto.start(cmds, index, AutoState(speed_m_s=None if restart else self.state.speed_m_s),
                                        inp)
        self._tell(events)

    def leave(self) -> None:
        """AUTO left: the mission stops where it is (PAUSED)."""
        self.in_auto = False
        self._out.append(self._current())

    def request(self, inp: Inputs) -> Request:
        self.state, req, events = auto.request(self.state, self.plan, inp)
        self._tell(events)
        return req

    def touchdown(self, inp: Inputs) -> bool:
        """Touched down in AUTO; True if the mission is then complete (the vehicle disarms)."""
        self.state, events = auto.touchdown(self.state, self.plan, inp)
        self._tell(events)
        return self.state.complete

    def landing(self) -> bool:
        return self.in_auto and auto.is_landing(self.state, self.plan)

    def takeoff_pending(self) -> bool:
        return self.in_auto and auto.takeoff_pending(self.state, self.plan)

    def takeoff_alt_d(self) -> float:
        """The pending NAV_TAKEOFF's target (NED d, m)."""
        return self.state.hold_d

    def status(self) -> MissionStatus:
        """What MISSION_CURRENT reports now (seq of the current navigation command, total
        without home, MISSION_STATE_*, whether in AUTO)."""
        total = len(self._plan) if self.store.version == self._version else len(self.store.commands)
        cmds = self._plan
        seq = cmds[self.state.current].seq if self.started and self.state.current < len(cmds) else (
            total if self.state.complete else 0)
        if total == 0:
            state = M.MISSION_STATE_NO_MISSION
        elif self.state.complete:
            state = M.MISSION_STATE_COMPLETE
        elif not self.started:
            state = M.MISSION_STATE_NOT_STARTED
        else:
            state = M.MISSION_STATE_ACTIVE if self.in_auto else M.MISSION_STATE_PAUSED
        return MissionStatus(seq, total, state, self.in_auto)

    def pop_messages(self) -> list[Message]:
        out, self._out = self._out, []
        return out

    def _current(self) -> Message:
        st = self.status()
        return M.MAVLink_mission_current_message(st.seq, st.total, st.state, int(st.in_auto))

    def _tell(self, events: list[Event]) -> None:
        for ev in events:
            if ev.kind is EventKind.STARTED:
                self._say(M.MAV_SEVERITY_INFO, f"Mission: {ev.seq} {ev.what}")
                if ev.nav:
                    self._out.append(self._current())
            elif ev.kind is EventKind.REACHED:
                self._out.append(M.MAVLink_mission_item_reached_message(ev.seq))
                if ev.nav:
                    self._say(M.MAV_SEVERITY_INFO, f"Reached command #{ev.seq}")
            else:
                self._out.append(self._current())
