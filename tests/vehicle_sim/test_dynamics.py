"""Analytic checks of the airframe model: mixer, hover, torque-free rotation, ground."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehicle_sim.dynamics import RigidBodyState, at_rest, euler_to_quat, quat_to_euler, step
from vehicle_sim.frame import GRAVITY_M_S2, FrameParams
from vehicle_sim.mixer import limited, mix, mixer_constants, rotors_from_wrench, wrench_from_rotors

FRAME = FrameParams()
DT = 1.0 / 400.0


def test_hover_thrust_equals_weight():
    w = FRAME.hover_rotor_rad_s
    thrust, tx, ty, tz = wrench_from_rotors((w, w, w, w), FRAME)
    assert thrust == pytest.approx(FRAME.mass_kg * GRAVITY_M_S2, rel=1e-12)
    assert (tx, ty, tz) == (0.0, 0.0, 0.0)
    # Airborne at hover speed, the vehicle neither climbs nor sinks.
    s = RigidBodyState(d_m=-10.0, rotor_rad_s=(w, w, w, w), on_ground=False)
    for _ in range(4000):
        s = step(s, (w, w, w, w), FRAME, (0.0, 0.0, 0.0), DT)
    assert s.d_m == pytest.approx(-10.0, abs=1e-9)
    assert abs(s.vn_m_s) + abs(s.ve_m_s) + abs(s.vd_m_s) < 1e-9


@given(thrust=st.floats(4.0, 9.0), tx=st.floats(-0.15, 0.15), ty=st.floats(-0.15, 0.15),
       tz=st.floats(-0.02, 0.02))
def test_mixer_round_trip_inside_limits(thrust, tx, ty, tz):
    rotors = rotors_from_wrench(thrust, tx, ty, tz, FRAME)
    back = wrench_from_rotors(rotors, FRAME)
    assert back == pytest.approx((thrust, tx, ty, tz), rel=1e-9, abs=1e-9)


def test_mixer_saturation_keeps_roll_pitch_first():
    # Far more thrust and yaw than possible: roll torque is still delivered exactly, and some
    # yaw (the headroom) survives.
    rotors = rotors_from_wrench(100.0, 0.2, 0.0, 1.0, FRAME)
    assert all(FRAME.rotor_min_rad_s - 1e-9 <= w <= FRAME.rotor_max_rad_s + 1e-9 for w in rotors)
    thrust, tx, ty, tz = wrench_from_rotors(rotors, FRAME)
    assert tx == pytest.approx(0.2, rel=1e-9)
    assert ty == pytest.approx(0.0, abs=1e-9)
    assert 0.0 < tz < 1.0
    assert thrust < 100.0


def test_torque_free_rotation_conserves_angular_momentum():
    # Motors off in free fall (no ground contact: high up), tumbling about all three axes.
    s = RigidBodyState(d_m=-1e6, p_rad_s=1.0, q_rad_s=-0.5, r_rad_s=2.0, on_ground=False)
    frame = FrameParams(drag_xy_n_s_m=0.0, drag_z_n_s_m=0.0)

    def h_ned(st_):
        hb = (frame.ixx_kg_m2 * st_.p_rad_s, frame.iyy_kg_m2 * st_.q_rad_s, frame.izz_kg_m2 * st_.r_rad_s)
        qw, qx, qy, qz = st_.qw, st_.qx, st_.qy, st_.qz
        rot = ((1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)),
               (2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)),
               (2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)))
        return [sum(rot[i][j] * hb[j] for j in range(3)) for i in range(3)]

    h0 = h_ned(s)
    dt = 1e-4
    for _ in range(20000):  # 2 s
        s = step(s, (0.0, 0.0, 0.0, 0.0), frame, (0.0, 0.0, 0.0), dt)
    h1 = h_ned(s)
    norm0 = math.sqrt(sum(x * x for x in h0))
    assert max(abs(a - b) for a, b in zip(h0, h1, strict=True)) < 5e-3 * norm0
    # The body rates really changed (gyroscopic coupling), so the test is not trivial.
    assert abs(s.r_rad_s - 2.0) > 1e-3 or abs(s.p_rad_s - 1.0) > 1e-3


def test_ground_contact_rests_and_does_not_sink():
    s = at_rest(yaw_rad=0.7)
    idle = FRAME.rotor_min_rad_s
    for _ in range(800):
        s = step(s, (idle,) * 4, FRAME, (3.0, 0.0, 0.0), DT)
    assert s.on_ground and s.d_m == 0.0 and s.vn_m_s == 0.0
    assert quat_to_euler(s.qw, s.qx, s.qy, s.qz)[2] == pytest.approx(0.7)
    # Falling onto the ground from 1 m: stops at d = 0 and rests.
    s = RigidBodyState(d_m=-1.0, on_ground=False)
    for _ in range(800):
        s = step(s, (0.0,) * 4, FRAME, (0.0, 0.0, 0.0), DT)
    assert s.d_m == 0.0 and s.on_ground


def test_full_thrust_lifts_off():
    s = at_rest()
    w = FRAME.rotor_max_rad_s
    for _ in range(400):
        s = step(s, (w,) * 4, FRAME, (0.0, 0.0, 0.0), DT)
    assert not s.on_ground and s.d_m < -1.0


@given(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-3.1, 3.1))
def test_euler_quaternion_round_trip(roll, pitch, yaw):
    assert quat_to_euler(*euler_to_quat(roll, pitch, yaw)) == pytest.approx((roll, pitch, yaw), abs=1e-9)


def test_pitch_nose_down_accelerates_forward():
    w = FRAME.hover_rotor_rad_s
    qw, qx, qy, qz = euler_to_quat(0.0, -0.1, 0.0)
    s = RigidBodyState(d_m=-10.0, qw=qw, qx=qx, qy=qy, qz=qz, rotor_rad_s=(w,) * 4, on_ground=False)
    s = step(s, (w,) * 4, FRAME, (0.0, 0.0, 0.0), DT)
    assert s.vn_m_s > 0.0 and abs(s.ve_m_s) < 1e-12


def test_mixer_yaw_saturation_keeps_collective():
    # A yaw demand far beyond authority at hover thrust must not change the total thrust.
    hover = FRAME.mass_kg * GRAVITY_M_S2
    for tz in (-1.0, 1.0):
        thrust, tx, ty, yaw = wrench_from_rotors(rotors_from_wrench(hover, 0.05, -0.05, tz, FRAME), FRAME)
        assert thrust == pytest.approx(hover, rel=1e-9)
        assert (tx, ty) == pytest.approx((0.05, -0.05), rel=1e-9)
        assert yaw * tz > 0.0


@given(thrust=st.floats(0.0, 16.0), tx=st.floats(-0.5, 0.5), ty=st.floats(-0.5, 0.5), tz=st.floats(-0.1, 0.1))
def test_mixer_shortcut_is_the_limited_map_when_nothing_saturates(thrust, tx, ty, tz):
    # mix() skips the limit computation when every rotor is inside its range and the yaw inside
    # its headroom; the full limited map must then give the same rotor speeds.
    c = mixer_constants(FRAME)
    rotors = mix(thrust, tx, ty, tz, c)
    full = limited(tx * c.inv_lk, ty * c.inv_lk, thrust * c.half_inv_k, tz * c.half_inv_d, c)
    assert rotors == pytest.approx(full, rel=1e-12, abs=1e-9)
