"""An observer's end of the fleet bus (``BusClient``): for the TUI and any other observer.

Zenoh callbacks only write the newest payload into a ``LatestStore`` (plain dict writes;
nothing else happens on those threads); ``snapshot()`` gives an immutable ``BusSnapshot`` for
rendering at the UI's own rate. ``command()`` / ``await send()`` query the ground station and
always answer with a ``CommandReply`` (``ReplyKind.NO_STATION`` when nobody serves the key).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Self

import zenoh

from gcs.bus.schema import (
    DEFAULT_FLEET,
    CommandReply,
    CommandRequest,
    Event,
    FormationStatus,
    ReplyKind,
    SchemaError,
    VehicleState,
    alive_gcs_key,
    alive_key_all,
    cmd_key,
    events_key,
    formation_key,
    parse_key,
    state_key_all,
)
from gcs.bus.session import JSON, BusConfig, SessionUser, error_text, undeclare_and_close

logger = logging.getLogger(__name__)

EVENTS_KEPT = 500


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


class BusClient(SessionUser):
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
        undeclare_and_close(entities, self._session if self._owns_session else None)

    def snapshot(self) -> BusSnapshot:
        return self.store.snapshot(self.fleet)

    def command(self, request: CommandRequest, timeout_s: float = 5.0) -> CommandReply:
        """Send one command and wait for the ground station's reply (blocking)."""
        if self._closed:
            return CommandReply.failure(request, "bus client is closed", kind=ReplyKind.BUS_ERROR)
        if self.source and not request.source:
            request = dataclasses.replace(request, source=self.source)
        key = cmd_key(self.fleet, request.verb)
        t0 = time.monotonic()
        try:
            replies = list(self.session.get(key, payload=request.to_json(), encoding=JSON, timeout=timeout_s))
        except Exception as exc:  # zenoh.ZError, a closed session: the caller gets it as a failed reply
            logger.debug("fleet bus: query %s failed", key, exc_info=True)
            return CommandReply.failure(request, f"bus error: {error_text(exc)}", kind=ReplyKind.BUS_ERROR)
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
                return CommandReply.failure(request, f"bad reply from the ground station: {exc}",
                                            kind=ReplyKind.BUS_ERROR)
        if elapsed >= 0.9 * timeout_s:
            return CommandReply.failure(request, f"no reply from the ground station within {timeout_s:g} s ({key})",
                                        kind=ReplyKind.TIMEOUT)
        if self.snapshot().gcs_alive:  # the station is there, but its access control serves us no command
            return CommandReply.failure(request, f"refused: the ground station serves no {key} to this bus "
                                                 f"identity (read-only observer?)", kind=ReplyKind.NOT_SERVED)
        return CommandReply.failure(request, f"no ground station: nobody serves {key} (is gcs running and reachable?)",
                                    kind=ReplyKind.NO_STATION)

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
