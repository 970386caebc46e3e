"""SET_POSITION_TARGET_LOCAL_NED decoding, every frame and the masks ArduCopter accepts."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.setpoint import GuidedCommand, Stop, YawMode, decode_local_ned

LOCAL, OFFSET, BODY, BODY_OFFSET = (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED,
                                    mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED)
HERE = (10.0, 20.0, -5.0)
YAW = math.pi / 2  # facing east
POS, VEL, ACC = (1.0, 2.0, -3.0), (3.0, 1.0, -0.5), (0.2, 0.1, 0.0)


def dec(frame, mask, yaw=0.3, yaw_rate=0.4, pos=POS, vel=VEL, acc=ACC):
    return decode_local_ned(frame, mask, pos, vel, acc, yaw, yaw_rate, HERE, YAW)


@pytest.mark.parametrize("frame", [LOCAL, OFFSET])
def test_velocity_yaw_rate_1479_ned_frames(frame):
    c = dec(frame, 1479)
    assert isinstance(c, GuidedCommand)
    assert c.pos_ned_m is None and c.vel_ned_m_s == VEL and c.acc_ned_m_s2 == (0.0, 0.0, 0.0)
    assert c.yaw.mode is YawMode.RATE and c.yaw.value == 0.4


@pytest.mark.parametrize("frame", [BODY, BODY_OFFSET])
def test_body_frames_rotate_by_heading_only(frame):
    c = dec(frame, 1479)
    # Facing east: forward 3 → east 3, right 1 → south 1; z unchanged.
    assert c.vel_ned_m_s == pytest.approx((-1.0, 3.0, -0.5))


def test_velocity_plus_yaw_2503_and_body_relative_yaw():
    assert dec(LOCAL, 2503).yaw.mode is YawMode.ANGLE and dec(LOCAL, 2503).yaw.value == 0.3
    assert dec(BODY, 2503).yaw.value == pytest.approx(YAW + 0.3)


def test_velocity_only_3527_yaw_default():
    c = dec(LOCAL, 3527)
    assert c.vel_ned_m_s == VEL and c.yaw.mode is YawMode.DEFAULT


def test_position_only_3576_all_frames():
    assert dec(LOCAL, 3576).pos_ned_m == POS
    assert dec(LOCAL, 3576).vel_ned_m_s is None
    assert dec(OFFSET, 3576).pos_ned_m == pytest.approx((11.0, 22.0, -8.0))
    # Body: forward 1 → east, right 2 → south, about the current position.
    assert dec(BODY, 3576).pos_ned_m == pytest.approx((10.0 - 2.0, 20.0 + 1.0, -8.0))
    assert dec(BODY_OFFSET, 3576).pos_ned_m == pytest.approx((8.0, 21.0, -8.0))
    assert dec(LOCAL, 3576).yaw.mode is YawMode.DEFAULT  # 3576 = 0x0DF8 ignores yaw and rate


def test_position_velocity_3520_and_with_accel_3072():
    c = dec(LOCAL, 3520)
    assert c.pos_ned_m == POS and c.vel_ned_m_s == VEL and c.acc_ned_m_s2 == (0.0, 0.0, 0.0)
    c = dec(LOCAL, 3072)
    assert c.acc_ned_m_s2 == ACC


def test_acceleration_only_3135():
    c = dec(LOCAL, 3135)
    assert c.pos_ned_m is None and c.vel_ned_m_s is None and c.acc_ned_m_s2 == ACC


@pytest.mark.parametrize("frame", [0, 3, 5, 6, 11, 12, 21])
def test_other_frames_stop(frame):
    assert isinstance(dec(frame, 1479), Stop)


def test_yaw_rate_alone_and_force_set_accel_stop():
    assert isinstance(dec(LOCAL, 1535), Stop)   # the wiki lists it; the handler rejects it
    assert isinstance(dec(LOCAL, 3135 | 512), Stop)


@pytest.mark.parametrize("bad", [math.nan, math.inf, 1000.5, -2000.0])
def test_nan_or_absurd_velocity_stops(bad):
    assert isinstance(dec(LOCAL, 1479, vel=(bad, 0.0, 0.0)), Stop)
    assert isinstance(dec(LOCAL, 1479, vel=(0.0, 0.0, bad)), Stop)


def test_nan_yaw_rate_or_position_stop():
    assert isinstance(dec(LOCAL, 1479, yaw_rate=math.nan), Stop)
    assert isinstance(dec(LOCAL, 3576, pos=(math.nan, 0.0, 0.0)), Stop)
    # An ignored field may hold anything: MAVSDK-style NaN in ignored position is fine.
    assert isinstance(dec(LOCAL, 1479, pos=(math.nan, math.nan, math.nan)), GuidedCommand)


def test_partial_group_bits_ignore_the_whole_group():
    # ArduCopter tests bits by group: ignoring only X ignores the position.
    c = dec(LOCAL, mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE | 3520 & ~7)
    assert c.pos_ned_m is None and c.vel_ned_m_s == VEL
