"""The fleet bus on Eclipse Zenoh: the ground station publishes, observers subscribe and command.

Key space and payloads: ``gcs.bus.schema``. Two ends:

* ``GcsBus(source, sink, config)``: inside the ground station. ``publish_once()`` (or the
  ``run()`` task, 10 Hz) takes a snapshot from a ``StateSource`` and puts it on the bus; the
  ``cmd/<verb>`` queryables decode a ``CommandRequest``, call the ``CommandSink`` and reply with
  a ``CommandReply`` (bad request, sink error or timeout: a reply with ``ok`` false and a clear
  ``error``). It holds the ``alive/gcs`` token and one ``alive/vehicle/<sysid>`` token per
  vehicle that is being heard. With an event loop (given, or the running one at ``open()``),
  the sink is called **on that loop** (so it may touch the fleet, and may be async); zenoh's
  callback threads only hand the query over with ``call_soon_threadsafe``.
* ``BusClient(config)``: for the TUI and any observer. Zenoh callbacks only write the newest
  payload into a ``LatestStore`` (plain dict writes; nothing else happens on those threads);
  ``snapshot()`` gives an immutable copy for rendering at the UI's own rate. ``command()`` /
  ``await send()`` query the ground station and say "no ground station" when nobody answers.

Both own their zenoh session and close it in ``close()`` / ``__exit__`` (a zenoh session left
open with callback subscribers keeps the interpreter from exiting).

Failures are logged (``logging.getLogger(__name__)``), never dropped silently: best-effort
teardown steps and replies to a querier that has gone log at DEBUG with the traceback; a
command sink that raises is answered with the error and logged at INFO (the traceback at
DEBUG); a publishing round that raises is logged (rate-limited) and the next round runs.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import errno
import inspect
import json
import logging
import re
import threading
import time
from collections import deque
from collections.abc import Awaitable, Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol, Self

import zenoh

from gcs.bus.auth import BusAuth, check_listen
from gcs.bus.schema import (
    DEFAULT_FLEET,
    SEVERITY_INFO,
    SEVERITY_WARNING,
    VERBS,
    CommandReply,
    CommandRequest,
    Event,
    FormationStatus,
    SchemaError,
    VehicleState,
    alive_gcs_key,
    alive_key_all,
    alive_vehicle_key,
    cmd_key,
    events_key,
    formation_key,
    parse_key,
    state_key,
    state_key_all,
)

logger = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
PUBLISH_PERIOD_S = 0.1
VEHICLE_LOST_S = 5.0  # no token for a vehicle not heard for this long
PUBLISH_ERROR_LOG_S = 5.0  # at most one log line per this many seconds for failing publish rounds
EVENTS_KEPT = 500
JSON = zenoh.Encoding.APPLICATION_JSON


# ---------------------------------------------------------------------------------------------
# configuration


def _check_endpoint(ep: str) -> str:
    proto, sep, rest = ep.partition("/")
    if not sep or not proto or not rest:
        raise ValueError(f"bad zenoh endpoint {ep!r}: expected e.g. tcp/127.0.0.1:7447")
    return ep


@dataclass(frozen=True)
class BusConfig:
    """How a bus end joins zenoh. The default is the ground station's: a peer listening on
    loopback TCP 7447 with multicast scouting off (nothing on the LAN sees it unless asked)."""

    fleet: str = DEFAULT_FLEET
    mode: str = "peer"  # "peer" | "client" | "router"
    listen: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    lease_ms: int | None = None  # transport lease; lower (e.g. 1000) to detect frozen peers faster
    auth: BusAuth = field(default_factory=BusAuth)  # authentication and (station) access control

    def __post_init__(self) -> None:
        if self.mode not in ("peer", "client", "router"):
            raise ValueError(f"bad zenoh mode {self.mode!r}: peer, client or router")
        for ep in (*self.listen, *self.connect):
            _check_endpoint(ep)
        state_key(self.fleet, 1)  # validates the fleet name
        if self.lease_ms is not None and self.lease_ms <= 0:
            raise ValueError("lease_ms must be > 0")
        if self.listen:
            check_listen(self.listen, self.auth)  # BusAuthError (a ValueError): one line

    @classmethod
    def client(cls, connect: str | Iterable[str] = DEFAULT_ENDPOINT, *, fleet: str = DEFAULT_FLEET,
               **kwargs: Any) -> BusConfig:
        """An observer's config: connect to the ground station (or a router), listen nowhere."""
        eps = (connect,) if isinstance(connect, str) else tuple(connect)
        return cls(fleet=fleet, listen=(), connect=eps, **kwargs)

    def to_zenoh(self) -> zenoh.Config:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.lease_ms is not None:
            conf.insert_json5("transport/link/tx/lease", str(int(self.lease_ms)))
        for path, value in self.auth.zenoh_fragments(self.fleet).items():
            conf.insert_json5(path, json.dumps(value))
        return conf

    @property
    def secured(self) -> bool:
        """Does this end authenticate its peers (so that a local client must share its session)?"""
        return self.auth.authenticates


class BusEndpointInUse(OSError):
    """A listen endpoint of the bus is taken (zenoh's own error names Rust source files)."""

    def __init__(self, endpoint: str, detail: str) -> None:
        super().__init__(errno.EADDRINUSE, f"fleet bus endpoint {endpoint} is in use")
        self.endpoint = endpoint
        self.detail = detail  # zenoh's text, for --debug

    @property
    def suggestion(self) -> str:
        """The same endpoint with ``PORT`` for the port: what to pass to ``--bus-listen`` instead."""
        head, _, _ = self.endpoint.rpartition(":")
        return f"{head}:PORT" if head else "tcp/127.0.0.1:PORT"

    def __str__(self) -> str:
        return str(self.strerror)


_IN_USE = re.compile(r"bound to (\S+?):\s*\[.*?(?:Address already in use|os error 98)", re.IGNORECASE)


def _open_listening(config: BusConfig) -> zenoh.Session:
    """``zenoh.open``, with a taken listen port as ``BusEndpointInUse`` (one line for the user)."""
    try:
        return zenoh.open(config.to_zenoh())
    except zenoh.ZError as exc:
        text = str(exc)
        m = _IN_USE.search(text)
        if m is None and "address already in use" not in text.lower():
            raise
        endpoint = m.group(1) if m else (config.listen[0] if config.listen else "?")
        raise BusEndpointInUse(endpoint, text) from exc


# ---------------------------------------------------------------------------------------------
# the ground-station end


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
        return CommandReply.failure(request, "refused by the ground station")
    if isinstance(result, str):
        return CommandReply(ok=True, verb=request.verb, sysid=request.sysid, message=result)
    if isinstance(result, tuple) and len(result) == 2:
        ok, text = result
        if ok:
            return CommandReply(ok=True, verb=request.verb, sysid=request.sysid, message=str(text))
        return CommandReply.failure(request, str(text))
    return CommandReply.failure(request, f"command sink returned {type(result).__name__}, not a result")


def _error_text(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _exc_info(exc: BaseException) -> BaseException | None:
    """Attach a traceback only when DEBUG is on (a WARNING line stays one line)."""
    return exc if logger.isEnabledFor(logging.DEBUG) else None


@contextlib.contextmanager
def _best_effort(what: str) -> Iterator[None]:
    """For teardown steps that may fail when the other side is gone: log at DEBUG, carry on."""
    try:
        yield
    except Exception:
        logger.debug("%s failed (ignored)", what, exc_info=True)


def _undeclare_and_close(entities: Iterable[Any], session: zenoh.Session | None) -> None:
    """Undeclare subscribers, queryables and tokens (best effort), then close the session we
    own: an unclosed session with callback entities keeps the process from exiting."""
    try:
        for ent in entities:
            if ent is not None:
                with _best_effort(f"undeclaring {ent!r}"):
                    ent.undeclare()
    finally:
        if session is not None:
            untyped: Any = session  # zenoh's stub leaves close() unannotated
            untyped.close()


class _SessionUser:
    """A zenoh session's user: ``with`` opens and closes it; ``session`` once open."""

    _session: zenoh.Session | None

    def open(self) -> Self:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        assert self._session is not None, f"{type(self).__name__} not open"
        return self._session


class GcsBus(_SessionUser):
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
            self._session = _open_listening(self.config)
        try:
            s = self._session
            self._formation_pub = s.declare_publisher(formation_key(self.fleet), encoding=JSON)
            self._events_pub = s.declare_publisher(
                events_key(self.fleet), encoding=JSON, congestion_control=zenoh.CongestionControl.BLOCK
            )
            for verb in VERBS:
                self._queryables.append(s.declare_queryable(cmd_key(self.fleet, verb), self._on_query))
            self._gcs_token = s.liveliness().declare_token(alive_gcs_key(self.fleet))
            if self.config.secured:
                self._queryables.append(s.info.declare_link_events_listener(self._on_link_event))
        except BaseException:
            self.close()
            raise
        return self

    def _on_link_event(self, event: Any) -> None:
        """Log who joins and leaves a secured bus, with the role its identity has (zenoh thread)."""
        with _best_effort("link event"):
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
        _undeclare_and_close(entities, self._session if self._owns_session else None)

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
        logger.warning("fleet bus: %d publishing round(s) failed, the last with %s", n, _error_text(exc),
                       exc_info=_exc_info(exc))

    # commands --------------------------------------------------------------------------------
    def _on_query(self, query: zenoh.Query) -> None:
        """zenoh callback thread: decode, then hand over to the loop (or serve here if none)."""
        try:
            request = self._decode_request(query)
        except SchemaError as exc:
            verb = str(query.key_expr).rsplit("/", 1)[-1]
            self._finish(query, CommandReply.failure(verb, f"bad command request: {exc}"))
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
                reply = CommandReply.failure(request, _error_text(exc))
            self._finish(query, reply)
            return
        try:
            loop.call_soon_threadsafe(self._spawn, query, request)
        except RuntimeError:  # loop closed
            self._finish(query, CommandReply.failure(request, "ground station is shutting down"))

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
            self._finish(query, CommandReply.failure(request, "ground station is shutting down"))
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
            reply = CommandReply.failure(request, f"timed out after {self.command_timeout_s:g} s in the ground station")
        except asyncio.CancelledError:
            reply = CommandReply.failure(request, "ground station is shutting down")
            raise
        except Exception as exc:
            self._sink_failed(request, exc)
            reply = CommandReply.failure(request, _error_text(exc))
        finally:
            self._finish(query, reply or CommandReply.failure(request, "internal error"))

    @staticmethod
    def _sink_failed(request: CommandRequest, exc: Exception) -> None:
        # The querier gets the error in its reply; here it is logged for whoever reads the station's log.
        logger.info("fleet bus: command %s raised %s", request.describe(), _error_text(exc), exc_info=_exc_info(exc))

    def _finish(self, query: zenoh.Query, reply: CommandReply) -> None:
        try:
            with _best_effort(f"replying to {reply.verb}"):  # the querier may be gone, or the session closed
                if reply.ok:
                    query.reply(query.key_expr, reply.to_json(), encoding=JSON)
                else:
                    query.reply_err(reply.to_json(), encoding=JSON)
        finally:
            with _best_effort("finalizing the query"):
                untyped: Any = query  # zenoh's stub leaves drop() unannotated
                untyped.drop()
        self.commands_served += 1
        req_text = reply.verb if reply.sysid is None else f"{reply.verb} → vehicle {reply.sysid}"
        text = f"{req_text}: {reply.message or 'ok'}" if reply.ok else f"{req_text} FAILED: {reply.error}"
        with _best_effort("publishing the command event"):
            self.publish_event(
                Event(
                    t_s=self.clock(),
                    kind="command",
                    text=text,
                    severity=SEVERITY_INFO if reply.ok else SEVERITY_WARNING,
                    sysid=reply.sysid,
                )
            )


# ---------------------------------------------------------------------------------------------
# the observer end


@dataclass(frozen=True)
class BusSnapshot:
    """An immutable view of the store, taken at ``now_s`` (the client's clock)."""

    now_s: float
    vehicles: dict[int, VehicleState] = field(default_factory=dict)
    received_s: dict[int, float] = field(default_factory=dict)  # client clock of each vehicle's last state
    formation: FormationStatus | None = None
    events: tuple[Event, ...] = ()
    events_total: int = 0  # events ever received: events[-k:] are new if events_total grew by k
    gcs_alive: bool = False
    alive_vehicles: frozenset[int] = frozenset()
    decode_errors: int = 0
    last_error: str = ""

    def age_s(self, sysid: int) -> float:
        t = self.received_s.get(sysid)
        return float("inf") if t is None else max(0.0, self.now_s - t)


class LatestStore:
    """Coalescing latest-value store. ``on_*`` run on zenoh threads and only assign."""

    def __init__(self, clock: Callable[[], float] = time.monotonic, events_kept: int = EVENTS_KEPT) -> None:
        self.clock = clock
        self.vehicles: dict[int, VehicleState] = {}
        self.received_s: dict[int, float] = {}
        self.formation: FormationStatus | None = None
        self.events: deque[Event] = deque(maxlen=events_kept)
        self.events_total = 0
        self.alive: dict[str, bool] = {}
        self.decode_errors = 0
        self.last_error = ""

    def _bad(self, key: str, exc: Exception) -> None:
        self.decode_errors += 1
        self.last_error = f"{key}: {exc}"
        logger.debug("fleet bus: bad payload on %s: %s", key, exc)  # counted in snapshots (decode_errors)

    def on_state(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            if sample.kind == zenoh.SampleKind.DELETE:
                _, _, sysid = parse_key(key)
                if sysid is not None:
                    self.vehicles.pop(sysid, None)
                return
            state = VehicleState.from_json(sample.payload.to_bytes())
        except (SchemaError, ValueError) as exc:
            self._bad(key, exc)
            return
        self.vehicles[state.sysid] = state
        self.received_s[state.sysid] = self.clock()

    def on_formation(self, sample: zenoh.Sample) -> None:
        try:
            self.formation = FormationStatus.from_json(sample.payload.to_bytes())
        except SchemaError as exc:
            self._bad(str(sample.key_expr), exc)

    def on_event(self, sample: zenoh.Sample) -> None:
        try:
            event = Event.from_json(sample.payload.to_bytes())
        except SchemaError as exc:
            self._bad(str(sample.key_expr), exc)
            return
        self.events.append(event)
        self.events_total += 1

    def on_alive(self, sample: zenoh.Sample) -> None:
        self.alive[str(sample.key_expr)] = sample.kind == zenoh.SampleKind.PUT

    def snapshot(self, fleet: str = DEFAULT_FLEET) -> BusSnapshot:
        alive = dict(self.alive)
        vehicles_alive = set()
        for key, up in alive.items():
            if not up:
                continue
            with contextlib.suppress(SchemaError):
                _, kind, sysid = parse_key(key)
                if kind == "alive_vehicle" and sysid is not None:
                    vehicles_alive.add(sysid)
        return BusSnapshot(
            now_s=self.clock(),
            vehicles=dict(self.vehicles),
            received_s=dict(self.received_s),
            formation=self.formation,
            events=tuple(self.events),
            events_total=self.events_total,
            gcs_alive=alive.get(alive_gcs_key(fleet), False),
            alive_vehicles=frozenset(vehicles_alive),
            decode_errors=self.decode_errors,
            last_error=self.last_error,
        )


class BusClient(_SessionUser):
    """An observer/commander of one fleet (see the module docstring)."""

    def __init__(
        self,
        config: BusConfig | None = None,
        *,
        session: zenoh.Session | None = None,
        clock: Callable[[], float] = time.monotonic,
        source: str = "",
    ) -> None:
        self.config = config or BusConfig.client()
        self.fleet = self.config.fleet
        self.store = LatestStore(clock)
        self.source = source
        self._session = session
        self._owns_session = session is None
        self._entities: list[Any] = []
        self._closed = False

    def open(self) -> Self:
        if self._session is None:
            self._session = zenoh.open(self.config.to_zenoh())
        try:
            s, st, f = self._session, self.store, self.fleet
            self._entities = [
                s.declare_subscriber(state_key_all(f), st.on_state),
                s.declare_subscriber(formation_key(f), st.on_formation),
                s.declare_subscriber(events_key(f), st.on_event),
                s.liveliness().declare_subscriber(alive_key_all(f), st.on_alive, history=True),
            ]
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        entities = list(self._entities)
        self._entities.clear()
        _undeclare_and_close(entities, self._session if self._owns_session else None)

    def snapshot(self) -> BusSnapshot:
        return self.store.snapshot(self.fleet)

    def command(self, request: CommandRequest, timeout_s: float = 5.0) -> CommandReply:
        """Send one command and wait for the ground station's reply (blocking)."""
        if self._closed:
            return CommandReply.failure(request, "bus client is closed")
        if self.source and not request.source:
            request = dataclasses.replace(request, source=self.source)
        key = cmd_key(self.fleet, request.verb)
        t0 = time.monotonic()
        try:
            replies = list(self.session.get(key, payload=request.to_json(), encoding=JSON, timeout=timeout_s))
        except Exception as exc:  # zenoh.ZError, a closed session: the caller gets it as a failed reply
            logger.debug("fleet bus: query %s failed", key, exc_info=True)
            return CommandReply.failure(request, f"bus error: {_error_text(exc)}")
        elapsed = time.monotonic() - t0
        for reply in replies:
            sample = reply.ok
            err = reply.err
            if sample is not None:
                raw = sample.payload.to_bytes()
            elif err is not None:
                raw = err.payload.to_bytes()
            else:
                continue
            try:
                return CommandReply.from_json(raw)
            except SchemaError as exc:
                text = raw.decode("utf-8", "replace")
                if sample is None:
                    return CommandReply.failure(request, text or "error reply without text")
                return CommandReply.failure(request, f"bad reply from the ground station: {exc}")
        if elapsed >= 0.9 * timeout_s:
            return CommandReply.failure(request, f"no reply from the ground station within {timeout_s:g} s ({key})")
        if self.snapshot().gcs_alive:  # the station is there, but its access control serves us no command
            return CommandReply.failure(request, f"refused: the ground station serves no {key} to this bus "
                                                 f"identity (read-only observer?)")
        return CommandReply.failure(request, f"no ground station: nobody serves {key} (is gcs running and reachable?)")

    async def send(self, request: CommandRequest, timeout_s: float = 5.0) -> CommandReply:
        """``command`` without blocking the event loop."""
        return await asyncio.to_thread(self.command, request, timeout_s)

    def wait_until(self, predicate: Callable[[BusSnapshot], bool], timeout_s: float, poll_s: float = 0.01) -> bool:
        """Poll snapshots until ``predicate`` holds (for scripts and tests; blocking)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate(self.snapshot()):
                return True
            time.sleep(poll_s)
        return predicate(self.snapshot())
