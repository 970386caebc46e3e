"""A fleet bus end's zenoh session: its configuration (``BusConfig``), opening a listening one,
and the teardown both ends share. No bus payloads here (``gcs.bus.schema``).

Teardown is best effort: a step that fails because the other side is gone logs at DEBUG with
the traceback and the rest goes on; a session left open with callback entities keeps the
interpreter from exiting, so it is closed whatever happened before.
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Self

import zenoh

from gcs.bus.auth import BusAuth, check_listen
from gcs.bus.schema import DEFAULT_FLEET, state_key

logger = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
JSON = zenoh.Encoding.APPLICATION_JSON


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


def open_listening(config: BusConfig) -> zenoh.Session:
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



def error_text(exc: BaseException) -> str:
    """``Type: text`` of an exception, for a reply or a log line."""
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def exc_info(exc: BaseException, log: logging.Logger) -> BaseException | None:
    """Attach a traceback only when ``log`` has DEBUG on (a WARNING line stays one line)."""
    return exc if log.isEnabledFor(logging.DEBUG) else None


@contextlib.contextmanager
def best_effort(what: str) -> Iterator[None]:
    """For teardown steps that may fail when the other side is gone: log at DEBUG, carry on."""
    try:
        yield
    except Exception:
        logger.debug("%s failed (ignored)", what, exc_info=True)


def undeclare_and_close(entities: Iterable[Any], session: zenoh.Session | None) -> None:
    """Undeclare subscribers, queryables and tokens (best effort), then close the session we
    own: an unclosed session with callback entities keeps the process from exiting."""
    try:
        for ent in entities:
            if ent is not None:
                with best_effort(f"undeclaring {ent!r}"):
                    ent.undeclare()
    finally:
        if session is not None:
            untyped: Any = session  # zenoh's stub leaves close() unannotated
            untyped.close()


class SessionUser:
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
