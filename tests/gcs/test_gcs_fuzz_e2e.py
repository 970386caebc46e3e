"""Strangers on the link, small (``tests/bench/bench_fuzz.py`` is the full 10⁶ / 10⁴ run): fuzzed
datagrams and spoofed sysids from 2000 loopback addresses at a flying fleet. The gcs and the
vehicle survive, the gcs sends the strangers nothing, their memory stays bounded, and the
mission is flown to the end."""

from __future__ import annotations

import pytest

from tests.bench.bench_fuzz import fuzz
from tests.support.short_flights import FAST_LANDING, default_with

pytestmark = pytest.mark.e2e


def test_a_flood_of_junk_and_spoofed_sysids_changes_nothing(tmp_path):
    # The embedded default fleet, landing at 1.5 m/s after the flood (tests.support.short_flights)
    config = default_with(tmp_path, FAST_LANDING)
    # The flood (~5 s wall, 10 sim s from "phase fly" on) inside 18 s of formation flight (measured 10.1 s)
    r = fuzz(20_000, 2_000, speedup=2.0, log_dir=tmp_path / "run", duration_s=18.0, rate_hz=4000.0, config=config)
    assert r.datagrams >= 20_000 and r.addresses == 2_000, r
    assert r.gcs_alive_after and r.vehicle_alive_after, r.tail
    assert r.back_from_gcs == 0, r  # strangers get nothing from the gcs
    assert r.gcs_rss_kb[1] - r.gcs_rss_kb[0] < 20 * 1024, r.gcs_rss_kb  # per-peer state is capped
    assert r.vehicle_rss_kb[1] - r.vehicle_rss_kb[0] < 20 * 1024, r.vehicle_rss_kb
    assert r.gcs_rc == 0 and r.gcs_ok, r.tail
