"""Interop with a third-party client: MAVSDK 4.x (in-process C++ library) flies a vehicle_sim process."""

from __future__ import annotations

import socket

import pytest

mavsdk = pytest.importorskip("mavsdk")
mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

from tests.support.procs import free_port  # noqa: E402
from tests.support.vsim_wire import start_vehicle  # noqa: E402
from tests.support.wait import eventually_async  # noqa: E402

pytestmark = [pytest.mark.e2e, pytest.mark.asyncio]
SPEEDUP = 4.0


@pytest.fixture
def mavsdk_port():
    port = free_port(socket.SOCK_DGRAM)  # MAVSDK's udpin port (MAVSDK binds it, in this process)
    with start_vehicle("--sysid", "1", "--port", "0", "--gcs", f"127.0.0.1:{port}", "--speedup", str(SPEEDUP)):
        yield port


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

        await eventually_async(gps_ok, 20.0, "position estimate")
        await action.set_takeoff_altitude(5.0)
        await action.arm()
        await action.takeoff()

        async def at_altitude() -> bool:
            return (await tel.position()).relative_altitude_m > 4.5

        await eventually_async(at_altitude, 20.0, "takeoff altitude")

        async def in_air() -> bool:
            return (await tel.landed_state()).name == "IN_AIR"

        await eventually_async(in_air, 20.0, "IN_AIR")
        n0 = (await tel.position_velocity_ned()).position.north_m
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await offboard.start()
        await offboard.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 0.0))

        async def moved_north() -> bool:
            return (await tel.position_velocity_ned()).position.north_m - n0 > 5.0

        await eventually_async(moved_north, 20.0, "offboard velocity north")
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await action.land()

        async def landed() -> bool:
            return not await tel.armed()

        await eventually_async(landed, 40.0, "landed and disarmed")
