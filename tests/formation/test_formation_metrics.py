"""Metrics on synthetic series with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from formation.metrics import (
    FollowerMetrics,
    RunningRms,
    chatter_rms,
    convergence_time,
    follower_metrics,
    yaw_band_check,
)

T = np.arange(0.0, 20.0, 0.01)


def test_convergence_of_an_exponential() -> None:
    # |e| = 5√2·e^{−t}: below 0.1 m from t = ln(50√2) ≈ 4.258 s on.
    ex = ey = 5.0 * np.exp(-T)
    c = convergence_time(T, ex, ey)
    assert c == pytest.approx(math.log(50 * math.sqrt(2)), abs=0.011)


def test_convergence_counts_from_formation_start_and_last_excursion() -> None:
    start = 2.0
    ex = np.where(start + 3.0 > T, 1.0, 0.01)
    ex[(T >= 10.0) & (T < 10.5)] = 0.5  # a late excursion resets convergence
    ey = np.zeros_like(T)
    assert convergence_time(T, ex, ey, start_s=start) == pytest.approx(10.5 - start)
    assert convergence_time(T, ex, ey, start_s=start, threshold_m=0.6) == pytest.approx(3.0)


def test_convergence_none_when_never_or_no_data() -> None:
    assert convergence_time(T, np.full_like(T, 0.2), np.zeros_like(T)) is None
    ex = np.zeros_like(T)
    ex[-1] = 1.0  # still out at the end
    assert convergence_time(T, ex, np.zeros_like(T)) is None
    assert convergence_time(T, np.zeros_like(T), np.zeros_like(T), start_s=100.0) is None
    assert convergence_time(T, np.zeros_like(T), np.zeros_like(T)) == 0.0


def test_rms_and_max_after_settle() -> None:
    ex = np.where(T < 5.0, 100.0, 0.3)  # the transient before settling is ignored
    ey = np.where(T < 5.0, 100.0, 0.4)
    epsi = np.where(T < 5.0, 1.0, 0.02 * np.sin(2 * np.pi * T))
    m = follower_metrics(T, ex, ey, epsi, start_s=0.0, settle_s=5.0)
    assert m.rms_m == pytest.approx(0.5) and m.max_m == pytest.approx(0.5)
    assert m.yaw_rms_rad == pytest.approx(0.02 / math.sqrt(2), rel=1e-3)
    assert m.yaw_max_abs_rad == pytest.approx(0.02, rel=1e-3)
    assert m.convergence_s is None  # 0.5 m never gets under 0.1 m


def test_follower_metrics_without_settled_samples() -> None:
    m = follower_metrics(T, np.zeros_like(T), np.zeros_like(T), np.zeros_like(T), settle_s=50.0)
    assert m.rms_m is None and m.max_m is None and m.yaw_rms_rad is None and m.convergence_s == 0.0


def test_yaw_band() -> None:
    # Like the paper: a bump to 0.07 rad and a dip to −0.03 rad early, then ≈ 0.
    epsi = 0.07 * np.exp(-((T - 1.0) ** 2) * 4) - 0.03 * np.exp(-((T - 3.0) ** 2) * 4)
    epsi = np.where(T < 5.0, epsi, 0.001)
    b = yaw_band_check(T, epsi)
    assert b.ok and b.max_in_window_rad == pytest.approx(0.07, abs=1e-3)
    assert b.min_in_window_rad == pytest.approx(-0.03, abs=1e-3) and b.max_abs_after_rad == pytest.approx(0.001)
    assert not yaw_band_check(T, epsi - 0.02).ok  # dips below −0.04
    assert not yaw_band_check(T, np.where(T < 5.0, epsi, 0.2)).ok  # not near zero later
    assert yaw_band_check(T, epsi, start_s=100.0).ok is False  # no samples at all


def test_chatter_rms() -> None:
    # A ramp of 2 m/s per second has derivative 2 everywhere; a ±1 square wave at every
    # sample (dt = 0.01) has |d/dt| = 200.
    assert chatter_rms(T, 2.0 * T) == pytest.approx(2.0)
    square = np.where(np.arange(T.size) % 2 == 0, 1.0, -1.0)
    assert chatter_rms(T, square) == pytest.approx(200.0)
    two_d = np.stack([3.0 * T, 4.0 * T], axis=1)
    assert chatter_rms(T, two_d) == pytest.approx(5.0)
    assert chatter_rms(T, square, from_s=19.995) is None


def test_json_record_has_exactly_the_stable_keys() -> None:
    m = follower_metrics(T, 5 * np.exp(-T), 5 * np.exp(-T), np.zeros_like(T), cmd_vel_body_m_s=np.zeros((T.size, 2)))
    d = m.to_json_dict()
    assert list(d) == ["convergence_s", "rms_m", "max_m", "yaw_rms_rad", "yaw_max_abs_rad"]
    json.dumps(d, allow_nan=False)
    extras = m.extras_json_dict()
    assert extras["chatter_rms_m_s2"] == 0.0 and extras["yaw_band"]["ok"] is True
    json.dumps(extras, allow_nan=False)
    assert FollowerMetrics(None, None, None, None, None).to_json_dict()["rms_m"] is None


def test_bad_series_rejected() -> None:
    with pytest.raises(ValueError, match="does not match"):
        convergence_time(T, T[:-1], T)
    with pytest.raises(ValueError, match="increasing"):
        convergence_time(T[::-1], T, T)


def test_reports_never_write_nan(tmp_path):
    import json as _json

    from formation.report import _json_safe

    assert _json_safe({"a": float("nan"), "b": [1.0, float("inf")], "c": "x"}) == {"a": None, "b": [1.0, None],
                                                                                   "c": "x"}
    (tmp_path / "m.json").write_text(_json.dumps(_json_safe({"rms_m": float("nan")}), allow_nan=False))
    assert _json.loads((tmp_path / "m.json").read_text()) == {"rms_m": None}


def test_running_rms_kept_up_in_pieces_is_follower_metrics_rms():
    rng = np.random.default_rng(3)
    t = list(np.arange(0.0, 20.0, 0.05))
    errs = [tuple(e) for e in rng.normal(0.0, 0.3, (len(t), 3))]
    running, flight = RunningRms(), object()
    for upto in (1, 7, 150, len(t)):   # as a status poll sees the record grow
        whole = running.update(flight, t[:upto], {2: errs[:upto]}, 5.0)
    batch = follower_metrics(t, [e[0] for e in errs], [e[1] for e in errs], [e[2] for e in errs], settle_s=5.0)
    assert running.settled[2] == pytest.approx(batch.rms_m, rel=1e-12)
    assert whole[2] == pytest.approx(math.sqrt(np.mean([e[0] ** 2 + e[1] ** 2 for e in errs])), rel=1e-12)
    assert running.update(object(), t[:10], {2: errs[:10]}, 5.0) and running.settled == {}   # a new flight
