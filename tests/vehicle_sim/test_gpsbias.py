"""The GPS bias model (vehicle_sim.gpsbias) and what the vehicle makes of it: seeded, reproducible,
off by default, and applied to everything the vehicle reports about its position."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from vehicle_sim import geodesy, gpsbias
from vehicle_sim.messages import BUILDERS, Context
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.telemetry import Home
from vehicle_sim.vehicle import Vehicle

HOME = Home()
M = BUILDERS


def _params(**values: float) -> dict[str, float]:
    p = dict(ParamStore().values)
    p.update(values)
    return p


def _series(p: dict[str, float], seed: str, seconds: float) -> np.ndarray:
    rng, s, out = random.Random(seed), gpsbias.GpsBias(), []
    for k in range(round(seconds * gpsbias.GPS_HZ)):
        s = gpsbias.step(s, p, rng, k / gpsbias.GPS_HZ)
        out.append(s.wander)
    return np.asarray(out)


def test_gauss_markov_wander_has_its_sigma_and_time_constant() -> None:
    p = _params(SIM_GPS_BIAS_H=1.0, SIM_GPS_BIAS_V=2.0, SIM_GPS_BIAS_T=10.0)
    w = _series(p, "a", 20_000.0)   # 2000 time constants
    assert np.std(w[:, 0]) == pytest.approx(1.0, rel=0.08) and np.std(w[:, 1]) == pytest.approx(1.0, rel=0.08)
    assert np.std(w[:, 2]) == pytest.approx(2.0, rel=0.08)
    lag = round(10.0 * gpsbias.GPS_HZ)   # one time constant: correlation e^-1
    for axis in range(3):
        x = w[:, axis]
        r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
        assert r == pytest.approx(math.exp(-1.0), abs=0.06)
    assert abs(np.mean(w[:, 2])) < 0.3   # zero mean


def test_seeded_and_reproducible_and_each_vehicle_its_own() -> None:
    p = _params(SIM_GPS_BIAS_H=1.0, SIM_GPS_BIAS_V=2.0)
    a, b, c = _series(p, "0:2:gps", 60.0), _series(p, "0:2:gps", 60.0), _series(p, "0:3:gps", 60.0)
    assert np.array_equal(a, b) and not np.allclose(a, c)


def test_off_by_default_nothing_drawn_nothing_moved() -> None:
    v = Vehicle(2, HOME)
    v.run(5.0)
    assert not gpsbias.enabled(v.params.values)
    assert v.gps_bias_ned_m is gpsbias.ZERO and v.home is v.true_home and v.home_offset_ned_m == (0.0, 0.0, 0.0)
    t = v.telemetry()
    assert (t.lat_deg, t.lon_deg, t.alt_msl_m) == pytest.approx((HOME.lat_deg, HOME.lon_deg, HOME.alt_msl_m))


def test_arducopter_glitch_offsets_are_degrees_and_metres() -> None:
    # SIM_GPS1_GLTCH_X/Y are added to latitude/longitude in degrees (ArduPilot's SIM_GPS.cpp), Z and
    # ALT_OFS to the altitude in metres.
    p = _params(SIM_GPS1_GLTCH_X=1e-5, SIM_GPS1_GLTCH_Y=-2e-5, SIM_GPS1_GLTCH_Z=0.5, SIM_GPS1_ALT_OFS=1.5)
    n, e, d = gpsbias.constant_ned_m(p, HOME)
    assert n == pytest.approx(1.109, abs=0.01) and e == pytest.approx(-1.81, abs=0.02) and d == pytest.approx(-2.0)


def _biased_vehicle(**values: float) -> Vehicle:
    store = ParamStore()
    for name, value in values.items():
        store.force(name, value)
    return Vehicle(2, HOME, store, seed=1)


def _fields(v: Vehicle, msg_id: int) -> object:
    return BUILDERS[msg_id](v.telemetry(), Context(v.sysid, v.time_s, v.params, None))


def test_every_position_report_carries_the_bias_and_sim_state_the_truth() -> None:
    dn = 1.0 / 111_000.0   # ~1 m north in degrees
    v = _biased_vehicle(SIM_GPS1_GLTCH_X=dn, SIM_GPS1_ALT_OFS=2.0)
    v.run(3.0)   # past the EKF origin and the position estimate
    b = v.home_offset_ned_m
    assert b == pytest.approx((1.0, 0.0, -2.0), abs=0.02)
    # Home (HOME_POSITION, GPS_GLOBAL_ORIGIN) is where the GPS put the vehicle when the origin was set.
    hp = _fields(v, 242)
    home = (HOME.lat_deg + dn, HOME.alt_msl_m + 2.0)
    assert (hp.latitude / 1e7, hp.altitude / 1000.0) == pytest.approx(home, abs=1e-6)
    gpi, raw = _fields(v, 33), _fields(v, 24)
    for m in (gpi, raw):
        assert m.lat / 1e7 == pytest.approx(HOME.lat_deg + dn, abs=2e-7)
        assert m.alt / 1000.0 == pytest.approx(586.0, abs=0.01)
    assert gpi.relative_alt == 0   # above its (biased) home: on the ground
    # Its own frame (LOCAL_POSITION_NED) is about the origin: a constant bias does not move it.
    lp = _fields(v, 32)
    assert (lp.x, lp.y, lp.z) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    ss, s164 = _fields(v, 108), _fields(v, 164)   # SIM_STATE (asked for), SIMSTATE (SRn_EXTRA1)
    assert (ss.lat_int / 1e7, ss.lon_int / 1e7, ss.alt) == pytest.approx((HOME.lat_deg, HOME.lon_deg, 584.0), abs=1e-6)
    assert ss.lat == pytest.approx(HOME.lat_deg * 1e7, abs=10.0)   # degE7 in the float, as ArduPilot's
    assert (s164.lat, s164.lng) == (ss.lat_int, ss.lon_int)
    # It flies on its estimate: take-off to 5 m above home is 5 m above the ground, truly.
    assert v.set_mode(Mode.GUIDED) == 0 and v.arm() == 0 and v.takeoff(5.0) == 0
    v.run(12.0)
    assert -v.truth.d_m == pytest.approx(5.0, abs=0.1)
    assert _fields(v, 33).alt / 1000.0 == pytest.approx(591.0, abs=0.1)   # 584 + 5 + the 2 m bias


def test_a_wandering_bias_moves_the_estimate_by_its_change_since_the_origin() -> None:
    v = _biased_vehicle(SIM_GPS_BIAS_H=1.0, SIM_GPS_BIAS_V=1.0, SIM_GPS_BIAS_T=20.0)
    v.run(1.5)
    b0 = v.home_offset_ned_m
    assert math.dist(b0, (0.0, 0.0, 0.0)) > 0.05   # booted with its own bias
    v.run(30.0)
    est, truth, b = v.estimate, v.truth, v.gps_bias_ned_m
    assert (est.n_m - truth.n_m, est.d_m - truth.d_m) == pytest.approx((b[0] - b0[0], b[2] - b0[2]), abs=1e-9)
    assert math.dist(b, b0) > 0.05   # it wandered
    lat, _, alt = geodesy.geodetic(v.home, est.n_m, est.e_m, est.d_m)
    t = v.telemetry()
    assert (t.lat_deg, t.alt_msl_m) == pytest.approx((lat, alt))


def test_the_px4_personality_takes_the_same_bias() -> None:
    from vehicle_sim.px4.params import px4_store
    from vehicle_sim.px4.vehicle import Px4Vehicle

    v = Px4Vehicle(2, HOME, px4_store({"SIM_GPS1_ALT_OFS": 2.0}), seed=1)
    v.run(6.0)
    t = v.telemetry()
    assert v.home.alt_msl_m == pytest.approx(586.0) and t.home.alt_msl_m == pytest.approx(586.0)
    assert t.alt_msl_m == pytest.approx(586.0, abs=0.05) and -v.inner.truth.d_m == pytest.approx(0.0, abs=0.05)
