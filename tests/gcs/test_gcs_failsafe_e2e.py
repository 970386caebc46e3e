"""A ground station killed mid-formation leaves no fleet hovering with nobody in charge: the
shipped configs set the vehicles' own GCS failsafe (FS_GCS_ENABLE = 5), so each lands by itself."""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.procs import GCS_LISTENING, start, stop
from tests.support.short_flights import FAST_LANDING, default_with
from tests.support.wait import eventually

pytestmark = pytest.mark.e2e
SPEEDUP = 5.0


def _vehicle_pids(port: int) -> list[int]:
    """The vehicle_sim processes that send to ``port`` (spawned in their own sessions)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            argv = (d / "cmdline").read_bytes().split(b"\0")
            if any(b"vehicle_sim" in a for a in argv) and f"127.0.0.1:{port}".encode() in b" ".join(argv):
                out.append(int(d.name))
    return out


def test_sigkill_of_the_gcs_mid_formation_lands_every_vehicle_by_its_own_failsafe(tmp_path):
    config = default_with(tmp_path / "config", FAST_LANDING)  # the default fleet, landing at 1.5 m/s
    gcs = start([sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--config", str(config), "--speedup",
                 str(SPEEDUP), "--duration", "60", "--log-dir", str(tmp_path), "--listen", "udpin:127.0.0.1:0"],
                ready=GCS_LISTENING, merge=True)
    port = gcs.port
    lines = gcs.out_lines
    pids: list[int] = []
    sock = None
    try:
        def flying_for(n: int) -> bool:  # n status lines (5 s of sim time apart) since the formation flies
            assert gcs.poll() is None, lines
            return any("phase fly" in line for line in lines) and sum(
                " fly " in line for line in lines[next(i for i, t in enumerate(lines) if "phase fly" in t):]) >= n

        # long enough for settled metrics in the rebuilt reports
        eventually(lambda: flying_for(3), 60, "three status lines of formation flight", detail=lambda: lines[-5:])
        pids = _vehicle_pids(port)
        assert len(pids) == 3, pids
        gcs.proc.kill()  # no landing, no goodbye
        gcs.finish(10)
        # Listen where the gcs was: the vehicles keep sending their telemetry there.
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", port))
        sock.settimeout(0.5)
        parser = mavlink2.MAVLink(None)
        landed_mode: set[int] = set()
        disarmed: set[int] = set()

        def receive() -> None:
            with contextlib.suppress(TimeoutError):
                data, _ = sock.recvfrom(65536)
                for msg in parser.parse_buffer(data) or []:
                    if msg.get_type() != "HEARTBEAT":
                        continue
                    s = msg.get_srcSystem()
                    if msg.custom_mode == mavlink2.COPTER_MODE_LAND:
                        landed_mode.add(s)
                    if s in landed_mode and not msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED:
                        disarmed.add(s)
        eventually(lambda: len(disarmed) == 3, 40, "every vehicle in LAND, then disarmed", between=receive,
                   detail=lambda: f"in LAND {landed_mode}, disarmed after {disarmed}")
        assert landed_mode == {1, 2, 3} and disarmed == {1, 2, 3}, (landed_mode, disarmed)
        # The killed gcs wrote no reports; its tlog and journal rebuild them.
        assert not (tmp_path / "metrics.json").exists()
        r = subprocess.run([sys.executable, "-m", "gcs.cli", "rebuild", str(tmp_path)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and "not finished (phase fly)" in r.stdout, r.stdout + r.stderr
        metrics = json.loads((tmp_path / "metrics.json").read_text())
        assert set(metrics) == {"2", "3"} and all(m["rms_m"] is not None for m in metrics.values()), metrics
        run = json.loads((tmp_path / "run.json").read_text())
        assert run["final_phase"] == "fly" and run["extras"]["rebuilt_from"] == "flight.tlog" and not run["ok"], run
        rows = (tmp_path / "trajectory.csv").read_text().splitlines()
        assert rows[0] == "t_s,sysid,n_m,e_m,d_m,yaw_rad" and len(rows) > 3 * 20, rows[:3]
    finally:
        if gcs.poll() is None:
            gcs.proc.kill()
        if sock is not None:
            sock.close()
        stop(pids, grace_s=10)
