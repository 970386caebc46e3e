"""Textual ground station UI over the fleet bus (``gcs.bus.node``)."""

from gcs.tui.app import BusClientLike, GroundStationApp

__all__ = ["BusClientLike", "GroundStationApp"]
