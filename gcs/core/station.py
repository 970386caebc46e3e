"""The ground station without IO: link, fleet, mission and command path in one object.

``StationCore`` is what every shell of the ground station drives: the asyncio station
(``gcs.shell.station``), ``gcs rebuild`` over a recorded tlog (``gcs.shell.rebuild``), the tests'
scripted world and the benchmarks. It is fed what arrives and the time (sim seconds), and
returns the datagrams to send as ``Outgoing(peer_id, bytes)``, already packed:

- ``receive(peer_id, data, now_s)`` (or ``heard(msg, now_s)`` for a transport that decodes
  through the link itself): the fleet hears the messages; ``due`` says the leader's fresh
  position has arrived, so the control tick should run now (``gcs.mavlink.trigger``);
- ``tick(now_s)``: the control tick (mission, law, commands);
- ``request(make, now_s, on_reply)``: an operator request (the bus, the TUI, a script);
  ``send(event, now_s)``: an event nobody awaits (an interrupt, a vehicle process that exited);
- ``timers(now_s)``: the link's own timers (HEARTBEAT, TIMESYNC, streams, command retries);
  ``flush()``: what the link queued while receiving (replies), packed now.

The order rule is the core's, not its shells': what one call returns is what the link had queued
before the call, then the call's setpoints, then its commands (a vehicle told to stop and hold
gets the zero velocity while it still obeys setpoints, then the hold mode; PX4 sees setpoints
before it is asked for OFFBOARD). Each datagram was packed in the order of the list, and nothing
packed is kept for later. A signing peer rejects a timestamp older than one it has seen (a
"replay"), so a shell only has to send each list in order, before it packs anything else.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import OPERATOR, POSITION_STALE_S, Mission
from formation.mission import events as ev
from formation.mission.effects import Reply, TimedNotice
from formation.separation import AIRBORNE_ALT_M, SeparationMonitor
from gcs.config import GcsConfig
from gcs.core.realtime import RATE_WINDOW_WALL_S, RealTimeWatch
from gcs.mavlink.adapters import MavFrame
from gcs.mavlink.codec import Message
from gcs.mavlink.commands import DEFAULT_RETRY_INTERVAL_S
from gcs.mavlink.driver import MissionDriver
from gcs.mavlink.fleet import Fleet
from gcs.mavlink.link import (
    DEFAULT_STREAMS,
    DROP_LOG_INTERVAL_S,
    UNUSED_STREAMS,
    LinkConfig,
    LinkManager,
    Outgoing,
    UnknownVehicleError,
)
from gcs.mavlink.observe import is_airborne
from gcs.mavlink.trigger import ControlTrigger

WALL_HEARTBEAT_TIMEOUT_S = 3.5  # QGC's comm-lost time, in wall seconds
STREAM_MIN_STALE_S = 1.0  # wall seconds without a requested message before it is requested again
GLOBAL_POSITION_INT_ID = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT  # the leader's fresh position triggers the tick


def station_link_config(cfg: GcsConfig, *, speedup: float = 1.0, signing_key: bytes | None = None,
                        unused_streams_off: bool = True) -> LinkConfig:
    """The link as the station runs it at ``speedup``: wall-clock limits scaled by it (a loaded
    machine at --speedup must not look like a lost vehicle); ``unused_streams_off``: ask every
    vehicle to stop the default streams nothing here reads (``UNUSED_STREAMS``), off when
    ``--out`` stations (QGC, MAVProxy) get the telemetry too."""
    slow = max(1.0, speedup)
    return LinkConfig(own_system=cfg.gcs.sysid,
                      streams=DEFAULT_STREAMS + (UNUSED_STREAMS if unused_streams_off else ()),
                      heartbeat_timeout_s=WALL_HEARTBEAT_TIMEOUT_S * slow,
                      drop_log_interval_s=DROP_LOG_INTERVAL_S * slow,
                      # A stream is asked for again only after a quiet second: on a loaded machine
                      # 3 periods (150 ms at 20 Hz) pass without a message often, and 100 vehicles'
                      # re-requests (~500/s) and their ACKs then crowded out the telemetry.
                      stream_min_stale_s=STREAM_MIN_STALE_S * slow,
                      # Only the configured vehicles are vehicles: a stranger (spoofed sysid,
                      # another fleet) gets nothing back.
                      vehicle_sysids=frozenset(v.sysid for v in cfg.fleet.vehicles),
                      signing_key=signing_key)


class StationCore:
    """Link + fleet + mission + driver + control trigger (see the module docstring).

    ``link``, ``fleet``, ``mission`` and ``driver`` are open for reading (the bus bridge, the
    reports); what leaves goes only through the return values of the inputs."""

    def __init__(self, link: LinkManager, fleet: Fleet, mission: Mission, *,
                 retry_interval_s: float = DEFAULT_RETRY_INTERVAL_S, control_period_s: float = 0.05,
                 realtime: RealTimeWatch | None = None) -> None:
        self.link = link
        self.fleet = fleet
        self.mission = mission
        self.driver = MissionDriver(mission, fleet, retry_interval_s=retry_interval_s)
        self.trigger = ControlTrigger(control_period_s)
        self.due = False  # the leader's fresh position arrived since the last tick
        self._leader = fleet.leader_sysid
        # How close the airborne vehicles come (every control tick, what the mission observed):
        # the TUI's closest pair, run.json's separation.
        self.separation = SeparationMonitor(mission.plan.safety_radius_m)
        self.realtime = realtime or RealTimeWatch(1.0)  # every vehicle's real-time factor, and the overload notice
        self._next_rtf_check_s = 0.0

    @classmethod
    def build(cls, cfg: GcsConfig, *, speedup: float = 1.0, operator: bool = False, duration_s: float | None = None,
              signing_key: bytes | None = None, unused_streams_off: bool = True,
              plan_changes: dict[str, Any] | None = None, spawned: bool = False) -> StationCore:
        """The station's core for ``cfg`` at ``speedup`` (sim seconds per wall second): the
        automatic mission or, with ``operator``, the TUI's. ``plan_changes`` replace fields of
        the configured plan (the tests'). ``spawned``: this station started the vehicles (the
        overload notice then says what to change)."""
        slow = max(1.0, speedup)
        link = LinkManager(station_link_config(cfg, speedup=speedup, signing_key=signing_key,
                                               unused_streams_off=unused_streams_off))
        frame = MavFrame.LOCAL_NED if cfg.gcs.setpoint_frame == "local_ned" else MavFrame.BODY_NED
        fleet = Fleet(link, [v.sysid for v in cfg.fleet.vehicles], cfg.fleet.leader.sysid, frame,
                      clock_window_s=RATE_WINDOW_WALL_S * speedup, track_leader=cfg.trajectory.kind == "external")
        # Link-health limits are wall-clock properties of the radio link: scaled like the HEARTBEAT timeout.
        plan = cfg.mission_plan()
        # Hearing every vehicle is wall time too (processes start, links come up): at --speedup 5 the
        # 30 s to connect were 6 wall seconds, and a busy machine starts 100 spawned vehicles slower.
        connect_s = plan.connect_timeout_s * slow
        plan = replace(plan, position_stale_s=POSITION_STALE_S * slow, connect_timeout_s=connect_s,
                       preflight_timeout_s=max(plan.preflight_timeout_s, connect_s))
        if duration_s is not None:
            plan = replace(plan, duration_s=duration_s)
        if plan_changes:
            plan = replace(plan, **plan_changes)
        mission = Mission(plan, OPERATOR) if operator else Mission(plan)
        # Commands are retried every 0.5 s of wall time.
        return cls(link, fleet, mission, retry_interval_s=DEFAULT_RETRY_INTERVAL_S * slow,
                   control_period_s=1.0 / cfg.gcs.control_rate_hz,
                   realtime=RealTimeWatch(speedup, spawned=spawned))

    # -- what arrives ------------------------------------------------------------------------------
    def heard(self, msg: Message, now_s: float) -> bool:
        """The fleet hears ``msg`` (decoded by the link at ``now_s``); True when it is the leader's
        fresh position and the control tick should run now."""
        self.fleet.on_message(msg, now_s)
        if (msg.get_msgId() == GLOBAL_POSITION_INT_ID and msg.get_srcSystem() == self._leader
                and self.trigger.fresh(now_s, msg.time_boot_ms)):
            self.due = True
            return True
        return False

    def receive(self, peer_id: Hashable, data: bytes, now_s: float, *, datagram: bool = False) -> list[Message]:
        """Decode ``data`` from ``peer_id`` and hear every message; returns them (for the tlog, a
        forwarding shell). The replies the link queued leave with the next output (``flush``)."""
        msgs = self.link.receive(peer_id, data, now_s, datagram=datagram)
        heard = self.heard
        for m in msgs:
            heard(m, now_s)
        return msgs

    # -- inputs that produce output ----------------------------------------------------------------
    def tick(self, now_s: float, *, by_telemetry: bool = False) -> list[Outgoing]:
        """The control tick at ``now_s``: what the mission commands and the setpoints of the law."""
        out = self.link.data_to_send()  # queued before this input: it goes first
        self.trigger.ran(now_s, by_telemetry=by_telemetry)
        self.due = False
        self.driver.tick(now_s)
        self._watch_separation(now_s)
        if now_s >= self._next_rtf_check_s:
            self._check_real_time(now_s)
        return self._output(out)

    def _watch_separation(self, now_s: float) -> None:
        ids, pos = [], []
        for v in self.mission.obs:
            p = v.pose
            if p is not None and v.relative_alt_m is not None and v.relative_alt_m > AIRBORNE_ALT_M:
                ids.append(v.sysid)
                pos.append((p.n_m, p.e_m, p.d_m))
        self.separation.update(now_s, ids, pos)

    def request(self, make: Callable[[int], ev.Request], now_s: float,
                on_reply: Callable[[Reply], None] | None = None) -> list[Outgoing]:
        """An operator request: ``make(request_id)`` builds it; ``on_reply`` hears its answer, at
        once or at a later tick."""
        out = self.link.data_to_send()
        self.driver.request(make, now_s, on_reply)
        return self._output(out)

    def send(self, event: ev.Event, now_s: float) -> list[Outgoing]:
        """An event nobody awaits (``Interrupt``, ``VehicleExited``)."""
        out = self.link.data_to_send()
        self.driver.send(event, now_s)
        return self._output(out)

    def timers(self, now_s: float) -> list[Outgoing]:
        """The link's timers: HEARTBEAT, TIMESYNC, stream requests, command retries."""
        return self.link.tick(now_s)

    def flush(self) -> list[Outgoing]:
        """What the link queued since the last output (replies to what it received), packed now."""
        return self.link.data_to_send()

    def _output(self, out: list[Outgoing]) -> list[Outgoing]:
        """``out`` (queued before the input), then the input's setpoints, then its commands: each
        packed as it joins the list."""
        send_to = self.link.send_to
        for sysid, msg in self.driver.take_setpoints():
            try:
                out.append(send_to(sysid, msg))
            except UnknownVehicleError:
                continue  # not heard (yet, or any more): nowhere to send its setpoint
        out += self.link.data_to_send()
        return out

    def _check_real_time(self, now_s: float) -> None:
        """Once a (wall) second: every vehicle's real-time factor; the overload notice when due."""
        watch = self.realtime
        self._next_rtf_check_s = now_s + watch.speedup
        notice = watch.check({p.sysid: p.clock_rate.rate() for p in self.fleet}, now_s)
        if notice is not None:
            self.driver.events.append(TimedNotice(now_s, notice))

    # -- queries -----------------------------------------------------------------------------------
    @property
    def events(self) -> list[TimedNotice]:
        """Every mission notice with its time."""
        return self.driver.events

    def deadline_s(self) -> float:
        """When the timer runs the control tick if the leader's telemetry does not trigger it first."""
        return self.trigger.deadline_s()

    def airborne(self) -> list[int]:
        """Heard vehicles that are not on the ground, by their latest HEARTBEAT and landed state (the
        rule the bus publishes, ``observe.is_airborne``)."""
        return [s for s in self.fleet.sysids if is_airborne(self.fleet[s])]


__all__ = ["STREAM_MIN_STALE_S", "WALL_HEARTBEAT_TIMEOUT_S", "StationCore", "station_link_config"]
