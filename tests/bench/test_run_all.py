"""The benchmark entry point runs every benchmark at a tiny size and prints one table with a row
for each (CI's smoke test: the figures are not checked, a timing means nothing here)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.e2e
def test_run_all_smoke_prints_a_row_for_every_benchmark():
    proc = subprocess.run([sys.executable, "-m", "tests.bench.run_all", "--smoke"], capture_output=True, text=True,
                          timeout=600, cwd=REPO)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("benchmark"))
    rows = [line.split() for line in lines[head + 2:] if line and not line.startswith(("RTF:", "load average"))]
    got = [(r[0] if r[0] != "gcs" else "gcs core", r[1] if r[0] != "gcs" else r[2]) for r in rows]
    assert got == [("vehicle", "1"), ("fleet", "2"), ("gcs core", "3"), ("offline", "3"), ("offline", "4"),
                   ("safety", "10"), ("tui", "3"), ("route", "3"), ("separation", "3")], proc.stdout
    fleet = next(line for line in lines[head:] if line.startswith("fleet"))
    assert "FAILED" not in fleet, fleet  # two vehicles flew the formation and landed
    assert "2 processes" in fleet


@pytest.mark.e2e
def test_the_tick_benchmark_flies_to_the_formation_and_times_its_ticks():
    proc = subprocess.run([sys.executable, "-m", "tests.bench.bench_tick", "--vehicles", "3", "--ticks", "5"],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "3 vehicles, 5 FLY ticks on a fake clock" in proc.stdout, proc.stdout
