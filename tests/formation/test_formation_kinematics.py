"""Relative kinematics (eqs 15–37): frames, δ, formation error, error rates, G."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation.kinematics import (
    body_to_ned,
    error_drift,
    error_rates,
    formation_error,
    input_matrix,
    input_matrix_inverse,
    ned_to_body,
    relative_position,
    wrap_pi,
)

angle = st.floats(-20.0, 20.0, allow_nan=False)
coord = st.floats(-100.0, 100.0, allow_nan=False)
vel = st.floats(-10.0, 10.0, allow_nan=False)


def rot(psi: float) -> np.ndarray:
    """R(ψ), body → earth, as formation-math.md defines it."""
    return np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])


@given(a=st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_pi_range_and_equivalence(a: float) -> None:
    w = wrap_pi(a)
    assert -math.pi < w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)


def test_wrap_pi_edges() -> None:
    assert wrap_pi(math.pi) == math.pi
    assert wrap_pi(-math.pi) == math.pi
    assert wrap_pi(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_pi(1e-12) == 1e-12


def test_body_to_ned_conventions() -> None:
    # Yaw 90° (facing east): forward is east, right is south.
    assert body_to_ned(1.0, 0.0, math.pi / 2) == pytest.approx((0.0, 1.0))
    assert body_to_ned(0.0, 1.0, math.pi / 2) == pytest.approx((-1.0, 0.0))
    assert ned_to_body(0.0, 1.0, math.pi / 2) == pytest.approx((1.0, 0.0))


@given(vx=vel, vy=vel, psi=angle)
def test_body_ned_round_trip(vx: float, vy: float, psi: float) -> None:
    assert ned_to_body(*body_to_ned(vx, vy, psi), psi) == pytest.approx((vx, vy), abs=1e-9)
    assert body_to_ned(vx, vy, psi) == pytest.approx(tuple(rot(psi) @ [vx, vy]), abs=1e-9)


@given(xl=coord, yl=coord, psi=angle, xf=coord, yf=coord)
def test_delta_is_ned_difference_rotated_by_minus_leader_yaw(xl, yl, psi, xf, yf) -> None:
    expected = rot(-psi) @ np.array([xf - xl, yf - yl])
    assert relative_position((xl, yl), psi, (xf, yf)) == pytest.approx(tuple(expected), abs=1e-9)


def test_delta_example() -> None:
    # Leader facing east at the origin; a follower 5 m east is 5 m ahead, 5 m south is 5 m right.
    assert relative_position((0.0, 0.0), math.pi / 2, (0.0, 5.0)) == pytest.approx((5.0, 0.0))
    assert relative_position((0.0, 0.0), math.pi / 2, (-5.0, 0.0)) == pytest.approx((0.0, 5.0))


@given(xl=coord, yl=coord, psil=angle, xf=coord, yf=coord, psif=angle, dxd=coord, dyd=coord)
def test_formation_error_definition(xl, yl, psil, xf, yf, psif, dxd, dyd) -> None:
    ex, ey, epsi = formation_error((xl, yl), psil, (xf, yf), psif, (dxd, dyd))
    dx, dy = relative_position((xl, yl), psil, (xf, yf))
    assert (ex, ey) == pytest.approx((dxd - dx, dyd - dy), abs=1e-9)
    assert -math.pi < epsi <= math.pi
    assert math.sin(epsi) == pytest.approx(math.sin(psif - psil), abs=1e-9)
    assert math.cos(epsi) == pytest.approx(math.cos(psif - psil), abs=1e-9)


def test_formation_error_zero_on_the_slot() -> None:
    # Leader facing north-east; follower placed exactly on the slot (5 ahead, 5 right).
    psi = math.radians(45.0)
    pf = np.array([10.0, 20.0]) + rot(psi) @ [5.0, 5.0]
    assert formation_error((10.0, 20.0), psi, tuple(pf), psi, (5.0, 5.0)) == pytest.approx((0, 0, 0), abs=1e-12)


coef = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(
    c=st.lists(coef, min_size=12, max_size=12),
    t=st.floats(0.0, 10.0),
    off=st.tuples(st.floats(-10, 10), st.floats(-10, 10)),
)
def test_error_rates_match_numerical_derivative(c, t, off) -> None:
    # A random smooth pose of leader and follower: position by a body velocity, yaw by a yaw
    # rate; we define the pose directly as smooth functions and derive body velocities.
    def pose(t: float, k: int):
        x = 3 * c[k] * t + c[k + 1] * math.sin(t)
        y = 3 * c[k + 2] * math.cos(0.7 * t) + c[k + 1] * t
        psi = c[k + 3] * t + 0.5 * c[k + 2] * math.sin(1.3 * t)
        xd = 3 * c[k] + c[k + 1] * math.cos(t)
        yd = -2.1 * c[k + 2] * math.sin(0.7 * t) + c[k + 1]
        psid = c[k + 3] + 0.65 * c[k + 2] * math.cos(1.3 * t)
        return (x, y), psi, ned_to_body(xd, yd, psi), psid

    def err(t: float):
        pl, psil, _, _ = pose(t, 0)
        pf, psif, _, _ = pose(t, 6)
        return formation_error(pl, psil, pf, psif, off)

    h = 1e-5
    a, b = err(t - h), err(t + h)
    numeric = ((b[0] - a[0]) / (2 * h), (b[1] - a[1]) / (2 * h), wrap_pi(b[2] - a[2]) / (2 * h))
    _, _, vl, wl = pose(t, 0)
    _, _, vf, wf = pose(t, 6)
    analytic = error_rates(err(t), off, vl, wl, vf, wf)
    assert analytic == pytest.approx(numeric, abs=1e-5)


@settings(max_examples=50, deadline=None)
@given(t=st.floats(0.0, 5.0), rate=st.tuples(st.floats(-1, 1), st.floats(-1, 1)))
def test_error_rates_with_moving_offset(t, rate) -> None:
    # Generalisation: a time-varying desired offset adds its rate to (ėx, ėy).
    def err(t: float):
        off = (2.0 + rate[0] * t, -1.0 + rate[1] * t)
        return formation_error((t, 0.5 * t), 0.3 * t, (1.0, 2.0), 0.2, off)

    h = 1e-5
    a, b = err(t - h), err(t + h)
    numeric = tuple((b[i] - a[i]) / (2 * h) for i in range(3))
    off = (2.0 + rate[0] * t, -1.0 + rate[1] * t)
    vl = ned_to_body(1.0, 0.5, 0.3 * t)
    analytic = error_rates(err(t), off, vl, 0.3, (0.0, 0.0), 0.0, offset_rate_xy_m_s=rate)
    assert analytic == pytest.approx(numeric, abs=1e-5)


@given(epsi=angle)
def test_input_matrix_det_one_and_inverse(epsi: float) -> None:
    g = np.array(input_matrix(epsi))
    gi = np.array(input_matrix_inverse(epsi))
    assert np.linalg.det(g) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(gi @ g, np.eye(3), atol=1e-12)
    assert np.allclose(g @ gi, np.eye(3), atol=1e-12)


@given(
    e=st.tuples(coord, coord, st.floats(-3.1, 3.1)),
    off=st.tuples(coord, coord),
    vl=st.tuples(vel, vel),
    wl=st.floats(-2, 2),
    u=st.tuples(vel, vel, st.floats(-2, 2)),
)
def test_error_rates_is_f_plus_g_u(e, off, vl, wl, u) -> None:
    f = np.array(error_drift(e, off, vl, wl))
    expected = f + np.array(input_matrix(e[2])) @ np.array(u)
    assert error_rates(e, off, vl, wl, (u[0], u[1]), u[2]) == pytest.approx(tuple(expected), abs=1e-9)
    # And F itself is eq 34 with η from eqs 36–37.
    eta1, eta2 = vl[0] - wl * off[1], vl[1] + wl * off[0]
    assert tuple(f) == pytest.approx((e[1] * wl + eta1, -e[0] * wl + eta2, -wl), abs=1e-9)
