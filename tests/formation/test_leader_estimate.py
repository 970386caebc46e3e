"""The external leader's estimator (formation.leader_estimate): analytic motions, noisy samples."""

from __future__ import annotations

import math
import random

import pytest

from formation.leader_estimate import EstimatorParams, Sample, VehicleClock, at, update

PRM = EstimatorParams()


def _motion(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]:
    """A leader turning on a circle of 20 m at 4 m/s and climbing with 0.2 m/s² (NED)."""
    w, r = 0.2, 20.0
    pos = (r * math.sin(w * t), r * (1.0 - math.cos(w * t)), -10.0 - 0.1 * t * t)
    vel = (r * w * math.cos(w * t), r * w * math.sin(w * t), -0.2 * t)
    acc = (-r * w * w * math.sin(w * t), r * w * w * math.cos(w * t), -0.2)
    return pos, vel, acc


def _samples(n: int, rate_hz: float, noise: float, seed: int = 1) -> list[Sample]:
    rng = random.Random(seed)
    out = []
    for k in range(n):
        t = k / rate_hz + rng.uniform(-0.002, 0.002)   # the vehicle's clock: ms-stamped, not perfectly periodic
        pos, vel, _ = _motion(t)
        yaw = math.atan2(vel[1], vel[0])
        out.append(Sample(t, tuple(p + rng.gauss(0, noise) for p in pos), tuple(v + rng.gauss(0, noise) for v in vel),
                          yaw + rng.gauss(0, 0.005), 0.2 + rng.gauss(0, 0.01)))
    return out


def _run(samples: list[Sample]):
    st = None
    for s in samples:
        st = update(st, s, PRM)
    assert st is not None
    return st


def test_tracks_position_velocity_acceleration_and_predicts_ahead() -> None:
    """20 s at 10 Hz, 3 cm / 3 cm/s noise; from 5 s on, the estimate a link's latency (0.25 s)
    ahead of each sample: the acceleration (0.8 m/s² centripetal, 0.2 climb) is found without
    ever being measured (holding zero would be 0.82 m/s² RMS off)."""
    st = None
    acc_err, pos_err = [], []
    for k, s in enumerate(_samples(200, 10.0, 0.03)):
        st = update(st, s, PRM)
        if k >= 50:
            est = at(st, st.t_s + 0.25)
            pos, _vel, acc = _motion(est.t_s)
            acc_err.append(math.dist(est.acc_ned_m_s2, acc))
            pos_err.append(math.dist(est.pos_ned_m, pos))
    assert _rms(acc_err) < 0.3
    assert _rms(pos_err) < 0.04
    assert st is not None
    t_ahead = st.t_s + 0.25
    est = at(st, t_ahead)
    _pos, vel, _acc = _motion(t_ahead)
    assert math.dist(est.vel_ned_m_s, vel) < 0.15
    assert est.yaw_rate_rad_s == pytest.approx(0.2, abs=0.02)
    assert abs(math.remainder(est.yaw_rad - math.atan2(vel[1], vel[0]), math.tau)) < 0.02
    assert est.age_s == pytest.approx(0.25)


def _rms(xs: list[float]) -> float:
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def test_prediction_beats_holding_the_last_sample() -> None:
    st = _run(_samples(100, 4.0, 0.0))           # ArduPilot FOLLOW's complaint: 4 Hz, no acceleration
    t = st.t_s + 0.25
    est = at(st, t)
    pos, _, _ = _motion(t)
    last = _motion(st.t_s)[0]
    assert math.dist(est.pos_ned_m, pos) < 0.2 * math.dist(last, pos)


def test_receive_times_do_not_matter_and_stale_samples_are_dropped() -> None:
    samples = _samples(60, 10.0, 0.02)
    a = _run(samples)
    shuffled = list(samples)
    for i in range(0, len(shuffled) - 1, 7):      # pairs delivered late, after the next one
        shuffled[i], shuffled[i + 1] = shuffled[i + 1], shuffled[i]
    b = _run([*shuffled, samples[-1], samples[10]])   # a duplicate and a very late one: dropped
    assert b.samples < a.samples
    ea, eb = at(a, a.t_s + 0.1), at(b, b.t_s + 0.1)
    assert math.dist(ea.pos_ned_m, eb.pos_ned_m) < 0.05


def test_yaw_across_pi_and_restart_after_a_gap() -> None:
    st = None
    for k in range(50):                          # turning right through ±π at 0.5 rad/s
        yaw = math.remainder(3.0 + 0.5 * k * 0.1, math.tau)
        st = update(st, Sample(k * 0.1, (0.0, 0.0, -5.0), (0.0, 0.0, 0.0), yaw, 0.5), PRM)
    assert st is not None
    assert st.heading.rate == pytest.approx(0.5, abs=0.01)
    assert abs(math.remainder(st.heading.yaw - (3.0 + 0.5 * 4.9), math.tau)) < 0.01
    later = update(st, Sample(st.t_s + 5.0, (10.0, 0.0, -5.0), (1.0, 0.0, 0.0), 0.0, 0.0), PRM)
    assert later.samples == 1 and later.axes[0].x == (10.0, 1.0, 0.0)    # after a 5 s silence: afresh


def test_vehicle_clock_from_the_fastest_transit() -> None:
    rng = random.Random(3)
    clock = VehicleClock()
    assert clock.vehicle_time(100.0) is None
    for k in range(100):                          # vehicle clock = station clock − 1000 s; transit 5..40 ms
        t = 0.05 * k
        clock = clock.observe(t, t + 1000.0 + rng.uniform(0.005, 0.040))
    assert clock.offset_s == pytest.approx(1000.005, abs=0.003)
    assert clock.vehicle_time(1010.0) == pytest.approx(10.0, abs=0.01)
    rebooted = clock.observe(0.1, 2000.0)         # the vehicle's clock started again
    assert rebooted.offset_s == pytest.approx(1999.9)


def test_on_a_vehicle_sim_leader_flying_the_square_in_auto() -> None:
    """The leader's own telemetry (GLOBAL_POSITION_INT's resolution, 10 Hz, its boot clock) while
    it flies the 40 m square in AUTO: 0.2 s ahead, the estimate is nearer where the leader then
    is than carrying the last sample forward by its velocity (what latency compensation did)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from tests.support import missions
    from tests.support.vsim_wire import airborne
    from vehicle_sim.modes import Mode

    sim, gcs = airborne(10.0)
    assert missions.upload(gcs.send, missions.square(sim.vehicle.home, takeoff=False)) == \
        mavlink2.MAV_MISSION_ACCEPTED
    assert gcs.set_mode(Mode.AUTO) == mavlink2.MAV_RESULT_ACCEPTED
    samples, truth = [], []                      # 10 Hz telemetry
    for _ in range(550):
        sim.run(0.1)
        t = sim.vehicle.telemetry()
        pos = tuple(round(x, 2) for x in t.pos_ned_m)      # ~1 cm (1e-7 deg), mm altitude
        vel = tuple(round(v, 2) for v in t.vel_ned_m_s)    # cm/s
        samples.append(Sample(t.time_boot_ms / 1000.0, pos, vel, t.attitude_rad[2], t.rates_rad_s[2]))
        truth.append(t.pos_ned_m)
    st = None
    kf, cv = [], []
    lag, dt = 2, 0.2                             # where it is two samples (0.2 s) later
    for k, s in enumerate(samples[:-lag]):
        st = update(st, s, PRM)
        later = truth[k + lag]
        kf.append(math.dist(at(st, s.t_s + dt).pos_ned_m, later))
        cv.append(math.dist(tuple(p + v * dt for p, v in zip(s.pos_ned_m, s.vel_ned_m_s, strict=True)), later))
    assert _rms(kf) < 0.5 * _rms(cv)             # the corners: acceleration the velocity alone misses (8 vs 24 mm)
    assert _rms(kf) < 0.02, (_rms(kf), _rms(cv))
