"""End to end: `gcs --headless --spawn` against vehicles that start up as ArduCopter does.

The vehicles take ArduCopter 4.7 SITL's 41.6 s (sim) from boot to the EKF position estimate
(``SIM_EKF_WARMUP_S`` via the config's ``[fleet.params]``); at --speedup 10 the gcs waits about
4 s of wall time, saying what it waits for (``no EKF position estimate yet``), then flies the
formation and exits 0.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

CONFIG = Path(__file__).resolve().parent / "configs" / "cold_start.toml"
SPEEDUP = 10.0


@pytest.mark.e2e
def test_gcs_waits_for_the_position_estimate_then_flies(tmp_path: Path) -> None:
    log_dir = tmp_path / "logs"
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--config", str(CONFIG),
         "--speedup", str(SPEEDUP), "--log-dir", str(log_dir), "--listen", "udpin:127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60,
    )
    wall_s = time.monotonic() - t0
    out = proc.stdout
    assert proc.returncode == 0, out
    waiting = [line for line in out.splitlines() if "waiting:" in line]
    assert any("no EKF position estimate yet" in line for line in waiting), out
    assert wall_s >= 41.6 * 0.5 / SPEEDUP, (wall_s, out)   # it did wait for the warm-up
    metrics = json.loads((log_dir / "metrics.json").read_text())
    assert set(metrics) == {"2", "3"}, metrics
    for sysid, m in metrics.items():
        assert m["convergence_s"] is not None, (sysid, m)
