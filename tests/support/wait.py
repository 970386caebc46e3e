"""The one wait of the tests: a predicate and a deadline, never a fixed sleep.

``eventually(predicate, timeout_s, what)`` polls ``predicate`` until it returns something truthy
(and returns that), or raises ``AssertionError`` naming ``what`` (and ``detail()``, what the
test would want to see) once ``timeout_s`` of wall time have passed. The predicate is tried once
more at the deadline, so a slow machine that reaches the state just then passes. Between tries
it calls ``between()`` (default: sleep ``poll_s``): e.g. pump a socket, which waits by itself.

``eventually_async`` is the same in a coroutine: the predicate may be a coroutine function, and
``between`` an awaitable factory (default ``asyncio.sleep(poll_s)``; a Textual test passes
``pilot.pause``).

``wait_phase(world, phase, within_s)`` is the same on a simulated clock: it runs a scripted
world (tests/gcs/mission_world.py) until its mission reaches ``phase``, within ``within_s`` of
sim time.
"""

from __future__ import annotations

import asyncio
import inspect
import time
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

T = TypeVar("T")

POLL_S = 0.02


def _timed_out(what: str, timeout_s: float, detail: Callable[[], object] | None) -> AssertionError:
    more = f": {detail()}" if detail is not None else ""
    return AssertionError(f"timed out after {timeout_s:g} s waiting for {what}{more}")


def eventually(predicate: Callable[[], T], timeout_s: float, what: str = "the condition", *,
               poll_s: float = POLL_S, between: Callable[[], object] | None = None,
               detail: Callable[[], object] | None = None) -> T:
    """``predicate()``'s first truthy value within ``timeout_s`` (wall clock); AssertionError after."""
    deadline = time.monotonic() + timeout_s
    while True:
        got = predicate()
        if got:
            return got
        if time.monotonic() >= deadline:
            raise _timed_out(what, timeout_s, detail)
        if between is None:
            time.sleep(poll_s)
        else:
            between()


async def eventually_async(predicate: Callable[[], Any], timeout_s: float, what: str = "the condition", *,
                           poll_s: float = POLL_S, between: Callable[[], Awaitable[object]] | None = None,
                           detail: Callable[[], object] | None = None) -> Any:
    """``eventually`` in a coroutine; ``predicate`` may return an awaitable (it is awaited)."""
    deadline = time.monotonic() + timeout_s
    while True:
        got = predicate()
        if inspect.isawaitable(got):
            got = await got
        if got:
            return got
        if time.monotonic() >= deadline:
            raise _timed_out(what, timeout_s, detail)
        await (asyncio.sleep(poll_s) if between is None else between())


def wait_phase(world: Any, phase: Any, within_s: float = 60.0) -> None:
    """Run ``world`` (sim time) until its mission is in ``phase``, at most ``within_s`` more."""
    world.run(world.net.now_s + within_s, stop_at=phase)
    assert world.mission.phase is phase, (world.mission.phase, world.log()[-5:])
