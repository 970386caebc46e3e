"""The state of a leader the ground station does not command, estimated from its telemetry. Pure.

A leader flown by its own AUTO mission, by a pilot or by another ground station reports where it
is (GLOBAL_POSITION_INT / LOCAL_POSITION_NED: position and velocity; ATTITUDE: yaw and yaw rate),
stamped with its own clock (``time_boot_ms``). The law wants its position, velocity, acceleration,
yaw and yaw rate *now* — at the instant the followers' setpoints will act — so the samples are
filtered on the vehicle's clock, never on when they were received (receive jitter is not motion),
and the estimate is carried forward to the time asked for.

- Translation: per NED axis a constant-acceleration Kalman filter, state (position, velocity,
  acceleration), measured position and velocity; the acceleration is driven by white jerk of
  spectral density ``jerk_psd`` (m²/s⁵). GLOBAL_POSITION_INT carries no acceleration: this is
  where it comes from.
- Heading: a constant-rate filter, state (yaw, yaw rate), both measured (yaw innovations wrapped).
- A sample not newer on the vehicle's clock than the last one (a duplicate, a late datagram) is
  dropped; one ``reboot_s`` older (the vehicle's clock restarted) or after a gap of ``max_gap_s``
  starts afresh.

:func:`update` folds one sample in; :func:`at` is the estimate at a vehicle time (ahead of the
last sample: predicted by the filter's model). :class:`VehicleClock` maps the vehicle's clock to
the station's from the samples' own arrival (the smallest transit seen, as TIMESYNC-less ground
stations do): ``station_s - offset`` is "now" on the vehicle's clock. Units: m, m/s, m/s², rad,
rad/s, s; frames NED about the leader's home.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

Vec3 = tuple[float, float, float]
Mat3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


@dataclass(frozen=True, slots=True)
class EstimatorParams:
    jerk_psd: float = 1.0          # m²/s⁵: how fast the leader's acceleration may change
    pos_sigma_m: float = 0.05      # the reported position's noise, per axis
    vel_sigma_m_s: float = 0.05    # the reported velocity's noise, per axis
    yaw_accel_psd: float = 1.0     # rad²/s³: how fast its yaw rate may change
    yaw_sigma_rad: float = 0.01
    yaw_rate_sigma_rad_s: float = 0.02
    max_gap_s: float = 2.0         # a longer silence (vehicle clock) starts the filter afresh
    reboot_s: float = 20.0         # a sample this much older than the last: the vehicle's clock restarted


class Sample(NamedTuple):
    """One telemetry report of the leader (vehicle clock ``t_s``; NED; yaw from north)."""

    t_s: float
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    yaw_rad: float
    yaw_rate_rad_s: float


class Axis(NamedTuple):
    x: Vec3        # position, velocity, acceleration
    p: Mat3        # covariance


class Heading(NamedTuple):
    yaw: float
    rate: float
    p: tuple[float, float, float]   # covariance (yy, yr, rr)


class EstimatorState(NamedTuple):
    t_s: float                     # vehicle time of the last sample folded in
    axes: tuple[Axis, Axis, Axis]  # N, E, D
    heading: Heading
    samples: int = 1


class LeaderEstimate(NamedTuple):
    """The estimate at vehicle time ``t_s``; ``age_s``: how far ahead of the last sample."""

    t_s: float
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    acc_ned_m_s2: Vec3
    yaw_rad: float
    yaw_rate_rad_s: float
    age_s: float


def start(s: Sample, prm: EstimatorParams) -> EstimatorState:
    """A fresh filter at the sample (acceleration unknown: zero with a wide variance)."""
    pv, vv, av = prm.pos_sigma_m ** 2, prm.vel_sigma_m_s ** 2, 25.0
    p0: Mat3 = ((pv, 0.0, 0.0), (0.0, vv, 0.0), (0.0, 0.0, av))
    axes = tuple(Axis((s.pos_ned_m[i], s.vel_ned_m_s[i], 0.0), p0) for i in range(3))
    heading = Heading(s.yaw_rad, s.yaw_rate_rad_s, (prm.yaw_sigma_rad ** 2, 0.0, prm.yaw_rate_sigma_rad_s ** 2))
    return EstimatorState(s.t_s, (axes[0], axes[1], axes[2]), heading)


def update(st: EstimatorState | None, s: Sample, prm: EstimatorParams) -> EstimatorState:
    """Fold in one sample (see module docstring for the dropped and restarting cases)."""
    if st is None or s.t_s - st.t_s > prm.max_gap_s or s.t_s < st.t_s - prm.reboot_s:
        return start(s, prm)
    dt = s.t_s - st.t_s
    if dt <= 0.0:
        return st
    axes = tuple(_axis_update(_axis_predict(a, dt, prm.jerk_psd), s.pos_ned_m[i], s.vel_ned_m_s[i], prm)
                 for i, a in enumerate(st.axes))
    heading = _heading_update(_heading_predict(st.heading, dt, prm.yaw_accel_psd), s.yaw_rad, s.yaw_rate_rad_s, prm)
    return EstimatorState(s.t_s, (axes[0], axes[1], axes[2]), heading, st.samples + 1)


def at(st: EstimatorState, t_s: float) -> LeaderEstimate:
    """The estimate at vehicle time ``t_s`` (the last sample's if ``t_s`` is earlier)."""
    dt = max(0.0, t_s - st.t_s)
    pos, vel, acc = [], [], []
    for a in st.axes:
        p, v, ac = a.x
        pos.append(p + v * dt + 0.5 * ac * dt * dt)
        vel.append(v + ac * dt)
        acc.append(ac)
    h = st.heading
    yaw = math.remainder(h.yaw + h.rate * dt, math.tau)
    return LeaderEstimate(st.t_s + dt, (pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2]), (acc[0], acc[1], acc[2]),
                          yaw, h.rate, dt)


# ---------------------------------------------------------------------------- the filters
def _axis_predict(a: Axis, dt: float, q: float) -> Axis:
    p, v, ac = a.x
    x = (p + v * dt + 0.5 * ac * dt * dt, v + ac * dt, ac)
    f = ((1.0, dt, 0.5 * dt * dt), (0.0, 1.0, dt), (0.0, 0.0, 1.0))
    fp = _mul(f, a.p)
    pp = _mul_t(fp, f)
    d2, d3, d4, d5 = dt * dt, dt ** 3, dt ** 4, dt ** 5
    qm = ((d5 / 20.0, d4 / 8.0, d3 / 6.0), (d4 / 8.0, d3 / 3.0, d2 / 2.0), (d3 / 6.0, d2 / 2.0, dt))
    pq = tuple(tuple(pp[i][j] + q * qm[i][j] for j in range(3)) for i in range(3))
    return Axis(x, pq)  # type: ignore[arg-type]


def _axis_update(a: Axis, z_pos: float, z_vel: float, prm: EstimatorParams) -> Axis:
    """Measurement (position, velocity): H = [[1,0,0],[0,1,0]]."""
    (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = a.p
    s00, s01, s10, s11 = p00 + prm.pos_sigma_m ** 2, p01, p10, p11 + prm.vel_sigma_m_s ** 2
    det = s00 * s11 - s01 * s10
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    # K = P Hᵀ S⁻¹ (3×2): P Hᵀ is P's first two columns.
    k = tuple((r0 * i00 + r1 * i10, r0 * i01 + r1 * i11) for r0, r1 in ((p00, p01), (p10, p11), (p20, p21)))
    y0, y1 = z_pos - a.x[0], z_vel - a.x[1]
    x = tuple(a.x[i] + k[i][0] * y0 + k[i][1] * y1 for i in range(3))
    # P = (I − K H) P
    rows = ((p00, p01, p02), (p10, p11, p12), (p20, p21, p22))
    pn = tuple(tuple(rows[i][j] - k[i][0] * rows[0][j] - k[i][1] * rows[1][j] for j in range(3)) for i in range(3))
    return Axis(x, pn)  # type: ignore[arg-type]


def _heading_predict(h: Heading, dt: float, q: float) -> Heading:
    yy, yr, rr = h.p
    # F = [[1, dt], [0, 1]]; Q = q [[dt³/3, dt²/2], [dt²/2, dt]]
    nyy = yy + 2.0 * dt * yr + dt * dt * rr + q * dt ** 3 / 3.0
    nyr = yr + dt * rr + q * dt * dt / 2.0
    nrr = rr + q * dt
    return Heading(h.yaw + h.rate * dt, h.rate, (nyy, nyr, nrr))


def _heading_update(h: Heading, z_yaw: float, z_rate: float, prm: EstimatorParams) -> Heading:
    yy, yr, rr = h.p
    s00, s01, s11 = yy + prm.yaw_sigma_rad ** 2, yr, rr + prm.yaw_rate_sigma_rad_s ** 2
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    k0 = (yy * i00 + yr * i01, yy * i01 + yr * i11)
    k1 = (yr * i00 + rr * i01, yr * i01 + rr * i11)
    e0 = math.remainder(z_yaw - h.yaw, math.tau)   # across ±π
    e1 = z_rate - h.rate
    yaw = math.remainder(h.yaw + k0[0] * e0 + k0[1] * e1, math.tau)
    rate = h.rate + k1[0] * e0 + k1[1] * e1
    nyy = yy - k0[0] * yy - k0[1] * yr
    nyr = yr - k0[0] * yr - k0[1] * rr
    nrr = rr - k1[0] * yr - k1[1] * rr
    return Heading(yaw, rate, (nyy, nyr, nrr))


def _mul(a: Mat3, b: Mat3) -> Mat3:
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3))  # type: ignore[return-value]


def _mul_t(a: Mat3, b: Mat3) -> Mat3:
    """a · bᵀ."""
    return tuple(tuple(sum(a[i][k] * b[j][k] for k in range(3)) for j in range(3)) for i in range(3))  # type: ignore[return-value]


# ---------------------------------------------------------------------------- the vehicle's clock
class VehicleClock(NamedTuple):
    """station time − vehicle time, from the fastest transit seen (s); None: no sample yet.

    Each sample arrives at ``rx_s`` (station clock) some transit after ``t_s`` (vehicle clock):
    rx − t = offset + transit ≥ offset, so the smallest rx − t seen is the offset plus the
    smallest transit. A clock that drifts is followed by forgetting slowly (``drift_s_per_s``)."""

    offset_s: float | None = None
    last_rx_s: float = 0.0

    def observe(self, t_s: float, rx_s: float, drift_s_per_s: float = 1e-4) -> VehicleClock:
        d = rx_s - t_s
        if self.offset_s is None or abs(d - self.offset_s) > 5.0:   # first sample, or the vehicle rebooted
            return VehicleClock(d, rx_s)
        aged = self.offset_s + drift_s_per_s * max(0.0, rx_s - self.last_rx_s)
        return VehicleClock(min(aged, d), rx_s)

    def vehicle_time(self, station_s: float) -> float | None:
        """``station_s`` on the vehicle's clock (None before the first sample)."""
        return None if self.offset_s is None else station_s - self.offset_s
