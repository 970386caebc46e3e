"""Waiting in Textual pilot tests: the app redraws from its client on a 10 Hz timer, so a test
waits for the frame that shows a change, not a fixed fraction of a second.

``next_frame(pilot, app, n)`` returns once the app has drawn ``n`` more frames (``app.frames``;
a frame started after this call reads the client as the test left it: the test and the app share
one event loop), then lets Textual repaint. ``until(pilot, predicate)`` is ``eventually_async``
with the pilot's pause between tries (the app keeps running while the test waits).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from tests.support.wait import eventually_async

FRAME_TIMEOUT_S = 5.0  # a 10 Hz refresh on a loaded machine


async def until(pilot: Any, predicate: Callable[[], Any], timeout_s: float = FRAME_TIMEOUT_S,
                what: str = "the app's state") -> Any:
    """``predicate()``'s first truthy value, the app running between tries; AssertionError after."""
    return await eventually_async(predicate, timeout_s, what, between=lambda: pilot.pause(0.02))


async def next_frame(pilot: Any, app: Any, n: int = 1, timeout_s: float = FRAME_TIMEOUT_S) -> None:
    """Until the app has drawn ``n`` frames from what its client holds now."""
    frames = app.frames
    await until(pilot, lambda: app.frames >= frames + n, timeout_s, f"{n} more frame(s) of the app")
    await pilot.pause()
