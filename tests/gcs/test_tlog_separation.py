"""gcs.shell.tlog_separation: the separation of a run measured from its tlog's
GLOBAL_POSITION_INT alone, on a synthetic tlog whose geometry is known."""

from __future__ import annotations

import json

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.geodesy import LocalTangentPlane
from gcs.shell.tlog import TlogWriter
from gcs.shell.tlog_separation import main, positions_from_tlog, separation_from_tlog

ORIGIN = (-35.363262, 149.165237, 584.0)


def _gpi(sysid: int, t_s: float, n: float, e: float, up: float) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
    lat, lon, alt = LocalTangentPlane(*ORIGIN).to_geodetic(n, e, -up)
    msg = mav.global_position_int_encode(int(t_s * 1000), round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                                         round(up * 1000), 0, 0, 0, 0)
    return bytes(msg.pack(mav))


def _write(path, rows):
    w = TlogWriter(path)
    for t, sysid, n, e, up in sorted(rows):
        w.write_packet(_gpi(sysid, t, n, e, up), 1_700_000_000.0 + t)
    w.close()


def test_two_vehicles_passing_one_metre_apart_measured_from_the_tlog(tmp_path):
    # 10 Hz each; vehicle 1 hovers at (0, 0, 5 m up), vehicle 2 flies east along n = 1 m at 1 m/s
    # from e = -10 at 5 m up (closest 1 m at t = 10 s); vehicle 3 sits on the ground 0.5 m away
    # from vehicle 1 (not airborne: never counted). The gcs's own messages are ignored.
    rows = []
    for k in range(201):
        t = k / 10.0
        rows += [(t, 1, 0.0, 0.0, 5.0), (t + 0.03, 2, 1.0, -10.0 + t, 5.0), (t + 0.05, 3, 0.0, 0.5, 0.0)]
    rows.append((5.0, 255, 0.0, 0.0, 5.0))
    path = tmp_path / "flight.tlog"
    _write(path, rows)
    tracks = positions_from_tlog(path)
    assert sorted(tracks) == [1, 2, 3] and tracks[2].shape == (201, 5)
    rep = separation_from_tlog(path, 2.0)
    assert rep.closest is not None and (rep.closest.a, rep.closest.b) == (1, 2)
    assert rep.min_m == pytest.approx(1.0, abs=0.06)  # sampled at 20 Hz, 1 m/s, positions to 1e-7°
    (p,) = rep.inside
    assert p.inside_s == pytest.approx(2 * 3 ** 0.5, abs=0.2)  # |e| < √3 m at 1 m/s


def test_a_vehicle_whose_reports_stop_is_no_longer_where_it_was_and_the_cli_prints_json(tmp_path, capsys):
    rows = [(k / 10.0, 1, 0.0, 0.0, 5.0) for k in range(101)]
    rows += [(k / 10.0, 2, 0.0, 1.0, 5.0) for k in range(11)]  # 1 m away for 1 s, then silent
    path = tmp_path / "flight.tlog"
    _write(path, rows)
    rep = separation_from_tlog(path, 2.0)
    assert rep.min_m == pytest.approx(1.0, abs=0.01) and rep.inside[0].inside_s < 1.7
    assert main([str(path), "--radius", "1.5"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["pair"] == [1, 2] and doc["radius_m"] == 1.5
    assert main([str(tmp_path / "missing.tlog")]) == 2


def test_a_no_position_yet_report_at_0_0_is_not_a_place(tmp_path):
    """ArduCopter reports lat, lon 0, 0 until its EKF origin is set: not a vehicle at 0°, 0°, and
    not the tangent plane's origin (the first report heard)."""
    mav = mavlink2.MAVLink(None, srcSystem=2, srcComponent=1)
    w = TlogWriter(tmp_path / "flight.tlog")
    w.write_packet(bytes(mav.global_position_int_encode(500, 0, 0, 0, 0, 0, 0, 0, 65535).pack(mav)), 1_700_000_000.0)
    for k in range(10):
        w.write_packet(_gpi(1, 1.0 + k / 10, 0.0, 0.0, 5.0), 1_700_000_001.0 + k / 10)
        w.write_packet(_gpi(2, 1.0 + k / 10, 3.0, 4.0, 5.0), 1_700_000_001.0 + k / 10)
    w.close()
    tracks = positions_from_tlog(tmp_path / "flight.tlog")
    assert tracks[2].shape == (10, 5)
    assert abs(tracks[1][0, 1]) < 1e-6 and abs(tracks[1][0, 2]) < 1e-6  # the origin: vehicle 1's first place
    assert separation_from_tlog(tmp_path / "flight.tlog", 2.0).min_m == pytest.approx(5.0, abs=0.01)
