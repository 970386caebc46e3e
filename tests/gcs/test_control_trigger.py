"""The control tick's trigger (gcs.mavlink.trigger): fresh leader telemetry, bounded by the rate, timer fallback."""

from __future__ import annotations

import itertools
import random

import pytest

from gcs.mavlink.trigger import ControlTrigger

P = 0.05  # 20 Hz


def fly(samples: list[tuple[float, int]], until_s: float, start_s: float = 0.0) -> tuple[ControlTrigger, list[float]]:
    """Run the trigger as the station does: a tick at start, then on triggering samples or at the deadline."""
    tr = ControlTrigger(P)
    tr.ran(start_s)
    ticks = [start_s]
    pending = sorted(samples)
    now = start_s
    while now < until_s:
        deadline = max(now, tr.deadline_s())
        if pending and pending[0][0] <= deadline:
            now, boot_ms = pending.pop(0)
            if tr.fresh(now, boot_ms):
                tr.ran(now, by_telemetry=True)
                ticks.append(now)
        else:
            now = deadline
            tr.ran(now)
            ticks.append(now)
    return tr, ticks


def stream(period_s: float, until_s: float, phase_s: float = 0.013, jitter_s: float = 0.0,
           seed: int = 1) -> list[tuple[float, int]]:
    rng = random.Random(seed)
    n = int((until_s - phase_s) / period_s)
    return [(phase_s + k * period_s + rng.uniform(-jitter_s, jitter_s), round(k * period_s * 1000))
            for k in range(n)]


def gaps(ticks: list[float]) -> list[float]:
    return [b - a for a, b in itertools.pairwise(ticks)]


def test_each_sample_at_the_control_rate_triggers_one_tick_at_once():
    samples = stream(P, 10.0, jitter_s=0.005)
    tr, ticks = fly(samples, 10.0)
    by_sample = set(ticks) & {t for t, _ in samples}
    assert len(by_sample) >= len(samples) - 1  # every sample but perhaps the first ran a tick the moment it came
    assert tr.by_telemetry >= len(samples) - 1 and tr.by_timer <= 3
    assert 19.5 <= len(ticks) / 10.0 <= 20.5


def test_without_telemetry_the_timer_ticks_at_the_configured_rate():
    tr, ticks = fly([], 10.0)
    assert tr.by_telemetry == 0
    assert all(g == pytest.approx(P) for g in gaps(ticks)[1:])


def test_a_faster_stream_is_thinned_to_the_configured_rate():
    tr, ticks = fly(stream(0.02, 10.0), 10.0)  # the leader at 50 Hz
    assert len(ticks) <= 10.0 / P + 2
    assert min(gaps(ticks)) >= P / 2 - 1e-9  # never two ticks closer than half a period
    assert tr.by_timer <= 2


def test_late_or_missing_samples_fall_back_to_the_timer():
    samples = [s for s in stream(P, 10.0) if not 4.0 <= s[0] <= 6.0]  # two seconds without the leader's position
    tr, ticks = fly(samples, 10.0)
    quiet = [t for t in ticks if 4.1 <= t <= 5.9]
    assert len(quiet) >= 35  # the timer kept ticking at ~20 Hz
    assert max(gaps(ticks)) <= P * 1.3
    assert tr.by_timer >= 35


def test_duplicates_and_older_samples_do_not_trigger():
    tr = ControlTrigger(P)
    tr.ran(0.0)
    assert tr.fresh(0.05, 1000)
    tr.ran(0.05, by_telemetry=True)
    assert not tr.fresh(0.101, 1000)  # the same sample again (a duplicated datagram)
    assert not tr.fresh(0.102, 990)  # an older one (reordered)
    assert tr.fresh(0.103, 1050)
    assert tr.fresh(200.0, 5)  # the vehicle rebooted: its clock starts again


def test_an_early_sample_waits_for_the_next_one_and_the_timer_is_the_bound():
    tr = ControlTrigger(P)
    tr.ran(0.0)
    assert not tr.fresh(0.02, 20)  # 30 ms early: too soon after the last tick
    assert tr.deadline_s() == pytest.approx(0.02 + P + tr.late_s)  # waits for the leader's next sample
    assert tr.fresh(0.07, 70)


@pytest.mark.parametrize("kw", [{"early_fraction": 0.5}, {"late_fraction": 1.0}, {"early_fraction": -0.1}])
def test_bad_fractions_are_refused(kw):
    with pytest.raises(ValueError):
        ControlTrigger(P, **kw)
    with pytest.raises(ValueError):
        ControlTrigger(0.0)
