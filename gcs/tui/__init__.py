"""Textual ground station UI over the fleet bus (``gcs.bus.node``)."""

from gcs.tui.app import GroundStationApp
from gcs.tui.operator import BusClientLike

__all__ = ["BusClientLike", "GroundStationApp"]
