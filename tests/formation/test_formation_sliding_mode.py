"""The sliding-mode law (eqs 31–44): equivalent control, reaching condition, limits, state."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation.kinematics import (
    body_to_ned,
    error_drift,
    error_rates,
    input_matrix_inverse,
)
from formation.shapes import Offset
from formation.sliding_mode import (
    FollowerInput,
    LawState,
    LeaderInput,
    SlidingModeParams,
    follower_command,
    switching,
)

UNLIMITED = SlidingModeParams(max_speed_m_s=1e9, max_yaw_rate_rad_s=1e9, integral_limit=(1e9, 1e9, 1e9))

coord = st.floats(-30.0, 30.0, allow_nan=False)
small = st.floats(-5.0, 5.0, allow_nan=False)
yaw = st.floats(-3.0, 3.0, allow_nan=False)


@st.composite
def scenarios(draw):
    leader = LeaderInput(
        pos_ned_m=(draw(coord), draw(coord), -10.0),
        vel_body_m_s=(draw(small), draw(small)),
        yaw_rad=draw(yaw),
        yaw_rate_rad_s=draw(st.floats(-1.0, 1.0)),
    )
    follower = FollowerInput((draw(coord), draw(coord), -10.0), draw(yaw))
    offset = Offset(draw(st.floats(-10, 10)), draw(st.floats(-10, 10)))
    integral = (draw(small), draw(small), draw(st.floats(-0.5, 0.5)))
    return leader, follower, offset, integral


def _rates(cmd, leader, offset):
    e = (cmd.ex_m, cmd.ey_m, cmd.epsi_rad)
    return e, error_rates(
        e,
        offset.xy,
        leader.vel_body_m_s,
        leader.yaw_rate_rad_s,
        (cmd.vx_body_m_s, cmd.vy_body_m_s),
        cmd.yaw_rate_rad_s,
    )


@settings(max_examples=100, deadline=None)
@given(sc=scenarios())
def test_equivalent_control_keeps_sigma_constant(sc) -> None:
    leader, follower, offset, _ = sc
    kf = np.array(UNLIMITED.kf)
    cmd, _ = follower_command(LawState(), leader, follower, offset, UNLIMITED, 0.0)
    e = np.array([cmd.ex_m, cmd.ey_m, cmd.epsi_rad])
    f = np.array(error_drift(tuple(e), offset.xy, leader.vel_body_m_s, leader.yaw_rate_rad_s))
    u_eq = np.array(input_matrix_inverse(e[2])) @ (-f - kf * e)  # eq 40
    edot = np.array(
        error_rates(tuple(e), offset.xy, leader.vel_body_m_s, leader.yaw_rate_rad_s, (u_eq[0], u_eq[1]), u_eq[2])
    )
    assert np.allclose(edot + kf * e, 0.0, atol=1e-9)  # σ̇ = ė + kf e = 0
    # The law is u_eq plus the switching part −G⁻¹ L s(σ) (eq 42).
    s = np.array([switching("sat", cmd.sigma[i], UNLIMITED.boundary_phi[i]) for i in range(3)])
    u_sw = np.array(input_matrix_inverse(e[2])) @ (-np.array(UNLIMITED.gain_L) * s)
    u = np.array([cmd.vx_body_m_s, cmd.vy_body_m_s, cmd.yaw_rate_rad_s])
    assert np.allclose(u, u_eq + u_sw, atol=1e-9)


@settings(max_examples=150, deadline=None)
@given(sc=scenarios(), kind=st.sampled_from(["sign", "sat", "tanh"]))
def test_reaching_condition_outside_boundary_layer(sc, kind) -> None:
    leader, follower, offset, integral = sc
    params = dataclasses.replace(UNLIMITED, switching=kind)
    cmd, _ = follower_command(LawState(integral_e=integral), leader, follower, offset, params, 0.0)
    assert not cmd.saturated
    e, edot = _rates(cmd, leader, offset)
    for i in range(3):
        sigma_dot = edot[i] + params.kf[i] * e[i]
        if abs(cmd.sigma[i]) > params.boundary_phi[i]:
            assert cmd.sigma[i] * sigma_dot < 0.0
            # σ̇ = −L s(σ) exactly, with |s| = 1 outside the layer (tanh: nearly).
            assert abs(sigma_dot) == pytest.approx(params.gain_L[i], rel=0.25 if kind == "tanh" else 1e-9)


def test_sigma_is_error_plus_kf_integral() -> None:
    leader = LeaderInput((0.0, 0.0, -10.0), (0.0, 0.0), 0.0, 0.0)
    follower = FollowerInput((0.0, 0.0, -10.0), 0.1)
    cmd, _ = follower_command(LawState(integral_e=(1.0, -2.0, 0.3)), leader, follower, Offset(5, 5), UNLIMITED, 0.0)
    kf = UNLIMITED.kf
    assert cmd.sigma == pytest.approx((5 + kf[0], 5 - 2 * kf[1], 0.1 + 0.3 * kf[2]))


def test_switching_functions() -> None:
    assert [switching("sign", s, 1.0) for s in (-2.0, 0.0, 0.3)] == [-1.0, 0.0, 1.0]
    assert [switching("sat", s, 0.5) for s in (-2.0, 0.0, 0.25, 9.0)] == [-1.0, 0.0, 0.5, 1.0]
    assert switching("tanh", 0.5, 0.5) == pytest.approx(math.tanh(1.0))


def _far_case():
    leader = LeaderInput((0.0, 0.0, -10.0), (0.0, 0.0), 0.0, 0.0)
    follower = FollowerInput((30.0, -40.0, -10.0), 2.0)
    return leader, follower, Offset(5.0, 5.0)


def test_horizontal_saturation_keeps_direction_and_yaw_rate_is_clipped() -> None:
    leader, follower, off = _far_case()
    free, _ = follower_command(LawState(), leader, follower, off, UNLIMITED, 0.0)
    params = SlidingModeParams(max_speed_m_s=3.0, max_yaw_rate_rad_s=0.2)
    cmd, _ = follower_command(LawState(), leader, follower, off, params, 0.0)
    assert cmd.saturated
    assert math.hypot(cmd.vx_body_m_s, cmd.vy_body_m_s) == pytest.approx(3.0)
    cross = free.vx_body_m_s * cmd.vy_body_m_s - free.vy_body_m_s * cmd.vx_body_m_s
    dot = free.vx_body_m_s * cmd.vx_body_m_s + free.vy_body_m_s * cmd.vy_body_m_s
    assert cross == pytest.approx(0.0, abs=1e-9) and dot > 0.0
    assert abs(free.yaw_rate_rad_s) > 0.2 and cmd.yaw_rate_rad_s == pytest.approx(-0.2)


def test_command_drives_follower_towards_its_slot() -> None:
    # Kinematic sanity of the whole sign chain: moving along the command reduces |e|.
    leader, follower, off = _far_case()
    cmd, _ = follower_command(LawState(), leader, follower, off, SlidingModeParams(), 0.0)
    vn, ve = body_to_ned(cmd.vx_body_m_s, cmd.vy_body_m_s, follower.yaw_rad)
    to_slot = np.array([5.0, 5.0]) - np.array(follower.pos_ned_m[:2])  # leader at 0 facing north
    assert vn * to_slot[0] + ve * to_slot[1] > 0.9 * math.hypot(vn, ve) * np.linalg.norm(to_slot)


def test_integral_advances_by_e_dt_and_not_on_first_call_or_backwards() -> None:
    leader = LeaderInput((0.0, 0.0, -10.0), (0.0, 0.0), 0.0, 0.0)
    follower = FollowerInput((4.9, 5.2, -10.0), 0.01)  # near the slot: no saturation
    off, p = Offset(5.0, 5.0), SlidingModeParams()
    cmd, s1 = follower_command(LawState(), leader, follower, off, p, 10.0)
    assert s1.integral_e == (0.0, 0.0, 0.0) and s1.t_prev_s == 10.0
    cmd, s2 = follower_command(s1, leader, follower, off, p, 10.5)
    assert not cmd.saturated
    assert s2.integral_e == pytest.approx((0.5 * cmd.ex_m, 0.5 * cmd.ey_m, 0.5 * cmd.epsi_rad))
    _, s3 = follower_command(s2, leader, follower, off, p, 9.0)  # clock went backwards
    assert s3.integral_e == s2.integral_e


def test_anti_windup_freezes_integral_while_saturated() -> None:
    leader, follower, off = _far_case()
    p = SlidingModeParams(max_speed_m_s=2.0)
    state = LawState(t_prev_s=0.0)
    for k in range(1, 50):
        cmd, state = follower_command(state, leader, follower, off, p, 0.1 * k)
    assert cmd.saturated
    # e·σ > 0 on every axis here, so integrating would deepen saturation.
    assert state.integral_e == (0.0, 0.0, 0.0)


def test_anti_windup_is_per_channel() -> None:
    # Only the yaw rate saturates: the position integral runs on, the yaw integral freezes.
    leader = LeaderInput((0.0, 0.0, -10.0), (0.0, 0.0), 0.0, 0.0)
    follower = FollowerInput((4.9, 5.1, -10.0), 1.0)
    p = SlidingModeParams(max_yaw_rate_rad_s=0.1)
    cmd, state = follower_command(LawState(t_prev_s=0.0), leader, follower, Offset(5, 5), p, 0.5)
    assert cmd.saturated and math.hypot(cmd.vx_body_m_s, cmd.vy_body_m_s) < p.max_speed_m_s
    assert state.integral_e[:2] == pytest.approx((0.5 * cmd.ex_m, 0.5 * cmd.ey_m))
    assert state.integral_e[2] == 0.0


def test_integral_clamp() -> None:
    leader = LeaderInput((0.0, 0.0, -10.0), (0.0, 0.0), 0.0, 0.0)
    follower = FollowerInput((4.0, 6.0, -10.0), 0.0)  # e = (1, −1, 0), unsaturated
    p = SlidingModeParams(integral_limit=(0.3, 0.2, 0.1))
    _, state = follower_command(LawState(t_prev_s=0.0), leader, follower, Offset(5, 5), p, 100.0)
    assert state.integral_e == pytest.approx((0.3, -0.2, 0.0))


def test_vertical_channel_holds_leader_altitude_plus_dalt() -> None:
    leader = LeaderInput((0.0, 0.0, -20.0), (0.0, 0.0), 0.0, 0.0, vz_ned_m_s=-0.5)
    p = SlidingModeParams(alt_gain_1_s=0.8, max_vz_m_s=2.0)
    on_slot = FollowerInput((0.0, 0.0, -23.0), 0.0)
    cmd, _ = follower_command(LawState(), leader, on_slot, Offset(0.0, 5.0, dalt_m=3.0), p, 0.0)
    assert cmd.vz_ned_m_s == pytest.approx(-0.5)  # pure feed-forward on the slot
    low = FollowerInput((0.0, 0.0, -22.0), 0.0)  # 1 m too low
    cmd, _ = follower_command(LawState(), leader, low, Offset(0.0, 5.0, dalt_m=3.0), p, 0.0)
    assert cmd.vz_ned_m_s == pytest.approx(-0.5 - 0.8)
    ground = FollowerInput((0.0, 0.0, 0.0), 0.0)
    cmd, _ = follower_command(LawState(), leader, ground, Offset(0.0, 5.0), p, 0.0)
    assert cmd.vz_ned_m_s == -2.0


def test_leader_input_from_ned_and_command_to_ned() -> None:
    li = LeaderInput.from_ned((1.0, 2.0, -3.0), (0.0, 2.0, 0.5), math.pi / 2, 0.1)
    assert li.vel_body_m_s == pytest.approx((2.0, 0.0)) and li.vz_ned_m_s == 0.5
    leader, follower, off = _far_case()
    cmd, _ = follower_command(LawState(), leader, follower, off, SlidingModeParams(), 0.0)
    vn, ve, vd = cmd.vel_ned_m_s(follower.yaw_rad)
    assert (vn, ve) == pytest.approx(body_to_ned(cmd.vx_body_m_s, cmd.vy_body_m_s, follower.yaw_rad))
    assert vd == cmd.vz_ned_m_s


@pytest.mark.parametrize(
    "bad",
    [
        {"kf": (1.0, 0.0, 1.0)},
        {"gain_L": (1.0, 1.0, -1.0)},
        {"boundary_phi": (1.0, 1.0)},
        {"max_speed_m_s": 0.0},
        {"alt_gain_1_s": -1.0},
    ],
)
def test_params_validation(bad) -> None:
    with pytest.raises(ValueError):
        SlidingModeParams(**bad)
