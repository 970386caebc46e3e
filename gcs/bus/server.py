"""The ground station's end of the fleet bus (``GcsBus``): it publishes, and serves the commands.

``publish_once()`` (or the ``run()`` task, 10 Hz) takes a snapshot from a ``StateSource`` and
puts it on the bus; one queryable on ``cmd/**`` decodes each ``CommandRequest``, calls the
``CommandSink`` and replies with a ``CommandReply`` (a bad request, an unknown verb, a sink
error or a timeout: a reply with ``ok`` false, its ``ReplyKind`` and a clear ``error``). It
holds the ``alive/gcs`` token and one ``alive/vehicle/<sysid>`` token per vehicle that is being
heard. With an event loop (given, or the running one at ``open()``), the sink is called **on
that loop** (so it may touch the fleet, and may be async); zenoh's callback threads only hand
the query over with ``call_soon_threadsafe``.

Failures are logged, never dropped silently: replies to a querier that has gone log at DEBUG
with the traceback; a command sink that raises is answered with the error and logged at INFO
(the traceback at DEBUG); a publishing round that raises is logged (rate-limited) and the next
round runs.
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import logging
import threading
import time
from collections.abc import Awaitable, Callable, Iterable
from typing import Any, Protocol, Self

import zenoh

from gcs.bus.schema import (
    SEVERITY_INFO,
    SEVERITY_WARNING,
    VERBS,
    CommandReply,
    CommandRequest,
    Event,
    EventKind,
    FormationStatus,
    ReplyKind,
    SchemaError,
    VehicleState,
    alive_gcs_key,
    alive_vehicle_key,
    cmd_key_all,
    events_key,
    formation_key,
    parse_key,
    state_key,
)
from gcs.bus.session import (
    JSON,
    BusConfig,
    SessionUser,
    best_effort,
    error_text,
    exc_info,
    open_listening,
    undeclare_and_close,
)

logger = logging.getLogger(__name__)

PUBLISH_PERIOD_S = 0.1
VEHICLE_LOST_S = 5.0  # no token for a vehicle not heard for this long
PUBLISH_ERROR_LOG_S = 5.0  # at most one log line per this many seconds for failing publish rounds


class StateSource(Protocol):
    """What the ground station exposes: called on the publishing thread/loop, must be quick."""

    def vehicle_states(self) -> Iterable[VehicleState]: ...

    def formation_status(self) -> FormationStatus | None: ...

    def drain_events(self) -> Iterable[Event]: ...


SinkResult = CommandReply | str | bool | tuple[bool, str] | None
CommandSink = Callable[[CommandRequest], SinkResult | Awaitable[SinkResult]]
"""Called with a validated request. Return None/True/a message string for success, False or
(False, reason) for a refusal, or a full CommandReply; raising means failure (the exception's
text is the error). May be a coroutine function when the bus has an event loop."""


class SnapshotBoard:
    """A ready-made StateSource: set the latest states, queue events (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._vehicles: dict[int, VehicleState] = {}
        self._formation: FormationStatus | None = None
        self._events: list[Event] = []

    def set_vehicle(self, state: VehicleState) -> None:
        with self._lock:
            self._vehicles[state.sysid] = state

    def remove_vehicle(self, sysid: int) -> None:
        with self._lock:
            self._vehicles.pop(sysid, None)

    def set_formation(self, status: FormationStatus | None) -> None:
        with self._lock:
            self._formation = status

    def add_event(self, event: Event) -> None:
        with self._lock:
            self._events.append(event)

    def vehicle_states(self) -> list[VehicleState]:
        with self._lock:
            return list(self._vehicles.values())

    def formation_status(self) -> FormationStatus | None:
        with self._lock:
            return self._formation

    def drain_events(self) -> list[Event]:
        with self._lock:
            events, self._events = self._events, []
        return events


def normalize_result(request: CommandRequest, result: SinkResult) -> CommandReply:
    if isinstance(result, CommandReply):
        return result
    if result is None or result is True:
        return CommandReply(ok=True, verb=request.verb, sysid=request.sysid, message="accepted")
    if result is False:
        return CommandReply.failure(request, "refused by the ground station", kind=ReplyKind.REFUSED)
    if isinstance(result, str):
        return CommandReply(ok=True, verb=request.verb, sysid=request.sysid, message=result)
    if isinstance(result, tuple) and len(result) == 2:
        ok, text = result
        if ok:
            return CommandReply(ok=True, verb=request.verb, sysid=request.sysid, message=str(text))
        return CommandReply.failure(request, str(text), kind=ReplyKind.REFUSED)
    return CommandReply.failure(request, f"command sink returned {type(result).__name__}, not a result")



class GcsBus(SessionUser):
    """The ground station's end of the bus (see the module docstring)."""

    def __init__(
        self,
        source: StateSource,
        sink: CommandSink,
        config: BusConfig | None = None,
        *,
        loop: asyncio.AbstractEventLoop | None = None,
        session: zenoh.Session | None = None,
        clock: Callable[[], float] = time.monotonic,
        command_timeout_s: float = 15.0,
        vehicle_lost_s: float = VEHICLE_LOST_S,
    ) -> None:
        self.source = source
        self.sink = sink
        self.config = config or BusConfig()
        self.fleet = self.config.fleet
        self.clock = clock
        self.command_timeout_s = command_timeout_s
        self.vehicle_lost_s = vehicle_lost_s
        self._loop = loop
        self._session = session
        self._owns_session = session is None
        self._queryables: list[Any] = []
        self._pubs: dict[int, Any] = {}
        self._formation_pub: Any = None
        self._events_pub: Any = None
        self._gcs_token: Any = None
        self._vehicle_tokens: dict[int, Any] = {}
        self._tasks: set[asyncio.Task[None]] = set()
        self._closed = False
        self.commands_served = 0
        self.published = 0
        self.publish_errors = 0
        self._publish_errors_logged = 0
        self._publish_error_logged_s = -float("inf")

    # lifecycle --------------------------------------------------------------------------------
    def open(self) -> Self:
        if self._loop is None:
            with contextlib.suppress(RuntimeError):
                self._loop = asyncio.get_running_loop()
        if self._session is None:
            self._session = open_listening(self.config)
        try:
            s = self._session
            self._formation_pub = s.declare_publisher(formation_key(self.fleet), encoding=JSON)
            self._events_pub = s.declare_publisher(
                events_key(self.fleet), encoding=JSON, congestion_control=zenoh.CongestionControl.BLOCK
            )
            # One queryable for every command key: a request on an unknown verb's key gets an
            # answer (UNKNOWN_VERB) instead of nobody's, which the client could only wait out.
            self._queryables.append(s.declare_queryable(cmd_key_all(self.fleet), self._on_query))
            self._gcs_token = s.liveliness().declare_token(alive_gcs_key(self.fleet))
            if self.config.secured:
                self._queryables.append(s.info.declare_link_events_listener(self._on_link_event))
        except BaseException:
            self.close()
            raise
        return self

    def _on_link_event(self, event: Any) -> None:
        """Log who joins and leaves a secured bus, with the role its identity has (zenoh thread)."""
        with best_effort("link event"):
            link = event.link
            ident = link.auth_identifier  # a TLS peer's certificate CN; None for user/password
            if event.kind == zenoh.SampleKind.DELETE:
                logger.info("fleet bus: peer %s (%s) left", link.dst, ident or link.zid)
                return
            if ident is None:
                logger.info("fleet bus: peer %s (zid %s) joined with a user/password (its role is its user's)",
                            link.dst, link.zid)
                return
            role = self.config.auth.role_of(str(ident))
            level = logging.INFO if role != "none" else logging.WARNING
            what = {"commander": "may command", "observer": "watch only: its commands are refused",
                    "none": "no role: it sees nothing and commands nothing"}[role]
            logger.log(level, "fleet bus: peer %s joined as %r (%s)", link.dst, str(ident), what)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for task in list(self._tasks):
            task.cancel()
        entities = [*self._queryables, *self._vehicle_tokens.values(), self._gcs_token]
        self._queryables.clear()
        self._vehicle_tokens.clear()
        undeclare_and_close(entities, self._session if self._owns_session else None)

    # publishing ------------------------------------------------------------------------------
    def publish_once(self) -> None:
        """Put one snapshot of every vehicle, the formation status and queued events."""
        if self._closed:
            return
        s = self.session
        heard: set[int] = set()
        for state in self.source.vehicle_states():
            pub = self._pubs.get(state.sysid)
            if pub is None:
                pub = self._pubs[state.sysid] = s.declare_publisher(state_key(self.fleet, state.sysid), encoding=JSON)
            pub.put(state.to_json())
            age = state.link.last_heard_s
            if age is not None and age == age and age < self.vehicle_lost_s:
                heard.add(state.sysid)
        for sysid in heard - self._vehicle_tokens.keys():
            self._vehicle_tokens[sysid] = s.liveliness().declare_token(alive_vehicle_key(self.fleet, sysid))
        for sysid in self._vehicle_tokens.keys() - heard:
            self._vehicle_tokens.pop(sysid).undeclare()
        status = self.source.formation_status()
        if status is not None:
            self._formation_pub.put(status.to_json())
        for event in self.source.drain_events():
            self.publish_event(event)
        self.published += 1

    def publish_event(self, event: Event) -> None:
        if not self._closed and self._events_pub is not None:
            self._events_pub.put(event.to_json())

    async def run(self, period_s: float = PUBLISH_PERIOD_S) -> None:
        """Publish every ``period_s`` until cancelled (drift-free schedule on the loop clock)."""
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while not self._closed:
            try:
                self.publish_once()
            except Exception as exc:  # a broken source or a closing session: the next round may work
                self._publish_failed(exc, loop.time())
            next_t += period_s
            delay = next_t - loop.time()
            if delay < -period_s:  # fell behind (a long stall): don't burst to catch up
                next_t = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))

    def _publish_failed(self, exc: Exception, now_s: float) -> None:
        self.publish_errors += 1
        if now_s - self._publish_error_logged_s < PUBLISH_ERROR_LOG_S:
            return
        n = self.publish_errors - self._publish_errors_logged
        self._publish_errors_logged = self.publish_errors
        self._publish_error_logged_s = now_s
        logger.warning("fleet bus: %d publishing round(s) failed, the last with %s", n, error_text(exc),
                       exc_info=exc_info(exc, logger))

    # commands --------------------------------------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        """zenoh callback thread: decode, then hand over to the loop (or serve here if none)."""
        verb = str(query.key_expr).rsplit("/", 1)[-1]
        if verb not in VERBS:
            self._finish(query, CommandReply.failure(verb, f"unknown command verb {verb!r}; one of {', '.join(VERBS)}",
                                                     kind=ReplyKind.UNKNOWN_VERB))
            return
        try:
            request = self._decode_request(query)
        except SchemaError as exc:
            self._finish(query, CommandReply.failure(verb, f"bad command request: {exc}", kind=ReplyKind.BAD_REQUEST))
            return
        loop = self._loop
        if loop is None:
            try:
                result = self.sink(request)
                if inspect.isawaitable(result):
                    if inspect.iscoroutine(result):
                        result.close()  # never awaited: no "was never awaited" warning
                    logger.error("fleet bus: the command sink is async but the bus has no event loop")
                    reply = CommandReply.failure(request, "ground station misconfigured: async sink without a loop")
                else:
                    reply = normalize_result(request, result)
            except Exception as exc:
                self._sink_failed(request, exc)
                reply = CommandReply.failure(request, error_text(exc))
            self._finish(query, reply)
            return
        try:
            loop.call_soon_threadsafe(self._spawn, query, request)
        except RuntimeError:  # loop closed
            self._finish(query, CommandReply.failure(request, "ground station is shutting down",
                                                     kind=ReplyKind.SHUTTING_DOWN))

    def _decode_request(self, query: zenoh.Query) -> CommandRequest:
        _, kind, _ = parse_key(str(query.key_expr))
        verb = kind.removeprefix("cmd:")
        payload = query.payload
        if payload is None:
            data: dict[str, Any] = {"v": 1, "verb": verb}
            return CommandRequest.from_dict(data)
        request = CommandRequest.from_json(payload.to_bytes())
        if request.verb != verb:
            raise SchemaError(f"request verb {request.verb!r} sent to the {verb!r} key")
        return request

    def _spawn(self, query: zenoh.Query, request: CommandRequest) -> None:
        if self._closed:
            self._finish(query, CommandReply.failure(request, "ground station is shutting down",
                                                     kind=ReplyKind.SHUTTING_DOWN))
            return
        task = asyncio.ensure_future(self._serve(query, request))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _serve(self, query: zenoh.Query, request: CommandRequest) -> None:
        reply: CommandReply | None = None
        try:
            result = self.sink(request)
            if inspect.isawaitable(result):
                result = await asyncio.wait_for(result, self.command_timeout_s)
            reply = normalize_result(request, result)
        except TimeoutError:
            reply = CommandReply.failure(request, f"timed out after {self.command_timeout_s:g} s in the ground station",
                                         kind=ReplyKind.TIMEOUT)
        except asyncio.CancelledError:
            reply = CommandReply.failure(request, "ground station is shutting down", kind=ReplyKind.SHUTTING_DOWN)
            raise
        except Exception as exc:
            self._sink_failed(request, exc)
            reply = CommandReply.failure(request, error_text(exc))
        finally:
            self._finish(query, reply or CommandReply.failure(request, "internal error"))

    @staticmethod
    def _sink_failed(request: CommandRequest, exc: Exception) -> None:
        # The querier gets the error in its reply; here it is logged for whoever reads the station's log.
        logger.info("fleet bus: command %s raised %s", request.describe(), error_text(exc),
                    exc_info=exc_info(exc, logger))

    def _finish(self, query: zenoh.Query, reply: CommandReply) -> None:
        try:
            with best_effort(f"replying to {reply.verb}"):  # the querier may be gone, or the session closed
                if reply.ok:
                    query.reply(query.key_expr, reply.to_json(), encoding=JSON)
                else:
                    query.reply_err(reply.to_json(), encoding=JSON)
        finally:
            with best_effort("finalizing the query"):
                untyped: Any = query  # zenoh's stub leaves drop() unannotated
                untyped.drop()
        self.commands_served += 1
        if reply.ok and reply.verb == "nudge":
            return   # the stick's nudges come at key-repeat rate: the mission says when it takes and lets go
        req_text = reply.verb if reply.sysid is None else f"{reply.verb} → vehicle {reply.sysid}"
        text = f"{req_text}: {reply.message or 'ok'}" if reply.ok else f"{req_text} FAILED: {reply.error}"
        with best_effort("publishing the command event"):
            self.publish_event(
                Event(
                    t_s=self.clock(),
                    kind=EventKind.COMMAND,
                    text=text,
                    severity=SEVERITY_INFO if reply.ok else SEVERITY_WARNING,
                    sysid=reply.sysid,
                )
            )

