"""End to end over UDP: configs/crossing12.toml's first seven vehicles (the leader and the slots
(0, ±5), (0, ±10), (0, ±15) m, each follower starting at the mirror of its slot) flown by
`gcs --headless --spawn --speedup 3`: the form-up crosses the line through itself. With the
safety filter the mission completes and no two airborne vehicles came within safety_radius_m
(from the tlog's positions); with the filter off the same run ends in the separation guard's hold.

Seven at 3x, not twelve at 5x: twelve vehicle_sim processes at 5x and the gcs need more than this
2-core machine has (the gcs says so: "behind real time: 0.55-0.92x ... asked 5x"), and a fleet run
slower than its clock is a test of the machine, not of the filter. The twelve fly offline
(tests/formation/test_safety_crossing.py)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from formation.scenario import load_scenario
from gcs.shell.tlog_separation import separation_from_tlog
from tests.support.procs import stop
from tests.support.short_flights import FAST_LANDING, apply, first_vehicles

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "crossing12.toml"


VEHICLES = 7
SPEEDUP = 3
DURATION_S = 25.0  # from formation start: the crossing form-up (~19 s), then a few seconds of flight


def _gcs(config: Path, log_dir: Path, timeout_s: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--config", str(config), "--speedup", str(SPEEDUP),
         "--duration", str(DURATION_S), "--log-dir", str(log_dir), "--listen", "udpin:127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout_s,
    )


def _stop_left_in_the_air(stdout: str) -> None:
    """A failed gcs leaves its airborne vehicles running on purpose and says how to stop them
    ("stop them with 'kill PID ...'"): the test does, and checks the line was there."""
    m = re.search(r"stop them with 'kill ([0-9 ]+)'", stdout)
    assert m is not None, stdout
    stop([int(pid) for pid in m.group(1).split()])


def _config(tmp_path: Path, extra: str = "") -> Path:
    """crossing12.toml with its first ``VEHICLES`` vehicles, landing at 1.5 m/s, long start-up
    timeouts (sim s: on a loaded machine the processes can take longer than the defaults to start)
    and ``extra`` in [formation]."""
    edits = [*FAST_LANDING,  # the landing is not what is tested: at 1.5 m/s
             ("[gcs]\n", "[gcs]\nconnect_timeout_s = 300.0\npreflight_timeout_s = 400.0\n"),
             ("[formation]\n", "[formation]\n" + extra)]
    p = tmp_path / "crossing.toml"
    p.write_text(apply(first_vehicles(CONFIG.read_text(), VEHICLES), edits, CONFIG.name))
    sc = load_scenario(p)
    assert len(sc.fleet.vehicles) == VEHICLES and sc.fleet.params["LAND_SPEED"] == 150
    return p


@pytest.mark.e2e
@pytest.mark.slow
def test_the_crossing_flies_through_over_udp_with_the_filter(tmp_path: Path) -> None:
    config = _config(tmp_path)
    radius = load_scenario(config).formation.safety_radius_m
    log_dir = tmp_path / "logs"
    proc = _gcs(config, log_dir, timeout_s=400)
    if proc.returncode != 0:
        _stop_left_in_the_air(proc.stdout)
    assert proc.returncode == 0, proc.stdout
    assert f"OK: formation flown, {VEHICLES} vehicles landed" in proc.stdout, proc.stdout
    closest = separation_from_tlog(log_dir / "flight.tlog", radius).min_m  # what the vehicles reported
    assert closest >= radius, closest


@pytest.mark.e2e
@pytest.mark.slow
def test_without_the_filter_the_crossing_ends_in_the_separation_hold_over_udp(tmp_path: Path) -> None:
    config = _config(tmp_path, "safety_filter = false\n")
    proc = _gcs(config, tmp_path / "logs", timeout_s=400)
    if proc.returncode != 0:
        _stop_left_in_the_air(proc.stdout)
    assert proc.returncode == 1, proc.stdout
    assert "min_separation_m 1.5): the fleet holds" in proc.stdout, proc.stdout
