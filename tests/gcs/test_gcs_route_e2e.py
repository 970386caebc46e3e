"""End to end: a route from a planner's file flown by `gcs --headless --spawn --speedup 5`
(real vehicle_sim processes over UDP): configs/route_square.toml with its QGroundControl .plan
(a speed change and a loiter on the way); the formation flies the route and lands, exit 0. The
QGC WPL 110 .waypoints is the same route code from another reader: it is flown offline
(tests/formation/test_formation_route_files.py, which also checks the gcs reads both files as the
offline simulator does), and read by the gcs here in the refusal: a route the fleet cannot fly is
refused before anything is spawned: exit 2, the waypoint named."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from formation.scenario import load_scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
CONFIG = CONFIGS / "route_square.toml"
WPL = CONFIGS / "missions" / "square.waypoints"


def _gcs(config: Path, log_dir: Path, timeout_s: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--config", str(config), "--speedup", "5",
         "--log-dir", str(log_dir), "--listen", "udpin:127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout_s,
    )


def _tlog_leader_track(path: Path) -> list[tuple[float, float, float]]:
    """The leader's GLOBAL_POSITION_INT (lat deg, lon deg, m above home) as the tlog has it."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while (msg := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        if msg.get_srcSystem() == 1:
            out.append((msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1000.0))
    return out


@pytest.mark.e2e
@pytest.mark.slow
def test_a_planner_file_flies_as_a_route_over_udp(tmp_path: Path) -> None:
    mission = "square.plan"
    config = tmp_path / "route.toml"
    # spawn_nice 0: on a machine loaded by other work, followers started at the lowest priority can
    # take longer than the connect timeout to start at all (seen: "vehicles [2, 3] not heard").
    # LAND_SPEED 150: after the route, the last 10 m down at 1.5 m/s instead of 0.5.
    config.write_text(CONFIG.read_text().replace('"missions/square.plan"', f'"{CONFIGS / "missions" / mission}"')
                      .replace("takeoff_alt_m = 6.0", "takeoff_alt_m = 6.0\nspawn_nice = 0")
                      .replace("[fleet.params]\n", "[fleet.params]\nLAND_SPEED = 150\n"))
    route = load_scenario(config).trajectory.route
    log_dir = tmp_path / "logs"
    proc = _gcs(config, log_dir, timeout_s=240)
    out = proc.stdout
    assert proc.returncode == 0, out
    assert "OK: formation flown, 3 vehicles landed" in out, out
    metrics = json.loads((log_dir / "metrics.json").read_text())
    assert set(metrics) == {"2", "3"}, metrics
    for sysid, m in metrics.items():
        assert m["rms_m"] is not None and m["rms_m"] <= 0.3, (sysid, m)
    run = json.loads((log_dir / "run.json").read_text())
    assert run["ok"] and run["final_phase"] == "done", run
    # The leader went round the square: near every waypoint of the route (within the corners' cut).
    from formation.geodesy import LocalTangentPlane

    plane = LocalTangentPlane(-35.363262, 149.165237, 584.0)
    track = [plane.to_ned(lat, lon, 584.0 + alt) for lat, lon, alt in _tlog_leader_track(log_dir / "flight.tlog")]
    for p in route.points:
        closest = min(((n - p.ned_m[0]) ** 2 + (e - p.ned_m[1]) ** 2) ** 0.5 for n, e, _ in track)
        assert closest < 6.0, (p.label, closest)


@pytest.mark.e2e
def test_a_route_the_fleet_cannot_fly_is_refused_before_anything_is_spawned(tmp_path: Path) -> None:
    config = tmp_path / "tight.toml"
    config.write_text(CONFIG.read_text().replace('"missions/square.plan"', f'"{WPL}"')
                      .replace("corner_radius_m = 10.0", "corner_radius_m = 8.0"))
    log_dir = tmp_path / "logs"
    proc = _gcs(config, log_dir, timeout_s=60)
    assert proc.returncode == 2, proc.stdout
    expected = f"gcs: error: {config}: trajectory: {WPL} item 2 (line 4) (NAV_WAYPOINT): the corner"
    assert proc.stdout.startswith(expected), proc.stdout
    assert "acceleration limit 2.5 m/s²" in proc.stdout and "Traceback" not in proc.stdout
    assert not log_dir.exists()
