"""``--speedup`` below 1 flies a whole spawned fleet: the V of five at half real time takes off,
forms up, flies and lands (every timeout in sim seconds scales with it: the station's
supervision, the stream rates, the mission's timeouts, the vehicles' own), and the station's
real-time watch measures every vehicle (at 0.5, or slower where the machine starves it: said)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.config import load_config
from gcs.shell.spawn import vehicle_command
from tests.support.procs import GCS_LISTENING, Child, start, stop
from tests.support.short_flights import FAST_LANDING, V5, V5_IN_ITS_SLOTS, edited

pytestmark = pytest.mark.e2e

# The V of five, flown short: every sim second is two wall seconds here. Each follower takes off
# at its slot, the formation flies 9 s, settled after 4 (the leader's start from the hover is
# converged after ~3.1 s; the RMS is over the last 5 s, 100 samples), and the fleet lands at 1.5 m/s.
# The vehicles' start-up to the EKF's position estimate takes 0.5 sim s (SIM_EKF_WARMUP_S, default 2:
# 3 s wall here; the start-up's stages are tests/gcs/test_gcs_cold_start_e2e.py's).
SHORT_V5 = (*V5_IN_ITS_SLOTS, *FAST_LANDING, ("settle_s = 15.0", "settle_s = 4.0"),
            ("[fleet.params]\n", "[fleet.params]\nSIM_EKF_WARMUP_S = 0.5\n"))
SHORT_V5_DURATION_S = "9"


@pytest.mark.slow
def test_a_spawned_fleet_at_half_real_time_completes(tmp_path: Path) -> None:
    log_dir = tmp_path / "logs"
    config = edited(V5, tmp_path, SHORT_V5)
    gcs = Child([sys.executable, "-m", "gcs.cli", "--headless", "--config", str(config), "--spawn",
                 "--speedup", "0.5", "--duration", SHORT_V5_DURATION_S, "--log-dir", str(log_dir),
                 "--listen", "udpin:127.0.0.1:0"], merge=True)
    try:
        assert gcs.finish(300) == 0, gcs.out
    finally:
        stop(gcs)
    run = json.loads((log_dir / "run.json").read_text())
    assert run["ok"] and run["final_phase"] == "done", gcs.out
    rtf = run["extras"]["real_time_factor"]
    assert rtf["speedup"] == 0.5
    # Every vehicle measured, at most as fast as asked (a starved one may be slower: then it is said).
    assert set(rtf["latest"]) == {"1", "2", "3", "4", "5"}, rtf
    assert all(0.0 < r <= 0.51 for r in rtf["latest"].values()), rtf
    assert (rtf["behind_said"] > 0) == ("behind real time" in gcs.out), gcs.out
    metrics = json.loads((log_dir / "metrics.json").read_text())
    assert set(metrics) == {"2", "3", "4", "5"}
    assert all(m["rms_m"] is not None and m["rms_m"] <= 0.1 for m in metrics.values()), metrics
    assert (log_dir / "vehicles.log").read_text().count("stopped at sim time") == 5


def test_a_vehicle_slower_than_asked_is_said_by_its_telemetry_clock(tmp_path: Path) -> None:
    """Vehicles the station did not spawn, one of them running at 0.9 of the speedup asked: the
    station says which, at what real-time factor, and no remedy about spawning (not its own)."""
    cfg = load_config(None)
    procs: list[Child] = []
    try:
        gcs = start([sys.executable, "-m", "gcs.cli", "--headless", "--speedup", "4", "--log-dir", str(tmp_path),
                     "--listen", "udpin:127.0.0.1:0"], ready=GCS_LISTENING, merge=True)
        procs.append(gcs)
        assert gcs.port is not None
        for v in cfg.fleet.vehicles:
            speedup = 3.6 if v.sysid == 3 else 4.0  # vehicle 3 runs at 0.9 of what the station asked
            procs.append(Child(vehicle_command(cfg, v.sysid, "127.0.0.1", gcs.port, 0, speedup),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        m = gcs.wait_line(r"vehicle (\d+) behind real time: ([\d.]+)x .*asked 4x", 120)
        line = m.string
        # 3.6x, less what a loaded machine takes from it too
        assert m.group(1) == "3" and 3.3 <= float(m.group(2)) <= 3.65, line
        assert "(by their telemetry clocks)" in line and "spawn_nice" not in line and "--speedup" not in line, line
    finally:
        stop(procs)
