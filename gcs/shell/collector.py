"""When the ground station lets Python's cyclic garbage collector run.

At 100 vehicles the heap holds tens of thousands of long-lived objects (the fleet's latest
messages, the link's accounting, the mission, the modules), and a collection of the old
generations walks them all: 15–100 ms measured, and a young collection that promotes into
them 0.5–4 ms. One falling inside a control tick delays every setpoint of that tick.

- ``settle_heap()``: once, after start-up: collect, then ``gc.freeze()`` what survived, so
  later collections never walk it again (the objects of start-up live as long as the process);
- ``no_collection()``: around a control tick (observe, law, pack, send): automatic collections
  are held off until the setpoints are out and run right after, between ticks (a tick allocates
  a few thousand objects; its garbage is acyclic and freed by reference counting anyway).
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


def settle_heap() -> None:
    """Collect once and move every surviving object to the permanent generation."""
    gc.collect()
    gc.freeze()


def release_heap() -> None:
    """Undo ``settle_heap`` (when the station ends): frozen objects become collectable again."""
    gc.unfreeze()


@contextmanager
def no_collection() -> Iterator[None]:
    """Hold automatic collections off inside the block (they run on the first allocation after it)."""
    if not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


__all__ = ["no_collection", "release_heap", "settle_heap"]
