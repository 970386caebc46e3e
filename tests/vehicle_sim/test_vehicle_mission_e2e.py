"""A mission over UDP by pymavlink's mission protocol: the square (40 m legs, 5 m/s) uploaded to a
vehicle_sim process, which flies it in AUTO (MAVSDK's mission plugin: test_vehicle_mavsdk.py)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support import missions
from tests.support.procs import Child
from tests.support.vsim_wire import Client, has_position_estimate
from vehicle_sim.modes import Mode
from vehicle_sim.telemetry import Home

M = mavlink2
pytestmark = pytest.mark.e2e


def _upload(client: Client, items: list[missions.Item]) -> int:
    """The upload side of the mission protocol, answering each MISSION_REQUEST as it comes."""
    client.latest.pop("MISSION_ACK", None)
    client.send(M.MAVLink_mission_count_message(1, 1, len(items), M.MAV_MISSION_TYPE_MISSION))
    answered: set[int] = set()

    def answer() -> None:
        req = client.latest.get("MISSION_REQUEST")   # what ArduCopter asks with (not _INT)
        if req is not None and req.seq not in answered:
            answered.add(req.seq)
            client.send(missions.message(items[req.seq], req.seq))

    client.wait("MISSION_ACK", lambda: "MISSION_ACK" in client.latest, timeout=10.0, every=answer)
    return int(client.latest["MISSION_ACK"].type)


def test_pymavlink_upload_then_mission_start(client: Client, vehicle_proc: Child) -> None:
    client.send(client.mav.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_ALL, 10, 1))
    client.wait("position estimate", lambda: has_position_estimate(client.latest), timeout=30.0)
    assert client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.GUIDED) == 0
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0) == 0
    client.wait("at 10 m", lambda: client.rel_alt_m() > 9.8, timeout=30.0)
    assert _upload(client, missions.square(Home(), takeoff=False)) == M.MAV_MISSION_ACCEPTED
    assert client.command(M.MAV_CMD_MISSION_START) == 0
    reached: list[int] = []
    speeds: list[float] = []

    def note() -> None:
        r = client.latest.pop("MISSION_ITEM_REACHED", None)
        if r is not None and r.seq not in reached:
            reached.append(r.seq)
        g = client.latest.get("GLOBAL_POSITION_INT")
        if g is not None:
            speeds.append(math.hypot(g.vx, g.vy) / 100.0)

    client.wait("last waypoint reached", lambda: 5 in reached, timeout=60.0, every=note)
    assert reached == [1, 2, 3, 4, 5]    # DO_CHANGE_SPEED (1) is reported reached too, as ArduCopter does
    assert max(speeds) == pytest.approx(5.0, abs=0.3)
    client.wait("mission complete", lambda: client.latest["MISSION_CURRENT"].mission_state
                == M.MISSION_STATE_COMPLETE, timeout=5.0)
    assert client.latest["HEARTBEAT"].custom_mode == Mode.AUTO
