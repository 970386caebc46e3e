"""The ground station's sans-IO MAVLink side: codec, link manager, command transactions,
autopilot adapters, vehicle proxies and the formation frame. No asyncio, sockets, zenoh or
textual: everything here is fed bytes or messages and ``now`` and returns what to send."""
