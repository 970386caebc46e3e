"""The pure mission (``formation.mission``) driven over the ground station's MAVLink side. Sans-IO.

``MissionDriver`` is the one command path of the ground station: the mission's own commands,
the operator's requests from the TUI or the bus and a script's all become mission events;
every ``Command`` effect becomes a ``CommandTransaction`` of the link (retries, ACK matching),
and its outcome comes back to the mission as a typed ``CommandResult`` on the next tick.

- ``tick(now_s)``: feed the results that arrived since the last tick, then a ``Tick`` with the
  fleet's observations;
- ``request(make, now_s, on_reply)``: an operator request; ``make(request_id)`` builds the event,
  ``on_reply(reply)`` is called once with the answer (at once or on a later tick);
- ``send(event, now_s)``: an event nobody awaits (``Interrupt``, ``VehicleExited``);
- ``take_setpoints()``: the one exit of the setpoints these produced, as ``(sysid, message)``;
  their commands went to the link's queue. ``gcs.core.station.StationCore`` packs both in the
  order they must leave;
- ``events``: every mission ``Notice`` with its time.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import events as ev
from formation.mission.effects import Command, Effect, LockFrame, Notice, Reply, Setpoint, TimedNotice
from formation.mission.events import RETRYABLE_RESULTS, CommandResult, Tick
from formation.mission.machine import Mission
from gcs.mavlink.actions import UnknownModeError, command_spec, confirmed_by_telemetry, setpoint_message
from gcs.mavlink.commands import DEFAULT_RETRY_INTERVAL_S, CommandSpec, CommandTransaction, ToVehicle, result_name
from gcs.mavlink.fleet import Fleet, VehicleProxy
from gcs.mavlink.link import UnknownVehicleError
from gcs.mavlink.observe import observe

logger = logging.getLogger(__name__)

CONFIRM_WAIT_S = 1.5  # an unacknowledged command waits this long for a HEARTBEAT showing it done
MAX_REASONS = 3  # at most this many of a refusal's texts are quoted
MODE_CONFIRM_WAIT_S = 2.5  # a provisional mode ACK (PX4) waits this long for the HEARTBEAT or the real ACK
"""Refusals that may pass later: the vehicle is still initialising (DENIED / UNSUPPORTED will not)."""


def _detail(txn: CommandTransaction) -> str:
    """How a finished transaction failed (its error's own words, without the vehicle and command)."""
    return "" if txn.error is None else txn.error.detail


class MissionDriver:
    def __init__(self, mission: Mission, fleet: Fleet, *, retry_interval_s: float = DEFAULT_RETRY_INTERVAL_S,
                 journal: Callable[[float, ev.Event | None], None] | None = None) -> None:
        self.mission = mission
        # Hears every control tick (as None) and every event from outside the link (requests,
        # interrupts, exits): with the tlog, all a replay needs to fly the mission again
        # exactly (gcs.shell.rebuild).
        self.journal = journal
        self.fleet = fleet
        self.link = fleet.link
        self.retry_interval_s = retry_interval_s
        self.events: list[TimedNotice] = []
        self._results: list[Callable[[float], CommandResult | None]] = []
        self._now_s = 0.0
        self._setpoints: list[ToVehicle] = []
        self._replies: dict[int, Callable[[Reply], None]] = {}
        self._next_request = 1

    # -- inputs ------------------------------------------------------------------------------------
    def tick(self, now_s: float) -> None:
        self._now_s = now_s
        if self.journal is not None:
            self.journal(now_s, None)
        results, self._results = self._results, []
        for build in results:
            r = build(now_s)
            if r is None:
                self._results.append(build)  # not decidable yet
            else:
                self._run(self.mission.handle(r, now_s), now_s)
        self._run(self.mission.handle(Tick(observe(self.fleet, now_s)), now_s), now_s)

    def request(self, make: Callable[[int], ev.Request], now_s: float,
                on_reply: Callable[[Reply], None] | None = None) -> int:
        """Hand an operator request to the mission; ``on_reply`` hears its answer. Returns its id."""
        rid = self._next_request
        self._next_request += 1
        if on_reply is not None:
            self._replies[rid] = on_reply
        request = make(rid)
        if self.journal is not None:
            self.journal(now_s, request)
        self._run(self.mission.handle(request, now_s), now_s)
        return rid

    def send(self, event: ev.Event, now_s: float) -> None:
        if self.journal is not None and not isinstance(event, ev.Tick | ev.CommandResult):
            self.journal(now_s, event)
        self._run(self.mission.handle(event, now_s), now_s)

    def take_setpoints(self) -> list[ToVehicle]:
        """The setpoints produced since the last call (to each vehicle, in the mission's order)."""
        out, self._setpoints = self._setpoints, []
        return out

    # -- effects -----------------------------------------------------------------------------------

    def _run(self, effects: list[Effect], now_s: float) -> None:
        for e in effects:
            if isinstance(e, Setpoint):
                msg = setpoint_message(self.fleet[e.sysid], e, self.fleet.plane)
                if msg is not None:
                    self._setpoints.append((e.sysid, msg))
            elif isinstance(e, Command):
                self._submit(e, now_s)
            elif isinstance(e, Notice):
                self.events.append(TimedNotice(now_s, e))
            elif isinstance(e, Reply):
                cb = self._replies.pop(e.request_id, None)
                if cb is not None:
                    cb(e)
            elif isinstance(e, LockFrame):
                self.fleet.lock_reference()

    def _said_since(self, sysid: int, count_before: int) -> str | None:
        """The vehicle's reason for a refusal: the most serious STATUSTEXTs since the command went
        out, in the order said (ArduPilot sends ``Arm: Need Position Estimate`` just before the ACK;
        PX4 its specific reason, e.g. ``Arm auth: No response``, then ``Arming denied: Resolve system
        health failures first``)."""
        p = self.fleet[sysid]
        new = min(p.status_text_count - count_before, len(p.status_texts))
        if new <= 0:
            return None
        texts = list(p.status_texts)[-new:]
        worst = min(t[1] for t in texts)   # lowest severity number = most serious
        said = list(dict.fromkeys(t[2] for t in texts if t[1] == worst))
        return "; ".join(said[-MAX_REASONS:])

    @staticmethod
    def _provisional(proxy: VehicleProxy, spec: CommandSpec) -> bool:
        adapter = proxy.adapter
        return (adapter is not None and adapter.provisional_mode_ack
                and spec.command == mavlink2.MAV_CMD_DO_SET_MODE)

    def _submit(self, cmd: Command, now_s: float) -> None:
        proxy = self.fleet[cmd.sysid]
        texts_before = proxy.status_text_count

        def result(accepted: bool, command: str, detail: str = "", code: int | None = None,
                   spec: CommandSpec | None = None) -> None:
            finished_s = self._now_s
            acks_before = proxy.ack_count   # the fleet has not seen the ACK that finished the transaction yet

            # Built at a later tick: by then the fleet has seen the STATUSTEXT that came with the ACK
            # (the ACK completes the transaction inside LinkManager.receive, before the fleet's turn),
            # and, for a command never acknowledged, the HEARTBEAT that shows whether it took effect.
            def build(now: float) -> CommandResult | None:
                ok, result_code, why = accepted, code, detail
                if ok and spec is not None and self._provisional(proxy, spec):
                    # PX4: the first ACK of DO_SET_MODE is its MAVLink receiver's; the commander's follows.
                    refused = [r for r in proxy.acks_after(acks_before + 1, spec.command)
                               if r != mavlink2.MAV_RESULT_ACCEPTED]
                    if refused:
                        return CommandResult(cmd.cmd_id, cmd.sysid, cmd.action, False, command,
                                             result_name(refused[0]), refused[0],
                                             said=self._said_since(cmd.sysid, texts_before),
                                             retryable=refused[0] in RETRYABLE_RESULTS)
                    if (not confirmed_by_telemetry(proxy, cmd.action, spec)
                            and now - finished_s < MODE_CONFIRM_WAIT_S):
                        return None   # neither the HEARTBEAT nor the commander's answer yet
                if not ok and result_code is None and spec is not None:
                    if confirmed_by_telemetry(proxy, cmd.action, spec):
                        return CommandResult(cmd.cmd_id, cmd.sysid, cmd.action, True, command,
                                             "no COMMAND_ACK, but the vehicle's telemetry shows it done")
                    late = proxy.acks_after(acks_before, spec.command)
                    if late:
                        # Answered after the transaction gave up: PX4 queues commands and answers an
                        # ARM only after its arm authorization's timeout (~2 s, measured on SITL).
                        result_code = late[0]
                        ok = result_code == mavlink2.MAV_RESULT_ACCEPTED
                        why = f"{result_name(result_code)} (after the retries)"
                    elif ((proxy.last_heartbeat_s <= finished_s or (proxy.adapter is not None
                                                                     and proxy.adapter.late_acks))
                          and now - finished_s < CONFIRM_WAIT_S):
                        return None  # wait for the next HEARTBEAT (or a late COMMAND_ACK) before calling it lost
                if (not ok and result_code in RETRYABLE_RESULTS and spec is not None
                        and confirmed_by_telemetry(proxy, cmd.action, spec)):
                    # Refused because it is already done: the ACK of an earlier attempt was lost on a
                    # bad link (ArduPilot answers FAILED to a take-off when already flying).
                    return CommandResult(cmd.cmd_id, cmd.sysid, cmd.action, True, command,
                                         f"{why}, but the vehicle's telemetry shows it done")
                # The vehicle's reason, also for a command it never answered (it may have said why).
                said = None if ok else self._said_since(cmd.sysid, texts_before)
                return CommandResult(cmd.cmd_id, cmd.sysid, cmd.action, ok, command, why, result_code,
                                     said=said, retryable=result_code in RETRYABLE_RESULTS)

            self._results.append(build)

        adapter = proxy.adapter
        if adapter is None:
            result(False, str(cmd.action), proxy.adapter_error or "autopilot unknown (no HEARTBEAT)")
            return
        try:
            spec = command_spec(adapter, cmd.action, proxy.home)
        except UnknownModeError as exc:
            result(False, str(cmd.action), str(exc))
            return
        if spec is None:
            result(True, str(cmd.action))  # nothing to send for this autopilot
            return
        try:
            txn = self.link.submit_command(cmd.sysid, spec, now_s, retry_interval_s=self.retry_interval_s)
        except UnknownVehicleError as exc:
            result(False, spec.name, str(exc))
            return
        logger.debug("vehicle %d: %s (%s) sent", cmd.sysid, spec.name, cmd.action)
        txn.add_done_callback(lambda t: result(t.accepted, spec.name, _detail(t), t.result, spec))
