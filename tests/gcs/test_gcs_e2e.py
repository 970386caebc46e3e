"""End to end: vehicle_sim processes + the gcs process over real UDP on 127.0.0.1.

The paper scenario at --speedup 5 for 25 s of formation flight (sim time): convergence
≤ 5 s after formation start, RMS ≤ 0.1 m after settling, and a tlog that pymavlink reads,
with every vehicle's telemetry and our setpoints. The test starts and stops everything.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from gcs.config import load_config
from gcs.shell.runfiles import NO_PLOTS_ENV
from gcs.shell.spawn import vehicle_command
from tests.support.procs import GCS_LISTENING, Child, start, stop
from tests.support.short_flights import FAST_LANDING, V5, edited

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SPEEDUP = 5.0
FIGURES = ("fig5_trajectories_3d.png", "fig6_trajectories_xy.png", "fig7_errors_xy.png", "fig8_yaw_error.png",
           "commands_vx.png", "separation.png")
PAPER_FLIGHT_S = 25  # s of formation flight: converged within 5 s, then RMS over the 20 s after settle_s (5 s)


def _tlog_summary(path: Path) -> tuple[dict[int, Counter[str]], dict[int, int]]:
    """Records per (sysid, message type), and our setpoints per target."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    types: dict[int, Counter[str]] = {}
    setpoints: dict[int, int] = {}
    while (msg := log.recv_match()) is not None:
        if msg.get_type() == "BAD_DATA":
            continue
        types.setdefault(msg.get_srcSystem(), Counter())[msg.get_type()] += 1
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and msg.get_srcSystem() == 255:
            assert msg.type_mask == 1479
            setpoints[msg.target_system] = setpoints.get(msg.target_system, 0) + 1
    return types, setpoints


@pytest.mark.e2e
@pytest.mark.slow
def test_paper_scenario_over_udp(tmp_path, monkeypatch):
    monkeypatch.delenv(NO_PLOTS_ENV)  # this flight draws its figures (the suite's other runs do not)
    # paper.toml landing at 1.5 m/s below 10 m (was 0.5: 28 of the run's 65 sim s were the landing)
    config = edited(CONFIGS / "paper.toml", tmp_path, FAST_LANDING)
    cfg = load_config(config)
    log_dir = tmp_path / "logs"
    procs: list[Child] = []
    try:
        gcs = start([sys.executable, "-m", "gcs.cli", "--headless", "--config", str(config),
                     "--speedup", str(SPEEDUP), "--duration", str(PAPER_FLIGHT_S), "--log-dir", str(log_dir),
                     "--listen", "udpin:127.0.0.1:0"], ready=GCS_LISTENING, merge=True)
        procs.append(gcs)
        assert gcs.port is not None
        for v in cfg.fleet.vehicles:
            cmd = vehicle_command(cfg, v.sysid, "127.0.0.1", gcs.port, 0, SPEEDUP)
            procs.append(Child(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        assert gcs.finish(90) == 0, gcs.out
    finally:
        stop(procs)

    metrics = json.loads((log_dir / "metrics.json").read_text())
    assert set(metrics) == {"2", "3"}
    for sysid, m in metrics.items():
        assert set(m) == {"convergence_s", "rms_m", "max_m", "yaw_rms_rad", "yaw_max_abs_rad"}
        assert m["convergence_s"] is not None and m["convergence_s"] <= 5.0, (sysid, m)
        assert m["rms_m"] <= 0.1, (sysid, m)
    run = json.loads((log_dir / "run.json").read_text())
    assert run["ok"] and run["final_phase"] == "done"
    for figure in FIGURES:
        assert (log_dir / figure).read_bytes()[:4] == b"\x89PNG", figure

    types, setpoints = _tlog_summary(log_dir / "flight.tlog")
    for sysid in (1, 2, 3):
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "SYS_STATUS", "EXTENDED_SYS_STATE"} <= set(types[sysid])
        assert setpoints.get(sysid, 0) >= PAPER_FLIGHT_S * 20 * 0.9  # 20 Hz for the whole formation flight
        # Streams nothing here reads were turned off (no --out): only what came before the request.
        for unused in ("LOCAL_POSITION_NED", "VFR_HUD", "BATTERY_STATUS", "SYSTEM_TIME"):
            assert types[sysid][unused] <= 0.02 * types[sysid]["GLOBAL_POSITION_INT"], (sysid, types[sysid])
    assert "HEARTBEAT" in types[255]

    # The same reports rebuilt from the tlog and the journal alone (what a SIGKILLed run needs).
    again = tmp_path / "rebuilt"
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "rebuild", str(log_dir), "--out", str(again)],
                       capture_output=True, text=True, timeout=120, env={**os.environ, NO_PLOTS_ENV: "1"})
    assert r.returncode == 0, r.stdout + r.stderr
    rebuilt = json.loads((again / "metrics.json").read_text())
    assert set(rebuilt) == set(metrics), r.stdout
    for sysid, m in metrics.items():  # the same mission over the same telemetry: the same figures
        assert abs(rebuilt[sysid]["rms_m"] - m["rms_m"]) <= 0.1 * m["rms_m"] + 0.005, (sysid, m, rebuilt[sysid])
        assert abs(rebuilt[sysid]["max_m"] - m["max_m"]) <= 0.1 * m["max_m"] + 0.01, (sysid, m, rebuilt[sysid])
    rerun = json.loads((again / "run.json").read_text())
    assert rerun["ok"] and rerun["final_phase"] == "done" and rerun["extras"]["rebuilt_from"] == "flight.tlog", rerun
    assert abs(rerun["formation_start_s"] - run["formation_start_s"]) <= 0.3, (rerun, run)


@pytest.mark.e2e
@pytest.mark.slow
def test_spawn_flies_the_v5_and_leaves_no_process(tmp_path):
    # --speedup 5, as the config says: at 8 the five processes and the gcs left the followers'
    # telemetry with holes of up to 0.8 sim s when anything else ran (RMS up to 0.2 m). Landing at
    # 1.5 m/s (tests.support.short_flights): the form-up from a line abreast is the point.
    log_dir = tmp_path / "logs"
    config = edited(V5, tmp_path, FAST_LANDING)
    gcs = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "--headless", "--config", str(config), "--spawn",
         "--speedup", "5", "--duration", "30", "--log-dir", str(log_dir),
         "--listen", "udpin:127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        out, _ = gcs.communicate(timeout=90)
    finally:
        stop(gcs)
    assert gcs.returncode == 0, out
    metrics = json.loads((log_dir / "metrics.json").read_text())
    assert set(metrics) == {"2", "3", "4", "5"}
    assert all(m["rms_m"] is not None and m["rms_m"] <= 0.1 for m in metrics.values()), metrics
    # Every spawned vehicle_sim was stopped by gcs (each prints this on SIGTERM).
    log = (log_dir / "vehicles.log").read_text()
    assert log.count("stopped at sim time") == 5, log
