"""Pure closed loop on the paper's kinematic model (eqs 15–17): the law reproduces §4.

Followers obey the commanded body velocity and yaw rate exactly (zero-order hold at the
50 Hz control rate, RK4 inside the hold); the leader flies the S-curve reference exactly.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from formation.kinematics import body_to_ned
from formation.metrics import chatter_rms, follower_metrics
from formation.shapes import Offset, ShapeConfig, offsets_for
from formation.sliding_mode import FollowerInput, LawState, LeaderInput, SlidingModeParams, follower_command
from formation.trajectory import SCurve

DT_S = 0.02
PAPER_OFFSETS = (Offset(5.0, 5.0), Offset(-5.0, -5.0))


def _rk4_hold(state: list[float], vx: float, vy: float, vz: float, wz: float, dt: float) -> list[float]:
    def f(s):
        vn, ve = body_to_ned(vx, vy, s[3])
        return (vn, ve, vz, wz)

    k1 = f(state)
    k2 = f([state[i] + 0.5 * dt * k1[i] for i in range(4)])
    k3 = f([state[i] + 0.5 * dt * k2[i] for i in range(4)])
    k4 = f([state[i] + dt * k3[i] for i in range(4)])
    return [state[i] + dt / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(4)]


@functools.cache
def fly(
    switching: str,
    t_start_s: float = 0.0,
    t_end_s: float = 250.0,
    offsets: tuple[Offset, ...] = PAPER_OFFSETS,
    face_leader_yaw: bool = False,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Run the loop; per follower, rows of (ex, ey, eψ, vx_cmd, vy_cmd, ω_cmd, altitude error).

    Followers start at the leader's position, facing north (the paper) or the leader's yaw.
    """
    traj = SCurve()
    params = dataclasses.replace(SlidingModeParams(), switching=switching)
    s0 = traj.sample(t_start_s)
    # Everyone starts where the leader is: 5 m errors per axis for the paper's shape (§4).
    yaw0 = s0.yaw_rad if face_leader_yaw else 0.0
    followers = [[s0.pos_ned_m[0], s0.pos_ned_m[1], s0.pos_ned_m[2], yaw0] for _ in offsets]
    states = [LawState() for _ in offsets]
    n = round((t_end_s - t_start_s) / DT_S)
    t = t_start_s + DT_S * np.arange(n)
    logs = [np.empty((n, 7)) for _ in offsets]
    for k in range(n):
        now = float(t[k])
        ref = traj.sample(now)
        leader = LeaderInput.from_ned(ref.pos_ned_m, ref.vel_ned_m_s, ref.yaw_rad, ref.yaw_rate_rad_s)
        for i, off in enumerate(offsets):
            f = followers[i]
            cmd, states[i] = follower_command(
                states[i], leader, FollowerInput((f[0], f[1], f[2]), f[3]), off, params, now
            )
            logs[i][k] = (
                cmd.ex_m,
                cmd.ey_m,
                cmd.epsi_rad,
                cmd.vx_body_m_s,
                cmd.vy_body_m_s,
                cmd.yaw_rate_rad_s,
                f[2] - ref.pos_ned_m[2] + off.dalt_m,
            )
            followers[i] = _rk4_hold(f, cmd.vx_body_m_s, cmd.vy_body_m_s, cmd.vz_ned_m_s, cmd.yaw_rate_rad_s, DT_S)
    return t, logs


@pytest.mark.parametrize("switching", ["sign", "sat", "tanh"])
def test_paper_scenario_converges_within_5_s_and_stays(switching: str) -> None:
    t, logs = fly(switching)
    for log in logs:
        m = follower_metrics(t, log[:, 0], log[:, 1], log[:, 2], start_s=0.0, threshold_m=0.1, settle_s=5.0)
        assert abs(log[0, 0]) == pytest.approx(5.0) and abs(log[0, 1]) == pytest.approx(5.0)
        assert m.convergence_s is not None and m.convergence_s < 5.0  # and stays below 0.1 m to 250 s
        assert m.max_m < 0.1
        # Paper: eψ within [−0.04, 0.08] rad in the first 5 s, then around zero.
        assert m.yaw_band is not None and m.yaw_band.ok, m.yaw_band
        assert m.yaw_max_abs_rad < 0.02
        assert np.abs(log[t > 20.0, 6]).max() < 0.05  # vertical channel holds altitude


def test_sign_chatters_and_the_boundary_layer_does_not() -> None:
    chatter = {}
    for kind in ("sign", "sat", "tanh"):
        t, logs = fly(kind)
        chatter[kind] = chatter_rms(t, logs[0][:, 3:5], from_s=5.0)
    assert chatter["sign"] > 100.0 * max(chatter["sat"], chatter["tanh"])
    assert chatter["sat"] < 0.5 and chatter["tanh"] < 0.5  # m/s²: smooth commands


@pytest.mark.parametrize(("kind", "n"), [("paper", 2), ("v", 4), ("diamond", 3)])
def test_formation_started_mid_s_curve_converges(kind: str, n: int) -> None:
    # Start in the middle of the S, where the leader turns; one law serves every follower.
    offsets = tuple(offsets_for(ShapeConfig(kind=kind), n))
    start = 130.0
    t, logs = fly("sat", t_start_s=start, t_end_s=start + 20.0, offsets=offsets, face_leader_yaw=True)
    for log in logs:
        # 5 s for the paper's 5 m per axis; outer slots start further away (speed limit).
        bound_s = 5.0 if math.hypot(log[0, 0], log[0, 1]) < 7.1 else 8.0
        m = follower_metrics(t, log[:, 0], log[:, 1], log[:, 2], start_s=start, settle_s=bound_s)
        assert m.convergence_s is not None and m.convergence_s < bound_s
        assert m.max_m < 0.1 and m.yaw_max_abs_rad < 0.01


def test_large_initial_yaw_error_converges_through_the_yaw_rate_limit() -> None:
    # Mid-S the leader heads ≈ −130°; followers facing north start with eψ ≈ 2.3 rad.
    start = 130.0
    t, logs = fly("sat", t_start_s=start, t_end_s=start + 30.0)
    for log in logs:
        assert abs(log[0, 2]) > 2.0
        m = follower_metrics(t, log[:, 0], log[:, 1], log[:, 2], start_s=start, settle_s=8.0)
        assert m.convergence_s is not None and m.convergence_s < 8.0
        assert m.max_m < 0.1 and m.yaw_max_abs_rad < 0.01


def test_errors_really_start_large() -> None:
    # Guard for the tests above: the loop starts away from the slots and the law works.
    _, logs = fly("sat")
    e0 = math.hypot(logs[0][0, 0], logs[0][0, 1])
    assert e0 == pytest.approx(5.0 * math.sqrt(2.0))
    assert math.hypot(logs[0][-1, 0], logs[0][-1, 1]) < 0.01
