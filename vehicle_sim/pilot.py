"""A pilot over MAVLink: RC_CHANNELS_OVERRIDE and MANUAL_CONTROL as ArduCopter reads them. Pure.

ArduCopter's channel map (RCMAP defaults): RC1 roll, RC2 pitch, RC3 throttle, RC4 yaw; PWM 1100..1900
(RCn_MIN/MAX), centre 1500 (RCn_TRIM). Only the ground station MAV_GCS_SYSID may override
(GCS_MAVLINK::handle_rc_channels_override). A channel value of UINT16_MAX leaves the channel as it
is, 0 releases it. MANUAL_CONTROL becomes the same overrides (handle_manual_control: x pitch
forward +, y roll right +, z throttle 0..1000, r yaw; INT16_MAX: none, pitch reversed as an RC2
stick is). An override not renewed for RC_OVERRIDE_TIME s lapses (RC_Channel::has_override). This
vehicle has no radio: with no override in force there is no pilot input, as with sticks centred
(the radio failsafe is not simulated).

:func:`sticks` turns the channels into stick positions with each channel's dead zone (RC1_DZ 20,
RC2_DZ 20, RC4_DZ 20 µs; the throttle's THR_DZ around mid-stick): roll, pitch, yaw in −1..1 (pitch
+ = stick back = nose up), throttle 0..1.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

from vehicle_sim.params import ParamStore

PWM_MIN, PWM_TRIM, PWM_MAX = 1100, 1500, 1900
DEAD_ZONE_US = (20, 20, 0, 20)          # RC1_DZ, RC2_DZ, (throttle: THR_DZ), RC4_DZ
UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF
N_CHANNELS = 4                          # roll, pitch, throttle, yaw


class RcState(NamedTuple):
    """The override in force per channel (PWM µs, 0: none) and when each was last set (sim s)."""

    pwm: tuple[int, int, int, int] = (0, 0, 0, 0)
    set_s: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)


class Sticks(NamedTuple):
    roll: float        # −1..1, right +
    pitch: float       # −1..1, stick back (nose up) +
    throttle: float    # 0..1
    yaw: float         # −1..1, right +


def override(s: RcState, channels: Sequence[int], now_s: float) -> RcState:
    """RC_CHANNELS_OVERRIDE chan1_raw..chan4_raw (the rest are not mapped to anything here)."""
    pwm, when = list(s.pwm), list(s.set_s)
    for i, v in enumerate(channels[:N_CHANNELS]):
        if v == UINT16_MAX:
            continue
        pwm[i], when[i] = int(v), now_s
    return RcState((pwm[0], pwm[1], pwm[2], pwm[3]), (when[0], when[1], when[2], when[3]))


def manual_control(s: RcState, x: int, y: int, z: int, r: int, now_s: float) -> RcState:
    """MANUAL_CONTROL as the overrides ArduCopter makes of it."""
    span = PWM_MAX - PWM_MIN

    def axis(v: int, sign: int) -> int:
        return UINT16_MAX if v == INT16_MAX else round(PWM_MIN + span * (sign * v + 1000) / 2000.0)

    thr = UINT16_MAX if z == INT16_MAX else round(PWM_MIN + span * z / 1000.0)
    return override(s, (axis(y, 1), axis(x, -1), thr, axis(r, 1)), now_s)


def _centred(pwm: int, dz: int) -> float:
    """A centred channel −1..1 outside its dead zone (0 inside)."""
    off = pwm - PWM_TRIM
    if abs(off) <= dz:
        return 0.0
    span = (PWM_MAX - PWM_TRIM) - dz
    return max(-1.0, min(1.0, (off - dz if off > 0 else off + dz) / span))


def sticks(s: RcState, now_s: float, p: Mapping[str, float]) -> Sticks | None:
    """The pilot's sticks now, None with no override in force (every channel lapsed or released)."""
    timeout = p["RC_OVERRIDE_TIME"]
    live = [v if v > 0 and (timeout < 0 or now_s - t <= timeout) else 0 for v, t in zip(s.pwm, s.set_s, strict=True)]
    if not any(live):
        return None
    roll = _centred(live[0], DEAD_ZONE_US[0]) if live[0] else 0.0
    pitch = _centred(live[1], DEAD_ZONE_US[1]) if live[1] else 0.0
    yaw = _centred(live[3], DEAD_ZONE_US[3]) if live[3] else 0.0
    thr = max(0.0, min(1.0, (live[2] - PWM_MIN) / (PWM_MAX - PWM_MIN))) if live[2] else 0.5
    return Sticks(roll, pitch, thr, yaw)


class Pilot:
    """The pilot input of one vehicle: what its ground station (MAV_GCS_SYSID) sends, on the
    vehicle's clock ``clock()`` (sim s)."""

    def __init__(self, params: ParamStore, clock: Callable[[], float]) -> None:
        self._params, self._clock = params, clock
        self.rc = RcState()

    def rc_override(self, sysid: int, channels: tuple[int, ...]) -> None:
        """RC_CHANNELS_OVERRIDE chan1_raw.. from system ``sysid``."""
        if sysid == int(self._params["MAV_GCS_SYSID"]):
            self.rc = override(self.rc, channels, self._clock())

    def manual_control(self, sysid: int, x: int, y: int, z: int, r: int) -> None:
        """MANUAL_CONTROL from system ``sysid``."""
        if sysid == int(self._params["MAV_GCS_SYSID"]):
            self.rc = manual_control(self.rc, x, y, z, r, self._clock())

    def sticks(self, now_s: float) -> Sticks | None:
        return sticks(self.rc, now_s, self._params.values)


def climb_rate_m_s(throttle: float, p: Mapping[str, float]) -> float:
    """ArduCopter's get_pilot_desired_climb_rate: up/down outside THR_DZ (on the 0..1000 scale)
    around mid-stick, at most PILOT_SPEED_UP / PILOT_SPEED_DN (0: PILOT_SPEED_UP), m/s up +."""
    thr = throttle * 1000.0
    dz = p["THR_DZ"]
    up = p["PILOT_SPEED_UP"] / 100.0
    dn = (p["PILOT_SPEED_DN"] or p["PILOT_SPEED_UP"]) / 100.0
    if thr > 500.0 + dz:
        return up * (thr - 500.0 - dz) / (500.0 - dz)
    if thr < 500.0 - dz:
        return -dn * (500.0 - dz - thr) / (500.0 - dz)
    return 0.0
