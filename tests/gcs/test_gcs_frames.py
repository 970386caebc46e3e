import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.geodesy import WGS84_A_M, WGS84_B_M, WGS84_E2, LocalTangentPlane, ecef_to_geodetic, geodetic_to_ecef
from gcs.mavlink.frames import formation_state, heading_cdeg_to_rad, plane_from_global_position_int

REF = (47.397742, 8.545594, 488.0)


def test_ecef_known_points():
    assert geodetic_to_ecef(0.0, 0.0, 0.0) == pytest.approx((WGS84_A_M, 0.0, 0.0))
    assert geodetic_to_ecef(90.0, 0.0, 0.0) == pytest.approx((0.0, 0.0, WGS84_B_M), abs=1e-6)
    assert geodetic_to_ecef(0.0, 90.0, 100.0) == pytest.approx((0.0, WGS84_A_M + 100.0, 0.0), abs=1e-6)


@given(
    st.floats(-85.0, 85.0), st.floats(-180.0, 180.0), st.floats(-500.0, 10_000.0),
)  # fmt: skip
def test_geodetic_ecef_round_trip(lat_deg, lon_deg, alt_m):
    lat2, lon2, alt2 = ecef_to_geodetic(*geodetic_to_ecef(lat_deg, lon_deg, alt_m))
    assert lat2 == pytest.approx(lat_deg, abs=1e-9)
    assert math.remainder(lon2 - lon_deg, 360.0) == pytest.approx(0.0, abs=1e-9)
    assert alt2 == pytest.approx(alt_m, abs=1e-4)


def test_reference_is_origin_and_up_is_minus_down():
    plane = LocalTangentPlane(*REF)
    assert plane.to_ned(*REF) == pytest.approx((0, 0, 0), abs=1e-6)
    assert plane.to_ned(REF[0], REF[1], REF[2] + 10.0) == pytest.approx((0, 0, -10.0), abs=1e-6)


def test_one_km_north_and_east_match_analytic_geometry_within_1cm():
    lat = math.radians(REF[0])
    s2 = math.sin(lat) ** 2
    alt_m = REF[2]  # the circles through the reference are the ellipsoid's radii plus its height
    meridian_radius_m = WGS84_A_M * (1 - WGS84_E2) / (1 - WGS84_E2 * s2) ** 1.5 + alt_m
    normal_radius_m = WGS84_A_M / math.sqrt(1 - WGS84_E2 * s2) + alt_m
    plane = LocalTangentPlane(*REF)
    arc_m = 1000.0
    dlat_deg = math.degrees(arc_m / meridian_radius_m)
    north, east, down = plane.to_ned(REF[0] + dlat_deg, REF[1], REF[2])
    # Chord of a 1 km arc on the meridian circle, split into tangent and drop components.
    angle = arc_m / meridian_radius_m
    assert north == pytest.approx(meridian_radius_m * math.sin(angle), abs=0.01)
    assert down == pytest.approx(meridian_radius_m * (1 - math.cos(angle)), abs=0.01)  # ≈ 7.8 cm: curvature
    assert abs(east) < 0.01
    dlon_deg = math.degrees(arc_m / (normal_radius_m * math.cos(lat)))
    north, east, _ = plane.to_ned(REF[0], REF[1] + dlon_deg, REF[2])
    assert east == pytest.approx(arc_m, abs=0.01)


@given(st.floats(-2000, 2000), st.floats(-2000, 2000), st.floats(-500, 100))
def test_ned_round_trip_below_1mm(north_m, east_m, down_m):
    plane = LocalTangentPlane(*REF)
    assert plane.to_ned(*plane.to_geodetic(north_m, east_m, down_m)) == pytest.approx(
        (north_m, east_m, down_m), abs=1e-3
    )


def test_formation_state_from_global_position_int():
    leader_home = mavlink2.MAVLink_global_position_int_message(0, 473977420, 85455940, 488000, 0, 0, 0, 0, 0)
    plane = plane_from_global_position_int(leader_home)
    lat, lon, alt = plane.to_geodetic(5.0, -5.0, -10.0)
    msg = mavlink2.MAVLink_global_position_int_message(
        1500, round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 10000, 150, -250, 30, 9000
    )
    state = formation_state(msg, plane)
    assert (state.north_m, state.east_m, state.down_m) == pytest.approx((5.0, -5.0, -10.0), abs=0.02)  # degE7 ≈ 1 cm
    assert (state.vn_m_s, state.ve_m_s, state.vd_m_s) == pytest.approx((1.5, -2.5, 0.3))
    assert state.heading_rad == pytest.approx(math.pi / 2) and state.time_boot_ms == 1500


def test_heading_conversion():
    assert heading_cdeg_to_rad(0) == 0.0
    assert heading_cdeg_to_rad(18000) == pytest.approx(math.pi)
    assert heading_cdeg_to_rad(36000) == pytest.approx(0.0)
    assert heading_cdeg_to_rad(65535) is None


def test_the_gcs_and_the_offline_simulator_put_each_home_at_its_configured_point():
    """One WGS-84 placement (FleetConfig.home_lat_lon) for gcs --spawn and the offline simulator:
    each home is its home_ne_m in the formation frame to float rounding (a sphere was 1.2 ‰ off:
    14.6 mm at 12 m east at CMAC)."""
    from pathlib import Path

    from formation.offline import _home
    from formation.scenario import load_scenario
    from gcs.config import spawn_home

    sc = load_scenario(Path(__file__).resolve().parents[2] / "configs" / "line7.toml")
    f = sc.fleet
    plane = LocalTangentPlane(f.origin_lat_deg, f.origin_lon_deg, f.origin_alt_m)
    assert max(abs(e) for v in f.vehicles for e in v.home_ne_m) >= 12.0
    for v in f.vehicles:
        lat, lon, alt, _ = spawn_home(f, v)
        n, e, d = plane.to_ned(lat, lon, alt)
        assert (n, e) == pytest.approx(v.home_ne_m, abs=1e-6) and abs(d) < 1e-4   # d: the plane's curvature
        home = _home(sc, v.home_ne_m, v.home_hdg_deg)
        assert (home.lat_deg, home.lon_deg, home.alt_msl_m) == (lat, lon, alt)
