"""Interop with a third-party client: MAVSDK 4.x (in-process C++ library) flies a vehicle_sim process."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import time

import pytest

mavsdk = pytest.importorskip("mavsdk")
mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

pytestmark = [pytest.mark.e2e, pytest.mark.asyncio]
SPEEDUP = 4.0


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _until(what: str, pred, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if await pred():
            return
        await asyncio.sleep(0.05)   # polling interval only; correctness comes from the predicate
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def mavsdk_port():
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", "--sysid", "1", "--port", str(_free_port()),
                             "--gcs", f"127.0.0.1:{port}", "--speedup", str(SPEEDUP)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield port
    finally:
        proc.kill()
        proc.communicate(timeout=10)


async def test_mavsdk_arm_takeoff_offboard(mavsdk_port: int) -> None:
    mavsdk.log_subscribe(lambda level, msg, file, line: level < mavsdk.LogLevel.WARN)
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{mavsdk_port}")
        system = await sdk.first_autopilot(timeout_s=15.0)
        assert system is not None
        action, tel, offboard = ActionAsync(system), TelemetryAsync(system), OffboardAsync(system)

        async def gps_ok() -> bool:
            h = await tel.health()   # the position estimate, not only the GPS fix (ArduCopter's start-up)
            return h.is_global_position_ok and h.is_home_position_ok and h.is_armable

        await _until("position estimate", gps_ok)
        await action.set_takeoff_altitude(5.0)
        await action.arm()
        await action.takeoff()

        async def at_altitude() -> bool:
            return (await tel.position()).relative_altitude_m > 4.5

        await _until("takeoff altitude", at_altitude)

        async def in_air() -> bool:
            return (await tel.landed_state()).name == "IN_AIR"

        await _until("IN_AIR", in_air)
        n0 = (await tel.position_velocity_ned()).position.north_m
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await offboard.start()
        await offboard.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 0.0))

        async def moved_north() -> bool:
            return (await tel.position_velocity_ned()).position.north_m - n0 > 5.0

        await _until("offboard velocity north", moved_north)
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await action.land()

        async def landed() -> bool:
            return not await tel.armed()

        await _until("landed and disarmed", landed, timeout_s=40.0)
