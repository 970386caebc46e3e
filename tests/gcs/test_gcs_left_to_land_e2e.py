"""A vehicle that is already landing keeps landing: the gcs is SIGKILLed mid-formation, the
vehicles' own GCS failsafe puts them into LAND, and a new gcs started while they descend takes them
over without stopping them (measured before: ``taken over as they are (hold)``, BRAKE, held 60 s):
they keep descending, land and disarm, and the new gcs exits 0 saying so."""

from __future__ import annotations

import contextlib
import socket
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.config import default_config_text
from tests.gcs.test_gcs_spawned_failover_e2e import spawned_pid
from tests.support.procs import GCS_LISTENING, start, stop
from tests.support.wait import eventually

pytestmark = pytest.mark.e2e
SPEEDUP = 3.0  # the descent before 3 m (27 sim s) is still 9 s wall for the second gcs to start in
ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED


def _config(tmp_path: Path) -> Path:
    """The embedded default flown at 12 m, landing slowly (0.5 m/s, 0.3 m/s below 10 m: ~37 s of sim
    time from 12 m, 27 s of it before 3 m, the lowest first altitude the second gcs may see) so that
    the second gcs surely starts while they descend."""
    text = default_config_text()
    for old, new in (("takeoff_alt_m = 5.0", "takeoff_alt_m = 12.0"),
                     ("start_ned_m = [0.0, 0.0, -5.0]", "start_ned_m = [0.0, 0.0, -12.0]"),
                     ("duration_s = 40.0",
                      "duration_s = 300.0\nconnect_timeout_s = 300.0\npreflight_timeout_s = 300.0"),
                     ("form_up_tolerance_m = 0.3", "form_up_tolerance_m = 0.3\nform_up_timeout_s = 120.0"),
                     ("FS_GCS_ENABLE = 5\n", "FS_GCS_ENABLE = 5\nWPNAV_SPEED_DN = 50\nLAND_SPEED = 30\n")):
        assert old in text, old
        text = text.replace(old, new)
    p = tmp_path / "high.toml"
    p.write_text(text)
    return p


def _gcs(config: Path, log_dir: Path, listen: str, *spawn: str):
    return start([sys.executable, "-m", "gcs.cli", "--headless", *spawn, "--config", str(config), "--speedup",
                  str(SPEEDUP), "--log-dir", str(log_dir), "--listen", listen], ready=GCS_LISTENING, merge=True)


def test_a_new_gcs_lets_a_fleet_in_its_failsafe_landing_land(tmp_path: Path) -> None:
    config = _config(tmp_path)
    first = _gcs(config, tmp_path / "first", "udpin:127.0.0.1:0", "--spawn")
    port = first.port
    pids: list[int] = []
    second = None
    try:
        eventually(lambda: any("phase fly" in line for line in first.out_lines) or first.poll() is not None, 120,
                   "the formation flying", detail=lambda: first.out_lines[-5:])
        assert first.poll() is None, first.out_lines
        pids = [p for s in (1, 2, 3) if (p := spawned_pid(port, s)) is not None]
        assert len(pids) == 3, pids
        first.proc.kill()  # no landing, no goodbye
        first.finish(10)
        # Where the gcs was: wait until every vehicle's failsafe has put it into LAND.
        landing: set[int] = set()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", port))
            sock.settimeout(0.5)
            parser = mavlink2.MAVLink(None)

            def receive() -> None:
                with contextlib.suppress(TimeoutError):
                    data, _ = sock.recvfrom(65536)
                    for msg in parser.parse_buffer(data) or []:
                        if msg.get_type() == "HEARTBEAT" and msg.custom_mode == mavlink2.COPTER_MODE_LAND and (
                                msg.base_mode & ARMED):
                            landing.add(msg.get_srcSystem())
            eventually(lambda: len(landing) == 3, 30, "every vehicle in LAND (its GCS failsafe)", between=receive,
                       detail=lambda: landing)
        second = _gcs(config, tmp_path / "second", f"udpin:127.0.0.1:{port}")
        rc = second.finish(240)
        out = "\n".join(second.out_lines)
        assert rc == 0, out
        assert "1 in LAND, 2 in LAND, 3 in LAND: left to land by themselves, watched until down" in out, out
        assert "taken over as they are" not in out and "hold" not in out.split("left to land")[1], out
        assert second.out_lines[-1] == ("[gcs] OK: 3 vehicles landed (3 found landing by themselves, watched until "
                                        "down)"), second.out_lines[-3:]
        # What the second gcs saw: every vehicle in LAND all along, descending, then disarmed; nothing sent.
        (tlog,) = (tmp_path / "second").rglob("flight.tlog")
        log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
        modes: dict[int, set[int]] = {1: set(), 2: set(), 3: set()}
        alts: dict[int, list[float]] = {1: [], 2: [], 3: []}
        disarmed: set[int] = set()
        commands = []
        while (msg := log.recv_match()) is not None:
            s, kind = msg.get_srcSystem(), msg.get_type()
            if kind in ("COMMAND_LONG", "COMMAND_INT", "SET_POSITION_TARGET_LOCAL_NED", "SET_MODE"):
                commands.append(msg)
            elif s in modes and kind == "HEARTBEAT":
                if msg.base_mode & ARMED:
                    modes[s].add(msg.custom_mode)
                else:
                    disarmed.add(s)
            elif s in alts and kind == "GLOBAL_POSITION_INT":
                alts[s].append(msg.relative_alt / 1000.0)
        assert all(m == {mavlink2.COPTER_MODE_LAND} for m in modes.values()), modes
        assert disarmed == {1, 2, 3}
        for s, a in alts.items():
            assert a[0] > 3.0 and a[-1] < 0.3 and max(a) <= a[0] + 0.2, (s, a[:3], a[-3:])  # down, never up
        # Only stream requests: no mode, arm, take-off or setpoint for a vehicle landing by itself.
        assert all(c.get_type() == "COMMAND_LONG" and c.command in (mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                                     mavlink2.MAV_CMD_REQUEST_MESSAGE)
                   for c in commands), {(c.get_type(), getattr(c, "command", None)) for c in commands}
    finally:
        stop(first, grace_s=10)
        if second is not None:
            stop(second, grace_s=10)
        stop(pids, grace_s=10)
