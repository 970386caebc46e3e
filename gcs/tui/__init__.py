"""Textual ground station UI over the fleet bus (``gcs.bus``)."""

from gcs.tui.app import BusClientLike, GroundStationApp

__all__ = ["BusClientLike", "GroundStationApp"]
