"""The sans-IO link impairment model (gcs.mavlink.impairment): counts within binomial
tolerances over 10⁴ datagrams, delays, order, blackouts, corruption, determinism."""

from __future__ import annotations

import itertools
import math
import struct

import pytest

from gcs.mavlink.impairment import ImpairedPath, Impairment, parse_blackout

N = 10_000
DT_S = 0.01  # one datagram every 10 ms: 100 s of traffic


def numbered(i: int) -> bytes:
    return struct.pack("<I", i) + b"payload"


def number(datagram: bytes) -> int:
    return struct.unpack_from("<I", datagram)[0]


def run(imp: Impairment, n: int = N) -> tuple[ImpairedPath, list[tuple[float, float, bytes]]]:
    """Feed n numbered datagrams at DT_S; returns the path and (sent_at, deliver_at, datagram)."""
    path = ImpairedPath(imp)
    out = []
    for i in range(n):
        now = i * DT_S
        out += [(now, at, d) for at, d in path.feed(numbered(i), now)]
    return path, out


def within_binomial(count: int, n: int, p: float, sigmas: float = 5.0) -> bool:
    return abs(count - n * p) <= sigmas * math.sqrt(n * p * (1 - p)) + 1


def test_transparent_passes_everything_at_once_in_order():
    path, out = run(Impairment())
    assert Impairment().transparent
    assert [number(d) for _, _, d in out] == list(range(N))
    assert all(at == sent for sent, at, _ in out)
    c = path.counters
    assert (c.received, c.emitted, c.dropped, c.duplicated, c.corrupted) == (N, N, 0, 0, 0)


@pytest.mark.parametrize("loss", [0.05, 0.2, 0.5])
def test_bernoulli_loss_count_within_binomial_tolerance(loss):
    path, out = run(Impairment(loss=loss, seed=3))
    dropped = N - len(out)
    assert path.counters.dropped == dropped
    assert within_binomial(dropped, N, loss)
    # No memory: P(lost | previous lost) ≈ loss as well.
    got = {number(d) for _, _, d in out}
    lost = [i not in got for i in range(N)]
    pairs = sum(1 for a, b in itertools.pairwise(lost) if a and b)
    assert within_binomial(pairs, sum(lost[:-1]), loss)


def test_gilbert_bursts_keep_the_mean_loss_and_lengthen_bursts():
    loss, burst = 0.2, 5.0
    _, out = run(Impairment(loss=loss, loss_burst=burst, seed=4), n=50_000)
    got = {number(d) for _, _, d in out}
    lost = [i not in got for i in range(50_000)]
    runs, length = [], 0
    for x in lost:
        if x:
            length += 1
        elif length:
            runs.append(length)
            length = 0
    assert abs(sum(lost) / 50_000 - loss) < 0.02  # Markov: wider than binomial
    assert abs(sum(runs) / len(runs) - burst) < 0.5
    # Bernoulli 20 % has mean bursts of 1.25
    _, out_b = run(Impairment(loss=loss, seed=4), n=50_000)
    assert len(out_b) == pytest.approx(len(out), rel=0.05)


def test_bad_settings_name_the_field():
    with pytest.raises(ValueError, match="loss"):
        Impairment(loss=1.5)
    with pytest.raises(ValueError, match="jitter_s"):
        Impairment(jitter_s=-0.01)
    with pytest.raises(ValueError, match="delay_s"):
        Impairment(delay_s=math.nan)
    with pytest.raises(ValueError, match="blackout"):
        Impairment(blackouts=[(5.0, 3.0)])
    with pytest.raises(ValueError, match="loss_burst"):
        Impairment(loss=0.2, loss_burst=0.5)


def test_delay_and_jitter_are_uniform_within_the_band():
    delay, jitter = 0.1, 0.03
    _, out = run(Impairment(delay_s=delay, jitter_s=jitter, seed=5))
    lat = [at - sent for sent, at, _ in out]
    assert len(lat) == N
    assert min(lat) >= delay - jitter - 1e-12 and max(lat) <= delay + jitter + 1e-12
    assert sum(lat) / N == pytest.approx(delay, abs=0.001)
    # uniform: each third of the band holds a third of the datagrams
    low = sum(1 for x in lat if x < delay - jitter / 3)
    assert within_binomial(low, N, 1 / 3)
    # 30 ms of jitter with datagrams 10 ms apart reorders them, as netem does
    order = [number(d) for _, _, d in sorted(out, key=lambda o: o[1])]
    assert order != sorted(order)


def test_in_order_keeps_order_under_jitter():
    _, out = run(Impairment(delay_s=0.1, jitter_s=0.03, in_order=True, seed=5))
    ats = [at for _, at, _ in out]
    assert ats == sorted(ats)
    assert all(at - sent >= 0.07 - 1e-12 for sent, at, _ in out)
    assert max(at - sent for sent, at, _ in out) <= 0.13 + 1e-12


def test_reorder_delays_a_fraction_and_later_datagrams_overtake_it():
    p = 0.05
    path, out = run(Impairment(reorder=p, reorder_delay_s=0.035, in_order=True, seed=6))
    late = [(sent, at, d) for sent, at, d in out if at - sent > 1e-9]
    assert len(late) == path.counters.reordered
    assert within_binomial(len(late), N, p)
    assert all(at - sent == pytest.approx(0.035) for sent, at, _ in late)
    pos = {number(d): k for k, (_, _, d) in enumerate(sorted(out, key=lambda o: o[1]))}
    late_nums = {number(d) for _, _, d in late}
    for k in late_nums:  # 35 ms late, 10 ms apart: the next three on-time datagrams overtake it
        for j in range(k + 1, min(N, k + 4)):
            assert (pos[j] < pos[k]) == (j not in late_nums or j - k > 3)
    on_time = [number(d) for _, _, d in sorted(out, key=lambda o: o[1]) if number(d) not in late_nums]
    assert on_time == sorted(on_time)


def test_duplicates_are_copies_listed_after_the_original():
    p = 0.05
    path, out = run(Impairment(duplicate=p, seed=7))
    extra = len(out) - N
    assert extra == path.counters.duplicated
    assert within_binomial(extra, N, p)
    seen: dict[int, int] = {}
    for _, _, d in out:
        seen[number(d)] = seen.get(number(d), 0) + 1
    assert set(seen) == set(range(N)) and max(seen.values()) == 2
    # with no delay both copies go at once, original first: emitted order stays non-decreasing
    nums = [number(d) for _, _, d in out]
    assert nums == sorted(nums)


def test_corruption_flips_bytes_of_a_fraction():
    p = 0.1
    path, out = run(Impairment(corrupt=p, seed=8))
    changed = [d for i, (_, _, d) in enumerate(out) if d != numbered(i)]
    assert len(changed) == path.counters.corrupted
    assert within_binomial(len(changed), N, p)
    for i, (_, _, d) in enumerate(out):
        diff = [k for k, (a, b) in enumerate(zip(d, numbered(i), strict=True)) if a != b]
        assert len(diff) <= 1 and len(d) == len(numbered(i))
    # every position gets hit
    positions = {next(k for k, (a, b) in enumerate(zip(d, numbered(i), strict=True)) if a != b)
                 for i, (_, _, d) in enumerate(out) if d != numbered(i)}
    assert positions == set(range(len(numbered(0))))
    assert ImpairedPath(Impairment(corrupt=1.0)).feed(b"", 0.0) == [(0.0, b"")]


def test_blackouts_drop_exactly_their_windows():
    path, out = run(Impairment(blackouts=[(30.0, 35.0), (10.0, 10.5)], seed=9))
    got = {number(d) for _, _, d in out}
    expected_gone = {i for i in range(N) if 30.0 <= i * DT_S < 35.0 or 10.0 <= i * DT_S < 10.5}
    assert set(range(N)) - got == expected_gone
    assert path.counters.blacked_out == path.counters.dropped == len(expected_gone) == 550


def test_a_blackout_does_not_shift_the_loss_pattern_after_it():
    _, plain = run(Impairment(loss=0.2, seed=10))
    _, dark = run(Impairment(loss=0.2, seed=10, blackouts=[(20.0, 40.0)]))
    after = {number(d) for _, _, d in plain if number(d) * DT_S >= 40.0}
    assert after == {number(d) for _, _, d in dark if number(d) * DT_S >= 40.0}
    # adding delay changes neither which datagrams are lost
    _, slow = run(Impairment(loss=0.2, seed=10, delay_s=0.1, jitter_s=0.03, duplicate=0.1))
    assert {number(d) for _, _, d in plain} == {number(d) for _, _, d in slow}


def test_deterministic_for_a_seed_and_different_across_seeds():
    imp = Impairment(loss=0.2, delay_s=0.1, jitter_s=0.03, duplicate=0.05, reorder=0.05, corrupt=0.01, seed=11)
    _, a = run(imp)
    _, b = run(imp)
    assert a == b
    _, c = run(Impairment(loss=0.2, delay_s=0.1, jitter_s=0.03, duplicate=0.05, reorder=0.05, corrupt=0.01,
                          seed=12))
    assert a != c


def test_everything_at_once_keeps_the_counters_consistent():
    path, out = run(Impairment(loss=0.2, delay_s=0.1, jitter_s=0.03, duplicate=0.05, reorder=0.05,
                               corrupt=0.01, blackouts=[(50.0, 51.0)], seed=13))
    c = path.counters
    assert c.received == N
    assert c.emitted == len(out) == N - c.dropped + c.duplicated
    assert all(at >= sent for sent, at, _ in out)


def test_parse_blackout():
    assert parse_blackout("30:35") == (30.0, 35.0)
    assert parse_blackout("0.5:1") == (0.5, 1.0)
    for bad in ["30", "a:b", "35:30", "-1:2", "nan:3"]:
        with pytest.raises(ValueError, match="blackout"):
            parse_blackout(bad)


def test_describe():
    assert Impairment().describe() == "transparent"
    text = Impairment(loss=0.2, delay_s=0.1, jitter_s=0.03, blackouts=[(30, 35)], seed=1).describe()
    assert text == "loss 0.2, delay 100 ± 30 ms, blackout 30-35 s; seed 1"
