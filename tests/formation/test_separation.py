"""formation.separation: the run's minimum 3-D separation, the closest pair and the time each
pair spent inside the radius, on analytic tracks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation.separation import SeparationMonitor, separation_of


def test_two_vehicles_head_on_pass_at_their_offset_and_are_inside_for_the_time_it_takes():
    # Vehicle 1 flies east along n = 0 at 1 m/s from e = -10, vehicle 2 west along n = 1 from
    # e = +10 (passing 1 m apart at t = 10 s); vehicle 3 far away. 10 Hz samples, 20 s, 5 m up.
    t = np.arange(0.0, 20.0 + 1e-9, 0.1)
    z = np.full_like(t, -5.0)
    tracks = {1: (np.zeros_like(t), -10.0 + t, z), 2: (np.ones_like(t), 10.0 - t, z),
              3: (np.full_like(t, 50.0), np.zeros_like(t), z)}
    rep = separation_of(t, tracks, 2.0)
    assert rep.closest is not None and (rep.closest.a, rep.closest.b) == (1, 2)
    assert rep.min_m == pytest.approx(1.0) and rep.closest.t_s == pytest.approx(10.0)
    (p,) = rep.inside
    # |Δe| = |2t - 20| and the 1 m offset: inside 2 m while |2t - 20| < √3, i.e. for √3 s.
    assert (p.a, p.b) == (1, 2) and p.min_m == pytest.approx(1.0)
    assert p.inside_s == pytest.approx(math.sqrt(3.0), abs=0.15)
    doc = rep.to_json()
    assert doc["pair"] == [1, 2] and doc["min_m"] == pytest.approx(1.0) and doc["inside"][0]["pair"] == [1, 2]


def test_height_counts_and_vehicles_on_the_ground_do_not():
    t = np.array([0.0, 1.0, 2.0])
    tracks = {1: (np.zeros(3), np.zeros(3), np.array([0.0, -5.0, -5.0])),
              2: (np.zeros(3), np.array([0.5, 0.5, 0.5]), np.array([0.0, -8.0, -5.0]))}
    rep = separation_of(t, tracks, 2.0)
    # On the ground 0.5 m apart (ignored); in the air 3.04 m (height), then 0.5 m.
    assert rep.min_m == pytest.approx(0.5) and rep.closest is not None and rep.closest.t_s == 2.0
    up = {1: np.array([False, True, True]), 2: np.array([False, True, False])}
    assert separation_of(t, tracks, 2.0, airborne=up).min_m == pytest.approx(math.hypot(0.5, 3.0))


def test_a_gap_in_the_samples_is_not_time_spent_close_and_one_vehicle_is_no_pair():
    mon = SeparationMonitor(2.0, max_gap_s=0.5)
    assert mon.update(0.0, [1], [(0.0, 0.0, -5.0)]) is None
    mon.update(1.0, [1, 2], [(0.0, 0.0, -5.0), (0.0, 1.0, -5.0)])
    mon.update(11.0, [1, 2], [(0.0, 0.0, -5.0), (0.0, 1.5, -5.0)])  # 10 s later: counts 0.5 s
    mon.update(11.2, [1, 2], [(0.0, 0.0, -5.0), (0.0, 3.0, -5.0)])  # out: 0.2 s more
    rep = mon.report()
    assert rep.inside[0].inside_s == pytest.approx(0.7) and rep.inside[0].min_m == pytest.approx(1.0)
    assert mon.now is not None and mon.now.distance_m == pytest.approx(3.0)
    assert SeparationMonitor(2.0).report().to_json()["min_m"] is None
