"""The straight legs of a square mission, found from the leader's reported track (``tlog_rms.Track``):
an outsider's segmentation, no mission messages needed (the gcs's tlog may lack them).

Corners are passed in order (the square's four, ``laps`` times); a corner is passed at the leader's
closest approach while within ``NEAR_M`` of it (ArduCopter rounds a 90° corner 1.7 m inside it at
5 m/s), at the mission's altitude (not in the landing). Leg k runs from corner k−1 (leg 0: from the
leader at the mission's altitude) to corner k.
"""

from __future__ import annotations

import math

from tests.bench.tlog_rms import Track

NEAR_M = 4.0
ALT_MARGIN_M = 0.5


def square_corners(home_ne: tuple[float, float], leg_m: float, laps: int) -> list[tuple[float, float]]:
    """NE (m, about the config's origin) of the corners in flying order, as
    ``tests.support.missions.square`` flies them (north, east, south, west legs)."""
    n0, e0 = home_ne
    one = [(n0 + leg_m, e0), (n0 + leg_m, e0 + leg_m), (n0, e0 + leg_m), (n0, e0)]
    return one * laps


def corner_times(leader: Track, corners: list[tuple[float, float]], alt_m: float) -> list[float]:
    """[time the leader is at the mission's altitude, then the time of each corner passed]."""
    k = next((i for i, a in enumerate(leader.rel_alt) if a >= alt_m - ALT_MARGIN_M), None)
    if k is None:
        raise RuntimeError("the leader never reached the mission's altitude")
    out = [leader.t[k]]
    # the flight at the mission's altitude ends at the landing (the last corner is the start point,
    # where the leader then descends: its closest approach must not be looked for in the descent)
    n = next((j for j in range(k, len(leader.t)) if leader.rel_alt[j] < alt_m - ALT_MARGIN_M), len(leader.t))
    i = k
    for cn, ce in corners:
        def dist(j: int, cn: float = cn, ce: float = ce) -> float:
            return math.hypot(leader.ned[j][0] - cn, leader.ned[j][1] - ce)
        while i < n and dist(i) > NEAR_M:
            i += 1
        if i == n:
            break
        best = i
        while i < n and dist(i) <= NEAR_M:
            if dist(i) < dist(best):
                best = i
            i += 1
        out.append(leader.t[best])
    return out


def straight_spans(times: list[float], skip_legs: int, after_s: float, before_s: float) -> list[tuple[float, float]]:
    """(start, end) of each measured leg's straight part: legs from ``skip_legs`` on, ``after_s``
    past the corner that starts it to ``before_s`` before the one that ends it."""
    spans = []
    for k in range(max(skip_legs, 0), len(times) - 1):
        a, b = times[k] + after_s, times[k + 1] - before_s
        if b > a:
            spans.append((a, b))
    return spans


def join(parts: list[dict[int, Track]]) -> dict[int, Track]:
    """Tracks from consecutive tlogs of one flight, per vehicle: each part's samples after the
    previous parts' last."""
    out: dict[int, Track] = {}
    for part in parts:
        for s, tr in part.items():
            have = out.setdefault(s, Track([], [], []))
            last = have.t[-1] if have.t else -math.inf
            for t, p, a in zip(tr.t, tr.ned, tr.rel_alt, strict=True):
                if t > last:
                    have.t.append(t)
                    have.ned.append(p)
                    have.rel_alt.append(a)
    return out


def join_yaws(parts: list[dict[int, tuple[list[float], list[float]]]]) -> dict[int, tuple[list[float], list[float]]]:
    out: dict[int, tuple[list[float], list[float]]] = {}
    for part in parts:
        for s, (ts, ys) in part.items():
            have = out.setdefault(s, ([], []))
            last = have[0][-1] if have[0] else -math.inf
            for t, y in zip(ts, ys, strict=True):
                if t > last:
                    have[0].append(t)
                    have[1].append(y)
    return out


def rate_hz(ts: list[float], t0: float = -math.inf, t1: float = math.inf) -> float:
    """Samples per second of ``ts`` within [t0, t1]."""
    xs = [t for t in ts if t0 <= t <= t1]
    return (len(xs) - 1) / (xs[-1] - xs[0]) if len(xs) > 2 and xs[-1] > xs[0] else 0.0
