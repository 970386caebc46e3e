"""Shared fixtures of the vehicle tests; the helpers behind them are in vsim_wire.py.

In process: ``sim`` (Vehicle + Endpoint in sim time), ``gcs`` (a scripted ground station on it),
``recording_sim`` (the endpoint talks to a RecordingVehicle), ``fake_clock``.
Over real UDP (the tests using these carry ``@pytest.mark.e2e``): ``client`` (a raw pymavlink
GCS socket) and ``vehicle_proc`` (a ``vehicle_sim`` process streaming to it, first HEARTBEAT seen).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.support.procs import Child
from tests.support.vsim_wire import SPEEDUP, Client, FakeClock, Gcs, RecordingVehicle, Sim, start_vehicle


@pytest.fixture
def fake_clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def sim() -> Sim:
    return Sim()


@pytest.fixture
def gcs(sim: Sim) -> Gcs:
    return Gcs(sim)


@pytest.fixture
def recording_sim() -> Sim:
    return Sim(wrap=RecordingVehicle)


@pytest.fixture
def client() -> Iterator[Client]:
    c = Client()
    yield c
    c.close()


@pytest.fixture
def vehicle_proc(client: Client) -> Iterator[Child]:
    with start_vehicle("--sysid", "1", "--port", "0", "--gcs", f"127.0.0.1:{client.port}",
                       "--speedup", str(SPEEDUP)) as proc:
        client.wait("first HEARTBEAT", lambda: "HEARTBEAT" in client.latest, timeout=15.0)
        yield proc
