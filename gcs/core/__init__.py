"""The ground station's sans-IO core (``gcs.core.station.StationCore``): no asyncio, sockets, zenoh or textual."""
