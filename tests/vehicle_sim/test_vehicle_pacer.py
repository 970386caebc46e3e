"""Sim-time pacing and rate scheduling: pure functions, fake clocks."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.pacer import Pacer, steps_due
from vehicle_sim.streams import STOPPED, StreamSchedule, interval_from_request_us

DT = 1.0 / 400


def test_steps_due_tracks_wall_time_times_speedup() -> None:
    assert steps_due(0, 0, 100.0, 100.0, DT, 1.0, 1000) == 0
    assert steps_due(0, 0, 100.0, 100.1, DT, 1.0, 1000) == 40
    assert steps_due(0, 0, 100.0, 100.1, DT, 10.0, 1000) == 400
    assert steps_due(40, 0, 100.0, 100.1, DT, 1.0, 1000) == 0
    assert steps_due(0, 0, 100.0, 200.0, DT, 1.0, 64) == 64            # burst limit
    assert steps_due(0, 0, 100.0, 100.0, DT, math.inf, 64) == 64       # as fast as possible


def test_pacer_runs_real_time_and_speedup() -> None:
    for speedup in (1.0, 5.0, 50.0):
        pacer = Pacer(DT, speedup, anchor_wall_s=0.0, max_burst=10_000)
        wall = 0.0
        while wall < 2.0:
            pacer.done(pacer.due(wall))
            wall += pacer.seconds_until_next(wall) or 1e-4
        assert pacer.steps_done * DT == pytest.approx(2.0 * speedup, abs=2 * DT)
        assert pacer.slips == 0


def test_pacer_forgives_a_stall_instead_of_racing() -> None:
    pacer = Pacer(DT, 1.0, anchor_wall_s=0.0, max_burst=100, max_lag_s=0.2)
    pacer.done(pacer.due(0.1))
    assert pacer.steps_done == 40
    n = pacer.due(10.0)                 # a 10 s stall
    assert pacer.slips == 1 and n == 0  # re-anchored: no burst of 4000 steps
    pacer.done(pacer.due(10.05))
    assert pacer.steps_done == 60
    assert pacer.seconds_until_next(10.05) == pytest.approx(DT, abs=1e-9)


def test_schedule_groups_overrides_and_no_bursts() -> None:
    M = mavlink2
    s = StreamSchedule({M.MAV_DATA_STREAM_EXTRA1: 4.0})
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == 0.25
    assert s.interval_s(M.MAVLINK_MSG_ID_HEARTBEAT) == 1.0
    assert s.interval_s(M.MAVLINK_MSG_ID_VFR_HUD) == STOPPED
    assert set(s.due(0.0)) == {M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_HEARTBEAT}
    assert s.due(0.1) == []
    assert set(s.due(10.0)) == {M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_HEARTBEAT}
    assert s.due(10.0) == []
    assert s.next_due_s() > 10.0       # one message after a gap, not a burst
    s.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, interval_from_request_us(100_000), 10.0)
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(0.1)
    s.set_group(M.MAV_DATA_STREAM_EXTRA1, 0, 10.0)
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(0.1)      # override wins
    s.set_interval(M.MAVLINK_MSG_ID_ATTITUDE, None, 10.0)
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == STOPPED


def test_interval_request_limits() -> None:
    assert interval_from_request_us(0) is None
    assert interval_from_request_us(-1) == STOPPED
    assert interval_from_request_us(10) == 0.001
    assert interval_from_request_us(1e9) == 60.0
