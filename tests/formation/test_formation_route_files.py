"""Routes from the planners' files and from [trajectory]: the .plan and QGC WPL 110 fixtures
(configs/missions/, written from the documented schemas) read and placed, what each mission item
does, the refusals (exit 2, the item named), and both fixtures flown offline."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from formation.__main__ import main as formation_main
from formation.config import ConfigError
from formation.offline import simulate
from formation.route.files import read_mission_file
from formation.scenario import load_scenario, route_warnings
from gcs.cli import main as gcs_main

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
PLAN = CONFIGS / "missions" / "square.plan"
WPL = CONFIGS / "missions" / "square.waypoints"
BASE = (CONFIGS / "route_square.toml").read_text()


def config(tmp_path: Path, trajectory: str | None = None, **replace: str) -> Path:
    """configs/route_square.toml with its [trajectory] table replaced (and other text swapped)."""
    text = BASE
    if trajectory is not None:
        text = text[: text.index("[trajectory]")] + "[trajectory]\n" + trajectory
    for old, new in replace.items():
        assert old.replace("_", " ") in text or old in text
        text = text.replace(old, new)
    p = tmp_path / "route.toml"
    p.write_text(text)
    return p


def plan(tmp_path: Path, items: list[dict], name: str = "m.plan") -> Path:
    doc = json.loads(PLAN.read_text())
    doc["mission"]["items"] = items
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def item(cmd: int, lat: float | None = None, lon: float | None = None, alt: float = 10.0, frame: int = 3,
         p1: float = 0.0, p2: float = 0.0) -> dict:
    return {"autoContinue": True, "command": cmd, "doJumpId": 1, "frame": frame,
            "params": [p1, p2, 0, None, lat or 0, lon or 0, alt], "type": "SimpleItem"}


def refusal(capsys: pytest.CaptureFixture[str], path: Path) -> tuple[str, str]:
    """Both command lines refuse the config: exit 2, one line, no traceback; (offline, gcs) messages."""
    assert formation_main([str(path), "--quiet", "--out", str(path.parent / "out")]) == 2
    offline = capsys.readouterr().err
    assert gcs_main(["--headless", "--config", str(path)]) == 2
    gcs = capsys.readouterr().err
    for text in (offline, gcs):
        assert "Traceback" not in text and text.count("\n") == 1, text
    return offline, gcs


def test_the_plan_fixture_reads_as_its_items():
    f = read_mission_file(PLAN)
    assert [i.command for i in f.items] == [22, 16, 178, 16, 19, 206, 20]
    assert f.home == (-35.363262, 149.165237, 584.0)
    assert math.isnan(f.items[0].params[3])  # QGC's null
    w = read_mission_file(WPL)
    assert [i.command for i in w.items] == [22, 16, 16, 16, 178, 16, 21]  # item 0, the home, is not one
    assert w.home == (-35.363262, 149.165237, 584.0)


def test_a_windows_saved_file_reads_the_same(tmp_path):
    crlf = tmp_path / "square.waypoints"
    crlf.write_bytes(b"\xef\xbb\xbf" + WPL.read_text().replace("\n", "\r\n").replace("\t", " ").encode())
    got, want = read_mission_file(crlf), read_mission_file(WPL)
    assert [(i.command, i.frame, i.params) for i in got.items] == [(i.command, i.frame, i.params) for i in want.items]
    assert got.home == want.home


def test_the_plan_is_flown_as_its_items_say():
    sc = load_scenario(CONFIGS / "route_square.toml")
    r = sc.trajectory.route
    got = [(p.label.rsplit("(", 1)[1].rstrip(")"), tuple(round(x, 2) for x in p.ned_m), p.speed_m_s, p.hold_s)
           for p in r.points]
    assert got == [
        ("NAV_TAKEOFF", (0.0, 0.0, -10.0), 3.0, 0.0),  # over the leader's home
        ("NAV_WAYPOINT", (40.0, 0.0, -10.0), 3.0, 0.0),
        ("NAV_WAYPOINT", (40.0, 40.0, -12.0), 2.5, 0.0),  # DO_CHANGE_SPEED 2.5 m/s from this leg
        ("NAV_LOITER_TIME", (0.0, 40.0, -12.0), 2.5, 4.0),  # a 4 s pause
        ("NAV_RETURN_TO_LAUNCH", (0.0, 0.0, -12.0), 2.5, 0.0),  # back over home at the altitude flown
    ]
    assert route_warnings(sc.trajectory, sc.fleet) == [
        f"{PLAN} mission item 6 (DO_SET_CAM_TRIGG_DIST): does not move the vehicle: ignored"]
    assert sc.flight_duration_s() == pytest.approx(r.duration_s)
    assert r.sample(r.t0_s + r.duration_s).pos_ned_m == pytest.approx((0.0, 0.0, -12.0), abs=1e-3)


def test_without_a_take_off_item_the_route_starts_over_the_leaders_home(tmp_path):
    p = plan(tmp_path, [item(16, -35.362901501, 149.165237, alt=12), item(16, -35.362901501, 149.165677085, alt=12)])
    r = load_scenario(config(tmp_path, f'kind = "waypoints"\nfile = "{p}"\n')).trajectory.route
    start = r.points[0]
    assert start.label == f"the start over the leader's home (before {p} mission item 1 (NAV_WAYPOINT))"
    assert start.ned_m == pytest.approx((0.0, 0.0, -12.0), abs=1e-6)
    assert [round(x) for x in r.points[1].ned_m] == [40, 0, -12]


def test_waypoints_in_the_config_in_ned_or_lat_lon(tmp_path):
    ned = load_scenario(config(tmp_path, 'kind = "waypoints"\nspeed_m_s = 2.0\nwaypoints = [[0, 0, -8], '
                                          '[30, 0, -8], [30, 30, -8]]\n'))
    assert [p.ned_m for p in ned.trajectory.route.points] == [(0, 0, -8), (30, 0, -8), (30, 30, -8)]
    geo = load_scenario(config(tmp_path, 'kind = "waypoints"\nframe = "global_relative_alt"\nwaypoints = '
                                         '[[-35.363262, 149.165237, 8], [-35.362991, 149.165237, 8]]\n'))
    (n0, e0, d0), (n1, e1, d1) = (p.ned_m for p in geo.trajectory.route.points)
    assert (n0, e0, d0) == pytest.approx((0, 0, -8), abs=1e-6)
    assert (n1, e1, d1) == pytest.approx((30.07, 0, -8), abs=0.01)


def test_the_trajectory_keys_of_a_route_are_checked(tmp_path):
    cases = {
        'kind = "waypoints"\n': "needs either waypoints",
        'kind = "waypoints"\nfile = "m.plan"\nwaypoints = [[0, 0, -5], [9, 0, -5]]\n': "both set",
        'kind = "waypoints"\nwaypoints = [[0, 0, -5], [9, 0, -5]]\nyaw = "north"\n': 'yaw must be "path"',
        'kind = "waypoints"\nwaypoints = [[0, 0, -5], [9, 0, -5]]\nradius_m = 3\n': "radius_m is not a parameter",
        'kind = "line"\ncorner_radius_m = 3\n': "corner_radius_m is not a parameter of kind 'line'",
        'kind = "waypoints"\nwaypoints = [[0, 0, -5], [9, 0, -5]]\ncorner_radius_m = 0\n': "corner_radius_m must",
    }
    for table, expected in cases.items():
        with pytest.raises(ConfigError, match=expected):
            load_scenario(config(tmp_path, table))


def test_a_corner_too_tight_for_the_slots_is_refused_naming_the_waypoint_and_the_limit(tmp_path, capsys):
    p = config(tmp_path, f'kind = "waypoints"\nfile = "{WPL}"\nspeed_m_s = 3.0\ncorner_radius_m = 8.0\n')
    offline, gcs = refusal(capsys, p)
    assert f"{WPL} item 2 (line 4) (NAV_WAYPOINT): the corner (90° right, radius 8 m at 3.00 m/s) is too tight: " \
           "a follower in slot (-5, -5 m) needs 2.53 m/s², above the followers' acceleration limit 2.5 m/s² " \
           "(WPNAV_ACCEL 250 cm/s², ArduCopter's default)" in gcs
    assert gcs.startswith(f"gcs: error: {p}: trajectory: ") and "corner_radius_m ≥ 8.8" in gcs
    assert offline.startswith(f"python -m formation: {p}: trajectory: {WPL} item 2")
    # [fleet.params] raising the limit lets the same corner fly (the outside follower still too fast).
    raised = config(tmp_path, f'kind = "waypoints"\nfile = "{WPL}"\nspeed_m_s = 3.0\ncorner_radius_m = 8.0\n',
                    **{"FS_GCS_ENABLE = 5": "FS_GCS_ENABLE = 5\nWPNAV_ACCEL = 400"})
    with pytest.raises(ConfigError, match=r"flies at 5.22 m/s, above formation.law.max_speed_m_s 5"):
        load_scenario(raised)


def test_a_leg_below_the_ground_or_the_min_altitude_is_refused(tmp_path, capsys):
    low = plan(tmp_path, [item(22, alt=10), item(16, -35.362901501, 149.165237, alt=0.0),
                          item(16, -35.362901501, 149.165677085)])
    _, gcs = refusal(capsys, config(tmp_path, f'kind = "waypoints"\nfile = "{low}"\n'))
    assert f"{low} mission item 2 (NAV_WAYPOINT): 0.0 m above the leader's home: the route goes below the ground" in gcs
    amsl = plan(tmp_path, [item(22, alt=10), item(16, -35.362901501, 149.165237, alt=585.5, frame=0)], "amsl.plan")
    with pytest.raises(ConfigError, match=r"mission item 2 \(NAV_WAYPOINT\): 1.5 m above the leader's home, below "
                                          r"trajectory.min_altitude_m 2"):
        load_scenario(config(tmp_path, f'kind = "waypoints"\nfile = "{amsl}"\n'))
    with pytest.raises(ConfigError, match=r"item 2 \(NAV_WAYPOINT\): 1.5 m .* below trajectory.min_altitude_m 4"):
        load_scenario(config(tmp_path, f'kind = "waypoints"\nfile = "{amsl}"\nmin_altitude_m = 4\n'))


def test_an_empty_route_or_a_file_that_cannot_be_read_is_refused_naming_the_file(tmp_path, capsys):
    missing = tmp_path / "nowhere.plan"
    _, gcs = refusal(capsys, config(tmp_path, f'kind = "waypoints"\nfile = "{missing}"\n'))
    assert f"trajectory: file {missing}: not found" in gcs
    empty = plan(tmp_path, [])
    _, gcs = refusal(capsys, config(tmp_path, f'kind = "waypoints"\nfile = "{empty}"\n'))
    assert f"file {empty}: the mission has no waypoints" in gcs
    for text, expected in (("not json {", "neither a QGroundControl .plan"), ("{", "invalid JSON"),
                           ("QGC WPL 120\n", "expected 'QGC WPL 110'"),
                           ("QGC WPL 110\n1\t0\t3\n", "line 2: expected 12")):
        bad = tmp_path / "bad.plan"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=expected):
            load_scenario(config(tmp_path, f'kind = "waypoints"\nfile = "{bad}"\n'))
    one = plan(tmp_path, [item(22, alt=10)], "one.plan")
    with pytest.raises(ConfigError, match="at least two different points"):
        load_scenario(config(tmp_path, f'kind = "waypoints"\nfile = "{one}"\n'))


def test_items_a_route_does_not_fly_are_refused_by_name_and_the_rest_ignored_with_a_warning(tmp_path, capsys):
    wp = item(16, -35.362901501, 149.165237)
    survey = {"type": "ComplexItem", "complexItemType": "survey"}
    for bad, expected in ((item(17, -35.3629, 149.1652), "mission item 2 (NAV_LOITER_UNLIM): not flown as part of"),
                          ({**item(177), "frame": 2}, "mission item 2 (DO_JUMP): not flown as part of a route (it"),
                          (item(115), "mission item 2 (CONDITION_YAW): not flown"),
                          (item(16, -35.3629, 149.1652, frame=10), "mission item 2 (NAV_WAYPOINT): frame 10 is not"),
                          (survey, "mission item 2: a ComplexItem (survey) cannot be")):
        p = plan(tmp_path, [item(22, alt=10), bad, wp])
        _, gcs = refusal(capsys, config(tmp_path, f'kind = "waypoints"\nfile = "{p}"\n'))
        assert f"{p} {expected}" in gcs, gcs
    p = plan(tmp_path, [item(22, alt=10), item(201), wp, item(21), item(16, -35.3629, 149.1655)])
    assert gcs_main(["--headless", "--config", str(config(tmp_path, f'kind = "waypoints"\nfile = "{p}"\n')),
                     "--duration", "-1"]) == 2  # stops at the usage check, after the warnings
    err = capsys.readouterr().err.splitlines()
    assert err[:2] == [f"gcs: warning: {p} mission item 2 (DO_SET_ROI): does not move the vehicle: ignored",
                       f"gcs: warning: {p} mission item 5 (NAV_WAYPOINT): after the route's end (NAV_LAND): ignored"]


@pytest.mark.parametrize("mission", [PLAN, WPL], ids=["plan", "waypoints"])
def test_the_planner_files_fly_as_routes_offline(tmp_path, mission):
    sc = load_scenario(config(tmp_path, **{"missions/square.plan": str(mission)}))
    route = sc.trajectory.route
    r = simulate(sc)
    assert r.mission is not None and r.mission.result is not None and r.mission.result.ok
    for sysid, m in r.metrics().items():
        assert m.rms_m <= 0.2 and m.max_m <= 0.5, (sysid, m)  # measured: 0.09 / 0.13 m, max 0.19 / 0.35 m
    # The leader flew the route: its true position against the route at the trajectory's time.
    lead = r.vehicles[sc.fleet.leader.sysid]
    errs = []
    for t, n, e, d in zip(lead.t_s, lead.n_m, lead.e_m, lead.d_m, strict=True):
        if r.fly_start_s + 5.0 <= t <= r.end_s:
            ref = route.sample(t - r.fly_start_s).pos_ned_m
            errs.append(math.dist(ref, (n, e, d)))
    assert max(errs) < 1.0 and sum(x * x for x in errs) / len(errs) < 0.3**2
    # ... all of it: at the end of the formation flight the leader is at the route's end (the form-up
    # before it did not cut it short).
    i = min(range(len(lead.t_s)), key=lambda k: abs(lead.t_s[k] - r.end_s))
    end = route.sample(route.t0_s + route.duration_s).pos_ned_m
    assert math.dist(end, (lead.n_m[i], lead.e_m[i], lead.d_m[i])) < 0.5
    assert r.end_s - r.fly_start_s == pytest.approx(route.duration_s, abs=0.2)


@pytest.mark.parametrize("mission", [PLAN, WPL], ids=["plan", "waypoints"])
def test_the_gcs_reads_a_planner_file_as_the_route_the_offline_simulator_flies(tmp_path, mission):
    """One planner file is flown over UDP (tests/gcs/test_gcs_route_e2e.py); both are flown
    offline above: the gcs's config must hold the same route for either."""
    from gcs.config import load_config

    path = config(tmp_path, **{"missions/square.plan": str(mission)})
    offline, gcs = load_scenario(path).trajectory.route, load_config(path).trajectory.route
    assert offline is not None and gcs is not None
    assert [(p.label, p.ned_m, p.speed_m_s, p.hold_s) for p in gcs.points] == [
        (p.label, p.ned_m, p.speed_m_s, p.hold_s) for p in offline.points]
    assert gcs.duration_s == offline.duration_s and len(gcs.points) == 5
    for t in (0.0, 10.0, 33.3, gcs.duration_s):
        assert gcs.sample(gcs.t0_s + t).pos_ned_m == offline.sample(offline.t0_s + t).pos_ned_m


def test_a_run_directory_keeps_the_route_file_beside_its_config_copy(tmp_path):
    from gcs.config import load_config
    from gcs.shell.runfiles import copy_route_file

    (tmp_path / "cfg" / "missions").mkdir(parents=True)
    (tmp_path / "cfg" / "missions" / "square.plan").write_text(PLAN.read_text())
    p = tmp_path / "cfg" / "route.toml"
    p.write_text(BASE)
    run = tmp_path / "run"
    run.mkdir()
    copy_route_file(load_config(p), run)
    assert (run / "missions" / "square.plan").read_text() == PLAN.read_text()
    (run / "config.toml").write_text(BASE)  # what gcs rebuild loads: it finds the route again
    assert load_config(run / "config.toml").trajectory.route is not None
