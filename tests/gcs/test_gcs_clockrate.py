"""The vehicle clock-rate estimator (gcs.mavlink.clockrate): a rate within tolerance through
jitter, delay bursts, loss, reordering and duplicates; None until the window has enough; a
reboot starts afresh."""

from __future__ import annotations

import random

import pytest

from gcs.mavlink.clockrate import ClockRate


def feed(est: ClockRate, rate: float, *, seconds: float = 12.0, hz: float = 20.0, jitter_s: float = 0.0,
         loss: float = 0.0, burst_every_s: float | None = None, reorder: float = 0.0, dup: float = 0.0,
         seed: int = 1, t0: float = 100.0, boot0: float = 5.0) -> None:
    """Samples stamped at the vehicle's clock (running ``rate`` × ours), received with delays."""
    rng = random.Random(seed)
    arrivals = []
    k = 0
    while k / hz < seconds:
        ours_sent = t0 + k / hz
        k += 1
        if rng.random() < loss:
            continue
        delay = 0.002 + rng.uniform(0.0, jitter_s)
        if burst_every_s is not None:  # a starved receiver: everything waits until the next read
            delay += burst_every_s - (ours_sent % burst_every_s)
        if rng.random() < reorder:
            delay += 0.2
        stamp = boot0 + (ours_sent - t0) * rate
        arrivals.append((ours_sent + delay, round(stamp, 3)))
        if rng.random() < dup:
            arrivals.append((ours_sent + delay + 0.01, round(stamp, 3)))
    for ours, stamp in sorted(arrivals):
        est.add(stamp, ours)


@pytest.mark.parametrize("rate", [1.0, 0.97, 0.9, 0.5, 1.03])
def test_clean_link_gives_the_rate(rate: float) -> None:
    est = ClockRate(6.0)
    feed(est, rate)
    assert est.rate() == pytest.approx(rate, abs=0.002)


@pytest.mark.parametrize(("kw", "tol"), [
    ({"jitter_s": 0.08}, 0.01),
    ({"jitter_s": 0.03, "loss": 0.5}, 0.01),
    ({"burst_every_s": 0.17, "jitter_s": 0.01}, 0.01),
    ({"reorder": 0.2, "dup": 0.2, "jitter_s": 0.02}, 0.01),
    ({"jitter_s": 0.05, "loss": 0.3, "reorder": 0.1, "dup": 0.1, "burst_every_s": 0.3}, 0.015),
])
@pytest.mark.parametrize("rate", [1.0, 0.95])
def test_impaired_link_gives_the_rate(kw: dict[str, float], tol: float, rate: float) -> None:
    for seed in range(5):
        est = ClockRate(6.0)
        feed(est, rate, seed=seed, **kw)
        r = est.rate()
        assert r is not None and r == pytest.approx(rate, abs=tol), (seed, r)


def test_tells_098_from_1_through_jitter() -> None:
    """The overload threshold (0.98) is decidable: a fleet at 0.96 and one at 1.0 never overlap."""
    for seed in range(10):
        slow, ok = ClockRate(6.0), ClockRate(6.0)
        feed(slow, 0.96, seed=seed, jitter_s=0.05, loss=0.2)
        feed(ok, 1.0, seed=seed, jitter_s=0.05, loss=0.2)
        assert slow.rate() < 0.98 < ok.rate()  # type: ignore[operator]


def test_none_until_the_window_has_enough() -> None:
    est = ClockRate(6.0, min_span_s=3.0)
    assert est.rate() is None
    feed(est, 1.0, seconds=2.0)
    assert est.rate() is None
    feed(est, 1.0, seconds=4.0, boot0=7.0, t0=102.0)
    assert est.rate() == pytest.approx(1.0, abs=0.005)


def test_windowed_follows_a_change() -> None:
    """Only the last window counts: a vehicle that slows down is seen slow within a window."""
    est = ClockRate(6.0)
    feed(est, 1.0, seconds=20.0)
    feed(est, 0.9, seconds=7.0, t0=120.0, boot0=25.0)
    assert est.rate() == pytest.approx(0.9, abs=0.005)


def test_reboot_and_silence_start_afresh() -> None:
    est = ClockRate(6.0)
    feed(est, 1.0, seconds=10.0, boot0=500.0)
    feed(est, 1.0, seconds=2.0, t0=110.0, boot0=1.0)  # rebooted: its clock went back 500 s
    assert est.rate() is None
    feed(est, 0.9, seconds=8.0, t0=112.0, boot0=3.0)
    assert est.rate() == pytest.approx(0.9, abs=0.005)
    feed(est, 0.9, seconds=1.0, t0=200.0, boot0=100.0)  # silent for 80 s: old points are gone
    assert est.rate() is None


def test_bad_window_refused() -> None:
    with pytest.raises(ValueError):
        ClockRate(2.0, min_span_s=3.0)
