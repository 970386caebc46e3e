"""Interop with a third-party client: MAVSDK 4.x (in-process C++ library) flies a vehicle_sim process:
offboard velocity, and a mission uploaded with its mission plugin flown in AUTO."""

from __future__ import annotations

import math
import socket

import pytest

mavsdk = pytest.importorskip("mavsdk")
mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.mission import MissionItem, MissionPlan  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from tests.support import missions  # noqa: E402
from tests.support.procs import free_port  # noqa: E402
from tests.support.vsim_wire import start_vehicle  # noqa: E402
from tests.support.wait import eventually_async  # noqa: E402
from vehicle_sim.telemetry import Home  # noqa: E402

pytestmark = [pytest.mark.e2e, pytest.mark.asyncio]
SPEEDUP = 4.0
M = mavlink2


@pytest.fixture
def mavsdk_port():
    port = free_port(socket.SOCK_DGRAM)  # MAVSDK's udpin port (MAVSDK binds it, in this process)
    with start_vehicle("--sysid", "1", "--port", "0", "--gcs", f"127.0.0.1:{port}", "--speedup", str(SPEEDUP)):
        yield port


async def _ready(sdk: Mavsdk, port: int):
    """The vehicle on ``port``, once it has the position estimate it arms with."""
    mavsdk.log_subscribe(lambda level, msg, file, line: level < mavsdk.LogLevel.WARN)
    await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await sdk.first_autopilot(timeout_s=15.0)
    assert system is not None
    tel = TelemetryAsync(system)

    async def gps_ok() -> bool:
        h = await tel.health()   # the position estimate, not only the GPS fix (ArduCopter's start-up)
        return h.is_global_position_ok and h.is_home_position_ok and h.is_armable

    await eventually_async(gps_ok, 30.0, "position estimate")
    return system


async def test_mavsdk_arm_takeoff_offboard(mavsdk_port: int) -> None:
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        system = await _ready(sdk, mavsdk_port)
        action, tel, offboard = ActionAsync(system), TelemetryAsync(system), OffboardAsync(system)
        await _take_off(action, tel, 5.0, 20.0)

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


async def _take_off(action: ActionAsync, tel: TelemetryAsync, alt_m: float, timeout_s: float) -> None:
    """Arm, take off to ``alt_m`` and wait (up to ``timeout_s``) until within 0.5 m of it."""
    await action.set_takeoff_altitude(alt_m)
    await action.arm()
    await action.takeoff()

    async def at_altitude() -> bool:
        return (await tel.position()).relative_altitude_m > alt_m - 0.5

    await eventually_async(at_altitude, timeout_s, "takeoff altitude")


def _plan(home: Home) -> MissionPlan:
    """The square as MAVSDK's mission items. This MAVSDK sends its first item as mission item 0,
    which ArduCopter keeps as home, not as a waypoint (vehicle_sim does the same): a placeholder
    at home goes first, as users of MAVSDK with ArduPilot write it."""
    corners = [(0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0)]  # 20 m legs: 16 s at 5 m/s
    items = []
    for n, e in corners:
        item = missions.at(home, n, e, 10.0)
        items.append(MissionItem(latitude_deg=item.x / 1e7, longitude_deg=item.y / 1e7, relative_altitude_m=10.0,
                                 speed_m_s=5.0, is_fly_through=True))
    return MissionPlan(items)


async def test_mavsdk_mission_upload_download_fly(mavsdk_port: int) -> None:
    """The square uploaded with the mission plugin, read back raw, flown after a takeoff: finished."""
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        system = await _ready(sdk, mavsdk_port)
        action, tel, mission = ActionAsync(system), TelemetryAsync(system), MissionAsync(system)
        plan = _plan(Home())
        await mission.upload_mission(plan)
        # Read back raw: the mission plugin cannot download from ArduCopter (item 0, home, is in
        # frame GLOBAL, "Waypoint frame 0 not supported"; real ArduCopter answers the same).
        raw = (await MissionRawAsync(system).download_mission())
        waypoints = [i for i in raw if i.command == M.MAV_CMD_NAV_WAYPOINT and i.frame != M.MAV_FRAME_GLOBAL]
        assert len(waypoints) == 4
        for sent, got in zip(plan.mission_items[1:], waypoints, strict=True):
            assert (got.x, got.y) == (round(sent.latitude_deg * 1e7), round(sent.longitude_deg * 1e7))
            assert got.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT and got.z == pytest.approx(10.0)
        assert all(i.param2 == pytest.approx(5.0) for i in raw if i.command == M.MAV_CMD_DO_CHANGE_SPEED)
        await _take_off(action, tel, 10.0, 30.0)
        await mission.start_mission()

        async def finished() -> bool:
            return bool(await mission.is_mission_finished())

        await eventually_async(finished, 60.0, "mission finished")
        progress = await mission.mission_progress()
        assert progress.current == progress.total == 5
        pos = await tel.position_velocity_ned()
        assert math.hypot(pos.position.north_m, pos.position.east_m) < 1.5
