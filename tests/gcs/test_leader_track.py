"""gcs.mavlink.leader_track: an external leader's state from its telemetry, on its own clock."""

from __future__ import annotations

import math

import pytest

from gcs.mavlink.frames import FormationState
from gcs.mavlink.leader_track import MAX_AHEAD_S, LeaderTrack


def _state(t_s: float, a: float = 1.5, v0: float = 2.0) -> FormationState:
    """North at v0 + a·t (m/s), 10 m up, on the vehicle's clock."""
    return FormationState(round(t_s * 1000), v0 * t_s + 0.5 * a * t_s * t_s, 3.0, -10.0, v0 + a * t_s, 0.0, 0.0, 0.0)


def test_the_estimate_has_the_acceleration_telemetry_lacks_and_carries_it_ahead() -> None:
    track = LeaderTrack()
    assert track.at(1.0) is None
    for k in range(60):   # 10 Hz for 6 s
        t = 0.1 * k
        track.fold(_state(t), 0.5 + 0.2 * t, 0.2, round(t * 1000) - 30)   # ATTITUDE 30 ms before
    est = track.at(5.9 + 0.3)
    assert est is not None
    assert est.acc_ned_m_s2[0] == pytest.approx(1.5, abs=0.1)
    assert est.vel_ned_m_s[0] == pytest.approx(2.0 + 1.5 * 6.2, abs=0.1)
    assert est.pos_ned_m[0] == pytest.approx(2.0 * 6.2 + 0.75 * 6.2 ** 2, abs=0.1)
    assert est.pos_ned_m[1:] == pytest.approx((3.0, -10.0), abs=1e-3)
    assert est.yaw_rad == pytest.approx(0.5 + 0.2 * 6.2, abs=0.02)   # the attitude carried to each sample
    assert est.age_s == pytest.approx(0.3)
    # Never further than MAX_AHEAD_S past the last sample (a silent leader is not flown on).
    far = track.at(100.0)
    assert far is not None and far.age_s == pytest.approx(MAX_AHEAD_S)


def test_a_repeated_sample_is_folded_once() -> None:
    a, b = LeaderTrack(), LeaderTrack()
    for k in range(20):
        st = _state(0.1 * k)
        a.fold(st, 0.0, 0.0, st.time_boot_ms)
        b.fold(st, 0.0, 0.0, st.time_boot_ms)
        b.fold(st, 0.0, 0.0, st.time_boot_ms)   # the same GLOBAL_POSITION_INT seen twice
    assert a.state == b.state and a.state is not None and a.state.samples == 20
    assert math.isclose(a.at(None).t_s, 1.9)   # type: ignore[union-attr]
