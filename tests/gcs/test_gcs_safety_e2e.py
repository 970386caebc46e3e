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

import numpy as np
import pytest

from formation.scenario import load_scenario
from formation.separation import separation_of
from tests.support.procs import stop

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "crossing12.toml"


VEHICLES = 7
SPEEDUP = 3
DURATION_S = 50.0  # from formation start: the form-up (~19 s) and the V at 20 s of flight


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
    """crossing12.toml with its first ``VEHICLES`` vehicles, long start-up timeouts (sim s: on a
    loaded machine the processes can take longer than the defaults to start) and ``extra`` in
    [formation]."""
    head, *blocks = CONFIG.read_text().split("[[fleet.vehicles]]")
    after = blocks[-1].index("[fleet.params]")  # what follows the last vehicle
    rest, blocks[-1] = blocks[-1][after:], blocks[-1][:after]
    text = "[[fleet.vehicles]]".join([head, *blocks[:VEHICLES]]) + rest
    p = tmp_path / "crossing.toml"
    p.write_text(text.replace("[gcs]\n", "[gcs]\nconnect_timeout_s = 300.0\npreflight_timeout_s = 400.0\n")
                 .replace("[formation]\n", "[formation]\n" + extra))
    assert len(load_scenario(p).fleet.vehicles) == VEHICLES
    return p


def tlog_separation_m(path: Path, radius_m: float) -> float:
    """The closest two airborne vehicles came (3-D, m), from the tlog's GLOBAL_POSITION_INT: each
    vehicle's track on the tangent plane of the fleet origin, interpolated to common times."""
    from pymavlink import mavutil

    from formation.geodesy import LocalTangentPlane

    plane = LocalTangentPlane(-35.363262, 149.165237, 584.0)
    raw: dict[int, list[tuple[float, float, float, float]]] = {}
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    while (msg := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        n, e, _ = plane.to_ned(msg.lat / 1e7, msg.lon / 1e7, 584.0)
        raw.setdefault(msg.get_srcSystem(), []).append((msg._timestamp, n, e, -msg.relative_alt / 1000.0))
    tracks = {s: np.array(r) for s, r in raw.items() if s != 255}
    t = np.unique(np.concatenate([a[:, 0] for a in tracks.values()]))
    t = t[(t >= max(a[0, 0] for a in tracks.values())) & (t <= min(a[-1, 0] for a in tracks.values()))]
    aligned = {s: tuple(np.interp(t, a[:, 0], a[:, k]) for k in (1, 2, 3)) for s, a in tracks.items()}
    return separation_of(t, aligned, radius_m, max_gap_s=1.0).min_m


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
    closest = tlog_separation_m(log_dir / "flight.tlog", radius)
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
