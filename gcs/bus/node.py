r"""The fleet bus on Eclipse Zenoh: the ground station publishes, observers subscribe and command.

Key space and payloads: ``gcs.bus.schema``. Two ends, each owning its zenoh session (closed in
``close()`` / ``__exit__``):

* ``GcsBus`` (``gcs.bus.server``): inside the ground station; publishes a ``StateSource`` and
  serves every ``cmd/<verb>`` request with a typed ``CommandReply``;
* ``BusClient`` (``gcs.bus.client``): for the TUI and any observer; a coalescing latest-value
  store read as ``BusSnapshot``\ s, and commands.

Their session's configuration and teardown are ``gcs.bus.session``. This module names them
all in one place, for the callers that want "the bus".
"""

from __future__ import annotations

from gcs.bus.client import EVENTS_KEPT, BusClient, BusSnapshot, LatestStore
from gcs.bus.server import (
    PUBLISH_PERIOD_S,
    VEHICLE_LOST_S,
    CommandSink,
    GcsBus,
    SinkResult,
    SnapshotBoard,
    StateSource,
    normalize_result,
)
from gcs.bus.session import DEFAULT_ENDPOINT, BusConfig, BusEndpointInUse

__all__ = [
    "DEFAULT_ENDPOINT", "EVENTS_KEPT", "PUBLISH_PERIOD_S", "VEHICLE_LOST_S", "BusClient", "BusConfig",
    "BusEndpointInUse", "BusSnapshot", "CommandSink", "GcsBus", "LatestStore", "SinkResult", "SnapshotBoard",
    "StateSource", "normalize_result",
]
