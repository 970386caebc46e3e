"""Quitting with the fleet airborne: never kill a spawned vehicle in the air.

(a) the station + an app in one loop, as plain ``gcs`` runs them (the app stands in for the TUI:
    it commands over the bus and ends with ``App.exit("land")`` / ``App.exit("leave")``, read as
    ``app.return_value``), real vehicle_sim processes;
(b) ``gcs --headless --spawn`` as a process: SIGTERM lands and waits; a second SIGINT exits at
    once and leaves the airborne vehicles running, with their pids and ports printed.

Ports are picked per test; every wait has a deadline; vehicles left running are stopped in ``finally``.
"""

from __future__ import annotations

import asyncio
import json
import re
import signal
import sys
from pathlib import Path

import pytest

from formation.mission.text import result_text
from gcs.bus.node import BusClient, BusConfig
from gcs.bus.schema import CommandRequest
from gcs.config import load_config
from gcs.shell.station import QUIT_LAND, QUIT_LEAVE, GroundStation, RunOptions
from gcs.shell.with_app import run_station_with_app
from tests.support.procs import Child, alive, free_port, stop
from tests.support.short_flights import FAST_LANDING, default_with
from tests.support.wait import eventually_async

SPEEDUP = 5.0
pytestmark = pytest.mark.e2e


class FakeApp:
    """What run_station_with_app needs of the TUI: ``exit(result)`` and ``return_value``."""

    def __init__(self, client: BusClient) -> None:
        self.client = client
        self.return_value: str | None = None

    def exit(self, result: str | None = None) -> None:
        self.return_value = result


async def _wait(client: BusClient, pred, timeout_s: float, what: str) -> None:
    await eventually_async(lambda: pred(client.snapshot()), timeout_s, what, poll_s=0.05,
                           detail=lambda: client.snapshot().vehicles)


def _airborne(snap) -> bool:
    return len(snap.vehicles) == 3 and all(v.armed and v.alt_m > 2.5 for v in snap.vehicles.values())


async def _fly_then_quit(tmp_path: Path, how: str) -> tuple[GroundStation, object, list[str]]:
    opts = RunOptions(speedup=SPEEDUP, log_dir=tmp_path, listen="udpin:127.0.0.1:0", spawn=True,
                      bus=BusConfig(fleet="quit", listen=(f"tcp/127.0.0.1:{free_port()}",)), operator=True)
    lines: list[str] = []
    after: list[str] = []
    config = default_with(tmp_path / "config", FAST_LANDING)  # the default fleet, landing at 1.5 m/s
    station = GroundStation(load_config(config), opts, printer=lines.append)

    async def script(app: FakeApp) -> None:
        await _wait(app.client, lambda s: s.formation is not None and s.formation.phase == "ready", 20, "ready")
        reply = await app.client.send(CommandRequest(verb="takeoff", alt_m=3.0), timeout_s=20)
        assert reply.ok, reply
        await _wait(app.client, _airborne, 20, "all airborne")
        app.exit(how)

    result = await asyncio.wait_for(run_station_with_app(station, FakeApp, script, printer_after_app=after.append),
                                    90)
    return station, result, lines + after


@pytest.mark.asyncio
async def test_quit_and_leave_them_flying_keeps_the_vehicles_running_and_says_how_to_reach_them(tmp_path):
    station, result, lines = await _fly_then_quit(tmp_path, QUIT_LEAVE)
    left = station.left_flying
    try:
        assert result.ok and "left in the air" in result_text(result), result
        assert sorted(left) == [1, 2, 3], lines
        assert all(alive(pid) for pid, _ in left.values()), left
        text = "\n".join(lines)
        for sysid, (pid, port) in left.items():
            assert f"vehicle {sysid} (vehicle_sim pid {pid}, UDP 127.0.0.1:{port})" in text, text
        assert f"kill {' '.join(str(pid) for pid, _ in left.values())}" in text
        assert "--listen udpin:127.0.0.1:" in text and "mavproxy.py --master=udpin:127.0.0.1:" in text
        assert "landing the fleet" not in text  # nothing was commanded
        assert "stopped at sim time" not in (tmp_path / "vehicles.log").read_text()
    finally:
        stop([pid for pid, _ in left.values()])


@pytest.mark.asyncio
async def test_land_and_quit_waits_until_the_fleet_is_down(tmp_path):
    station, result, lines = await _fly_then_quit(tmp_path, QUIT_LAND)
    assert result.ok and "the fleet landed first" in result_text(result), (result, lines[-8:])
    assert station.left_flying == {}
    assert all(not station.fleet[s].heard or station.mission.obs[s].is_down for s in (1, 2, 3))
    assert station.spawned is not None and not station.spawned.alive()
    assert (tmp_path / "vehicles.log").read_text().count("stopped at sim time") == 3
    assert any("landing the fleet, exiting when it is down" in line for line in lines), lines
    # An operator's run replays too: its requests (the take-off) and the quit are in the journal.
    from gcs.shell.rebuild import replay

    core, _, _ = replay(tmp_path)
    original = json.loads((tmp_path / "run.json").read_text())
    assert core.mission.phase.value == original["final_phase"], (core.mission.phase, original["final_phase"])
    kinds = [e.notice.kind.value for e in core.events]
    assert kinds == [e["kind"] for e in original["events"]], (kinds, [e["kind"] for e in original["events"]])


def headless(tmp_path: Path, *extra: str) -> Child:
    return Child([sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--speedup", str(SPEEDUP), "--log-dir",
                  str(tmp_path), "--listen", "udpin:127.0.0.1:0", *extra], merge=True)


def test_headless_second_ctrl_c_leaves_the_airborne_vehicles_running(tmp_path):
    gcs = headless(tmp_path)
    pids: list[int] = []
    try:
        gcs.wait_line("all vehicles up")
        gcs.send_signal(signal.SIGINT)
        gcs.wait_line("phase land")
        gcs.send_signal(signal.SIGINT)
        assert gcs.finish(30) == 130, gcs.out_lines
        text = gcs.out
        pids = [int(p) for p in re.findall(r"vehicle_sim pid (\d+)", text)]
        assert len(pids) == 3, text
        assert all(alive(pid) for pid in pids), text  # still flying (landing by themselves)
        assert "were told to land and land by themselves" in text, text
        assert "gcs: interrupted: interrupted before the landing finished (3 vehicles left in the air)" in text
    finally:
        stop(gcs, pids)


def test_headless_sigterm_lands_first_and_then_stops_the_vehicles(tmp_path):
    config = default_with(tmp_path / "config", FAST_LANDING)  # the default fleet, landing at 1.5 m/s
    with headless(tmp_path, "--duration", "60", "--config", str(config)) as gcs:
        gcs.wait_line("all vehicles up")
        gcs.send_signal(signal.SIGTERM)
        assert gcs.finish(60) == 130, gcs.out_lines
    text = gcs.out
    assert "SIGTERM: landing the fleet; exiting when it is down" in text, text
    assert "left running" not in text, text
    assert (tmp_path / "vehicles.log").read_text().count("stopped at sim time") == 3
