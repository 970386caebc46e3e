"""Smoke tests of the vehicle benchmarks (tests/bench): they run at tiny sizes and print their
figures. Behaviour only, no timing assertions (the figures belong to the benchmark's reader)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _run(bench: str, *args: str, timeout: float = 120.0) -> str:
    proc = subprocess.run([sys.executable, "-m", f"tests.bench.{bench}", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


@pytest.mark.e2e
def test_bench_fleet_runs_and_prints_its_figures() -> None:
    out = _run("bench_fleet", "--sizes", "2", "--window", "1", "--settle", "0.2", "--speedup", "5")
    row = [line for line in out.splitlines() if line.startswith("N=")]
    assert len(row) == 1, out
    for figure in ("CPU/vehicle", "RTF min", "GPI", "p99 gap", "ACK RTT"):
        assert figure in row[0], row[0]
    assert "RTF min 0.0000" not in row[0], row[0]     # both vehicles flew and streamed


@pytest.mark.e2e
def test_bench_vehicle_runs_and_prints_its_figures() -> None:
    out = _run("bench_vehicle", "--seconds", "0.5", "--speedups", "20", "--wall", "1.5", "--rt-window", "0")
    assert "physics+autopilot pure" in out and "in-process + endpoint pure" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("process --speedup 20"))
    assert "% of asked" in line and "CPU" in line and "pacer slips" in line and "-1 wake-ups" not in line
