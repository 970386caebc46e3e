"""Telemetry stream requests: which messages the ground station asks each vehicle for, and how. Sans-IO.

Per vehicle and message id (``StreamSpec``): SET_MESSAGE_INTERVAL, or REQUEST_DATA_STREAM for the
message's group if the vehicle refuses or does not answer; re-requested when a stream goes quiet
for ``stream_stale_factor`` × its interval. A stream nobody here reads can be turned off
(``StreamSpec(id, STREAM_OFF)``: SET_MESSAGE_INTERVAL −1, which ArduPilot and PX4 both take as
"stop sending"), asked again if it keeps coming (a rebooted vehicle, another station's
REQUEST_DATA_STREAM), at most ``stream_off_attempts`` times in a row; there is no group fallback
for it (a group request cannot stop one message of the group).

``StreamRequester`` is the policy; the link manager owns the vehicles and the command queue and
hands it a way to submit a command and to queue a message.
"""

from __future__ import annotations

import enum
import functools
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.codec import Message
from gcs.mavlink.commands import CommandSpec, CommandTransaction

logger = logging.getLogger(__name__)

US_PER_S = 1_000_000

STREAM_OFF = -1
"""SET_MESSAGE_INTERVAL's interval for "stop sending it" (ArduPilot GCS_Common.cpp set_message_interval:
−1 → interval 0 = off; PX4 MavlinkReceiver::set_message_interval: interval < 0 → rate 0)."""

DATA_STREAM_OF_MESSAGE: dict[int, int] = {
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: mavlink2.MAV_DATA_STREAM_POSITION,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: mavlink2.MAV_DATA_STREAM_POSITION,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: mavlink2.MAV_DATA_STREAM_EXTRA1,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD: mavlink2.MAV_DATA_STREAM_EXTRA2,
    mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME: mavlink2.MAV_DATA_STREAM_EXTRA3,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: mavlink2.MAV_DATA_STREAM_EXTRA3,
    mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT: mavlink2.MAV_DATA_STREAM_EXTRA3,
}
"""ArduPilot's REQUEST_DATA_STREAM groups (GCS_Param.cpp); messages not listed have none."""


@dataclass(frozen=True)
class StreamSpec:
    msg_id: int
    interval_us: int  # STREAM_OFF: turn the message off
    autopilots: frozenset[int] | None = None  # only requested from these (None: from every vehicle)

    def wanted_from(self, autopilot: int) -> bool:
        return self.autopilots is None or autopilot in self.autopilots

    @property
    def off(self) -> bool:
        return self.interval_us < 0

    @property
    def interval_s(self) -> float:
        return self.interval_us / US_PER_S

    @property
    def rate_hz(self) -> float:
        return US_PER_S / self.interval_us

    @property
    def name(self) -> str:
        return str(mavlink2.mavlink_map[self.msg_id].msgname)


FORMATION_RATE_INTERVAL_US = 50_000  # 20 Hz
STATUS_RATE_INTERVAL_US = 1_000_000  # 1 Hz

DEFAULT_STREAMS: tuple[StreamSpec, ...] = (
    # formation frame (position, velocity, heading) and follower yaw for setpoint rotation
    StreamSpec(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, FORMATION_RATE_INTERVAL_US),
    StreamSpec(mavlink2.MAVLINK_MSG_ID_ATTITUDE, FORMATION_RATE_INTERVAL_US),
    # UI and mission: health, GPS fix, landed state, home (the formation's reference)
    StreamSpec(mavlink2.MAVLINK_MSG_ID_SYS_STATUS, STATUS_RATE_INTERVAL_US),
    StreamSpec(mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, STATUS_RATE_INTERVAL_US),
    StreamSpec(mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, STATUS_RATE_INTERVAL_US),
    StreamSpec(mavlink2.MAVLINK_MSG_ID_HOME_POSITION, STATUS_RATE_INTERVAL_US),
    # ArduPilot's position estimate (readiness to arm in GUIDED); PX4 does not send it
    StreamSpec(mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT, STATUS_RATE_INTERVAL_US,
               frozenset({mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA})),
)

UNUSED_STREAMS: tuple[StreamSpec, ...] = tuple(StreamSpec(msg_id, STREAM_OFF) for msg_id in (
    # What the autopilots' default stream rates send and nothing in the gcs reads (not the fleet,
    # the mission, the bus or the TUI; SYS_STATUS carries the battery): at 100 vehicles ~30 % of all
    # it receives. Turned off when no --out station (a QGC would want them) is served.
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD,
    mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS,
    mavlink2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
))


class StreamMethod(enum.Enum):
    MESSAGE_INTERVAL = "SET_MESSAGE_INTERVAL"
    DATA_STREAM = "REQUEST_DATA_STREAM"


class StreamStatus(enum.Enum):
    IDLE = "idle"  # to be requested at the next tick
    REQUESTING = "requesting"  # SET_MESSAGE_INTERVAL in flight
    WATCHING = "watching"  # requested; re-requested if it goes quiet


@dataclass
class StreamState:
    spec: StreamSpec
    method: StreamMethod = StreamMethod.MESSAGE_INTERVAL
    status: StreamStatus = StreamStatus.IDLE
    requested_at_s: float = -math.inf
    last_rx_s: float = -math.inf
    rx_count: int = 0
    request_count: int = 0
    quiet_periods: int = 0  # stale periods since the last message of this id
    off_attempts: int = 0  # an off stream: requests in a row that have not stopped it
    given_up: bool = False  # an off stream the vehicle refused (or kept sending): left alone

    @property
    def data_stream(self) -> int | None:
        return DATA_STREAM_OF_MESSAGE.get(self.spec.msg_id)

    def heard(self, now_s: float) -> bool:
        """A message of this stream arrived. True: it is an off stream still coming, which the
        next tick must look at."""
        self.last_rx_s = now_s
        self.rx_count += 1
        self.quiet_periods = 0
        return self.spec.off and not self.given_up

    def restart(self) -> None:
        """Ask for it again from scratch (the vehicle is back after a link loss, maybe rebooted)."""
        self.status = StreamStatus.IDLE
        self.method = StreamMethod.MESSAGE_INTERVAL
        self.off_attempts, self.given_up = 0, False


def streams_for(specs: tuple[StreamSpec, ...], autopilot: int) -> dict[int, StreamState]:
    """A new vehicle's streams by message id: those of ``specs`` wanted from its autopilot."""
    return {s.msg_id: StreamState(s) for s in specs if s.wanted_from(autopilot)}


class StreamedVehicle(Protocol):
    """What the requester reads and writes of a vehicle (``gcs.mavlink.link.Vehicle``)."""

    sysid: int
    streams: dict[int, StreamState]
    message_interval_supported: bool | None  # learnt from SET_MESSAGE_INTERVAL answers
    # Until then no stream can be stale (each one's last message only gets newer): the link's
    # 50 Hz tick skips the vehicle's streams. -inf: look at them on the next tick.
    streams_quiet_until_s: float


class StreamTiming(Protocol):
    """The stream fields of ``gcs.mavlink.link.LinkConfig``."""

    @property
    def stream_stale_factor(self) -> float: ...
    @property
    def stream_min_stale_s(self) -> float: ...
    @property
    def stream_fallback_after(self) -> int: ...
    @property
    def stream_off_grace_s(self) -> float: ...
    @property
    def stream_off_attempts(self) -> int: ...


SubmitCommand = Callable[[int, CommandSpec, float], CommandTransaction]
QueueMessage = Callable[[int, Message], None]


class StreamRequester:
    """Requests every vehicle's streams and re-requests the stale ones (see the module docstring).

    ``submit(sysid, spec, now_s)`` starts a command transaction, ``queue(sysid, msg)`` queues a
    message for a vehicle, ``clock()`` is the link's time of the receive or tick that finishes
    a command (the done callbacks run inside those)."""

    def __init__(self, timing: StreamTiming, submit: SubmitCommand, queue: QueueMessage,
                 clock: Callable[[], float]) -> None:
        self.timing = timing
        self._submit = submit
        self._queue = queue
        self._clock = clock

    def _stale_s(self, stream: StreamState) -> float:
        cfg = self.timing
        return max(cfg.stream_stale_factor * stream.spec.interval_s, cfg.stream_min_stale_s)

    def service(self, vehicle: StreamedVehicle, now_s: float) -> None:
        """A connected vehicle's timer: request what is idle or has gone stale."""
        if now_s <= vehicle.streams_quiet_until_s:
            return
        self._service_now(vehicle, now_s)
        # Every stream watched: the next one can go stale only after its own staleness limit.
        quiet = math.inf
        for stream in vehicle.streams.values():
            if stream.status is not StreamStatus.WATCHING:
                quiet = -math.inf
                break
            if stream.spec.off:
                if not stream.given_up and stream.last_rx_s > stream.requested_at_s + self.timing.stream_off_grace_s:
                    quiet = -math.inf  # still heard well after the request: ask again
                    break
                continue  # otherwise only a message of it (``StreamState.heard``) wakes it
            quiet = min(quiet, max(stream.last_rx_s, stream.requested_at_s) + self._stale_s(stream))
        vehicle.streams_quiet_until_s = quiet

    @staticmethod
    def restart(vehicle: StreamedVehicle) -> None:
        """The vehicle is back after a link loss (maybe rebooted): ask for every stream again."""
        for stream in vehicle.streams.values():
            stream.restart()
        vehicle.streams_quiet_until_s = -math.inf

    def _service_now(self, vehicle: StreamedVehicle, now_s: float) -> None:
        group_rates_hz: dict[int, float] = {}
        # One SET_MESSAGE_INTERVAL in flight per vehicle (the ACK does not say which id).
        requesting = any(s.status is StreamStatus.REQUESTING for s in vehicle.streams.values())
        for stream in vehicle.streams.values():
            if stream.spec.off:
                requesting = self._service_off(vehicle, stream, now_s, requesting)
                continue
            if stream.status is StreamStatus.WATCHING:
                if now_s - max(stream.last_rx_s, stream.requested_at_s) <= self._stale_s(stream):
                    continue
                stream.quiet_periods += 1
                if (stream.method is StreamMethod.MESSAGE_INTERVAL
                        and stream.quiet_periods >= self.timing.stream_fallback_after):
                    self._fall_back(stream)
                stream.status = StreamStatus.IDLE
            if stream.status is not StreamStatus.IDLE:
                continue
            if stream.method is StreamMethod.MESSAGE_INTERVAL and vehicle.message_interval_supported is False:
                self._fall_back(stream)
            if stream.method is StreamMethod.MESSAGE_INTERVAL:
                if requesting:
                    continue
                requesting = True
                stream.request_count += 1
                stream.status = StreamStatus.REQUESTING
                self._request_interval(vehicle, stream, stream.spec.interval_us, now_s)
            else:
                group = stream.data_stream
                assert group is not None
                stream.request_count += 1
                group_rates_hz[group] = max(group_rates_hz.get(group, 0.0), stream.spec.rate_hz)
                stream.status = StreamStatus.WATCHING
                stream.requested_at_s = now_s
        for group, rate_hz in sorted(group_rates_hz.items()):
            msg = mavlink2.MAVLink_request_data_stream_message(
                vehicle.sysid, mavlink2.MAV_COMP_ID_AUTOPILOT1, group, max(1, math.ceil(rate_hz)), 1
            )
            self._queue(vehicle.sysid, msg)

    def _service_off(self, vehicle: StreamedVehicle, stream: StreamState, now_s: float, requesting: bool) -> bool:
        """Ask (again) for an off stream to stop; returns whether a SET_MESSAGE_INTERVAL is in flight."""
        cfg = self.timing
        if stream.given_up:
            return requesting
        if stream.status is StreamStatus.WATCHING:
            # A message of it after the request's grace: it is on again (a reboot, another station).
            if stream.last_rx_s <= stream.requested_at_s + cfg.stream_off_grace_s:
                return requesting  # silent since (or only what was under way when it was asked)
            if stream.off_attempts >= cfg.stream_off_attempts:
                stream.given_up = True  # it does not stop: leave it on rather than ask forever
                logger.info("vehicle %d: %s still streams after %d requests to stop it: left on",
                            vehicle.sysid, stream.spec.name, stream.off_attempts)
                return requesting
            stream.status = StreamStatus.IDLE
        if stream.status is not StreamStatus.IDLE or requesting:
            return requesting
        if vehicle.message_interval_supported is False:
            stream.given_up = True  # only groups work here, and a group cannot stop one message
            stream.status = StreamStatus.WATCHING
            return requesting
        stream.request_count += 1
        stream.off_attempts += 1
        stream.status = StreamStatus.REQUESTING
        self._request_interval(vehicle, stream, STREAM_OFF, now_s)
        return True

    def _request_interval(self, vehicle: StreamedVehicle, stream: StreamState, interval_us: int,
                          now_s: float) -> None:
        spec = CommandSpec.make(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, stream.spec.msg_id, interval_us)
        txn = self._submit(vehicle.sysid, spec, now_s)
        txn.add_done_callback(functools.partial(self._on_interval_done, vehicle, stream))

    @staticmethod
    def _fall_back(stream: StreamState) -> None:
        if stream.data_stream is not None:
            stream.method = StreamMethod.DATA_STREAM

    def _on_interval_done(self, vehicle: StreamedVehicle, stream: StreamState, txn: CommandTransaction) -> None:
        vehicle.streams_quiet_until_s = -math.inf
        stream.status = StreamStatus.WATCHING
        stream.requested_at_s = self._clock()
        if txn.accepted:
            vehicle.message_interval_supported = True
            return
        if stream.spec.off:
            stream.given_up = True  # refused or unanswered: it stays on (no group can stop it alone)
            return
        if txn.result in (None, mavlink2.MAV_RESULT_UNSUPPORTED) and not vehicle.message_interval_supported:
            # No answer or not implemented: every stream of this vehicle uses the groups.
            vehicle.message_interval_supported = False
        if stream.data_stream is not None:
            # UNSUPPORTED / DENIED / FAILED / no answer: fall back to the legacy group request now.
            self._fall_back(stream)
            stream.status = StreamStatus.IDLE
