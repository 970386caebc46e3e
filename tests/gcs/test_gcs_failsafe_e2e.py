"""A ground station killed mid-formation leaves no fleet hovering with nobody in charge: the
shipped configs set the vehicles' own GCS failsafe (FS_GCS_ENABLE = 5), so each lands by itself."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.shell.spawn import free_udp_port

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
    port = free_udp_port()
    gcs = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--speedup", str(SPEEDUP), "--duration", "60",
         "--log-dir", str(tmp_path), "--listen", f"udpin:127.0.0.1:{port}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(line.rstrip() for line in gcs.stdout or ()), daemon=True)
    reader.start()
    pids: list[int] = []
    sock = None
    try:
        deadline = time.monotonic() + 60
        while not any("phase fly" in line for line in lines):
            assert gcs.poll() is None and time.monotonic() < deadline, lines
            time.sleep(0.05)
        pids = _vehicle_pids(port)
        assert len(pids) == 3, pids
        gcs.kill()  # no landing, no goodbye
        gcs.wait(timeout=10)
        # Listen where the gcs was: the vehicles keep sending their telemetry there.
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", port))
        sock.settimeout(0.5)
        parser = mavlink2.MAVLink(None)
        landed_mode: set[int] = set()
        disarmed: set[int] = set()
        deadline = time.monotonic() + 40
        while len(disarmed) < 3 and time.monotonic() < deadline:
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
        assert landed_mode == {1, 2, 3} and disarmed == {1, 2, 3}, (landed_mode, disarmed)
    finally:
        if gcs.poll() is None:
            gcs.kill()
        if sock is not None:
            sock.close()
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGTERM)
        for pid in pids:
            with contextlib.suppress(ChildProcessError, ProcessLookupError):
                os.waitpid(pid, 0)
