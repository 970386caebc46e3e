"""A spawned fleet left behind lands by itself: ``gcs --spawn``'s vehicles get a GCS failsafe
(ArduPilot FS_GCS_ENABLE 5, PX4 NAV_DLL_ACT 3) unless ``[fleet.params]`` sets one, and the
station's exit lines say how many are still running, which, and what they will do.

The e2e test kills a gcs (SIGKILL: a failed run that never got to land them) with its fleet in
the air, from a config without FS_GCS_ENABLE, and listens where the vehicles send: every one of
them lands and disarms by itself."""

from __future__ import annotations

import signal
import socket
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.config import load_config
from gcs.shell.quitting import left_flying_lines
from gcs.shell.spawn import GCS_FAILSAFE, spawn_params, vehicle_command
from tests.support.procs import Child, alive, stop
from tests.support.short_flights import FAST_LANDING
from tests.support.wait import eventually


def _with_params(autopilot: str, params: dict[str, float]):
    cfg = load_config(None)
    return replace(cfg, fleet=replace(cfg.fleet, autopilot=autopilot, params=params))


@pytest.mark.parametrize(("autopilot", "name", "value"), [("ardupilot", "FS_GCS_ENABLE", 5), ("px4", "NAV_DLL_ACT", 3)])
def test_spawned_vehicles_get_a_gcs_failsafe_unless_the_config_sets_one(autopilot: str, name: str,
                                                                        value: float) -> None:
    assert GCS_FAILSAFE[autopilot] == (name, value)
    cfg = _with_params(autopilot, {"WPNAV_SPEED": 500.0} if autopilot == "ardupilot" else {})
    assert spawn_params(cfg, cfg.fleet.vehicles[0])[name] == value
    argv = vehicle_command(cfg, 1, "127.0.0.1", 14550, 14560, 1.0)
    assert f"--param={name}={value!r}" in argv
    off = _with_params(autopilot, {name: 0.0})  # the config says: none
    assert spawn_params(off, off.fleet.vehicles[0])[name] == 0.0
    assert f"--param={name}=0.0" in vehicle_command(off, 1, "127.0.0.1", 14550, 14560, 1.0)
    assert sum(a.startswith(f"--param={name}=") for a in vehicle_command(off, 1, "127.0.0.1", 14550, 14560, 1.0)) == 1


def test_the_exit_lines_count_the_vehicles_left_and_say_what_they_do() -> None:
    few = {2: (1002, 5002), 1: (1001, 5001)}
    where, then = left_flying_lines(few, ("127.0.0.1", 14550), config_source="c.toml", speedup=1.0,
                                    autopilot="ardupilot", told_to_land=False, params={"FS_GCS_ENABLE": 5})
    assert where.startswith("[gcs] 2 spawned vehicles still running")
    assert "vehicle 1 (vehicle_sim pid 1001, UDP 127.0.0.1:5001), vehicle 2 (vehicle_sim pid 1002" in where
    assert "land by themselves FS_GCS_TIMEOUT (5 s) after this gcs went silent" in then and "kill 1002 1001" in then
    many = {s: (1000 + s, 5000 + s) for s in [*range(1, 41), 45, *range(50, 61)]}
    where, then = left_flying_lines(many, None, config_source="c.toml", speedup=1.0, autopilot="ardupilot",
                                    told_to_land=False, params={"FS_GCS_ENABLE": 0})
    assert where.endswith("52 spawned vehicles still running, left in the air (never killed while flying): "
                          "sysids 1-40, 45, 50-60")
    assert "no GCS failsafe: FS_GCS_ENABLE 0" in then
    _, then = left_flying_lines(few, None, config_source="c.toml", speedup=1.0, autopilot="px4",
                                told_to_land=False, params={"NAV_DLL_ACT": 3})
    assert "NAV_DLL_ACT 3 (3: Land) COM_DL_LOSS_T (10 s)" in then


def _down(seen: dict[int, dict[str, int]], n: int) -> bool:
    return len(seen) == n and all(v.get("armed") == 0 and v.get("landed") == mavlink2.MAV_LANDED_STATE_ON_GROUND
                                  for v in seen.values())


@pytest.mark.e2e
def test_a_fleet_left_behind_by_a_killed_gcs_lands_by_itself(tmp_path: Path) -> None:
    text = (Path(__file__).parents[2] / "gcs" / "default.toml").read_text()
    assert "FS_GCS_ENABLE = 5" in text
    config = tmp_path / "no_failsafe.toml"
    # the config sets no GCS failsafe; its vehicles land at 1.5 m/s (tests.support.short_flights)
    config.write_text(text.replace("FS_GCS_ENABLE = 5", "").replace(*FAST_LANDING[0]))
    gcs = Child([sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--speedup", "5", "--config", str(config),
                 "--log-dir", str(tmp_path / "logs"), "--listen", "udpin:127.0.0.1:0"], merge=True)
    pids: list[int] = []
    sock = None
    try:
        port = int(gcs.wait_line(r"listening on 127\.0\.0\.1:(\d+)", 60).group(1))
        gcs.wait_line("all vehicles up", 90)
        pids = [int(p) for p in Path(f"/proc/{gcs.pid}/task/{gcs.pid}/children").read_text().split()]
        assert len(pids) == 3, pids
        gcs.send_signal(signal.SIGKILL)  # a run that fails hard: nothing lands them
        gcs.finish(10)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", port))  # where they still send their telemetry; we send nothing
        sock.settimeout(0.2)
        mav = mavlink2.MAVLink(None)
        seen: dict[int, dict[str, int]] = {}

        def landed() -> bool:
            try:
                data = sock.recv(4096)
            except TimeoutError:
                return False
            for m in mav.parse_buffer(data) or []:
                v = seen.setdefault(m.get_srcSystem(), {})
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    v["armed"] = int(bool(m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED))
                elif m.get_type() == "EXTENDED_SYS_STATE":
                    v["landed"] = m.landed_state
            return _down(seen, 3)

        eventually(landed, 60, "every vehicle landed and disarmed by itself", poll_s=0.0, detail=lambda: seen)
        assert all(alive(p) for p in pids)  # they landed; nobody killed them
    finally:
        if sock is not None:
            sock.close()
        stop(gcs, pids)
