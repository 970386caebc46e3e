"""A fleet bus (``GcsBus``) opened in the test's own process on a port nobody else can take."""

from __future__ import annotations

from collections.abc import Callable

from gcs.bus.node import BusEndpointInUse, GcsBus
from tests.support.procs import on_a_free_port


def open_on_a_free_port(make: Callable[[str], GcsBus], host: str = "127.0.0.1") -> tuple[GcsBus, str]:
    """``make(endpoint)``, opened, listening on ``tcp/HOST:PORT`` (another port if that one was taken
    before the bus could listen); the open bus and its endpoint."""
    def opened(port: int) -> tuple[GcsBus, str]:
        endpoint = f"tcp/{host}:{port}"
        bus = make(endpoint)
        bus.open()
        return bus, endpoint
    return on_a_free_port(opened, taken=(BusEndpointInUse,))
