"""The gcs scenario config: shipped configs load; errors name the key and the file; CLI exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.config import ConfigError, load_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.mark.parametrize(("name", "n"), [("paper.toml", 3), ("v5.toml", 5), ("line7.toml", 7)])
def test_shipped_configs_load_and_start_apart(name, n):
    cfg = load_config(CONFIGS / name)
    assert len(cfg.fleet.vehicles) == n
    assert len({v.home_ne_m for v in cfg.fleet.vehicles}) == n
    assert cfg.gcs.control_rate_hz == 20.0 and cfg.gcs.sysid == 255


def test_paper_offsets_and_duration():
    cfg = load_config(CONFIGS / "paper.toml")
    assert [(o.dx_m, o.dy_m) for o in cfg.offsets.values()] == [(5.0, 5.0), (-5.0, -5.0)]
    assert cfg.trajectory.kind == "s_curve" and cfg.flight_duration_s() == 250.0


def test_embedded_default_loads_from_package_data():
    cfg = load_config(None)
    assert cfg.source.startswith("<embedded") and len(cfg.fleet.followers) == 2


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


BASE = """
[[fleet.vehicles]]
sysid = 1
role = "leader"
[[fleet.vehicles]]
sysid = 2
role = "follower"
home_ne_m = [0.0, 5.0]
"""


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("[gcs]\nspeedupp = 2\n", "gcs: unknown key 'speedupp'"),
        ("[formation.law]\nkf = 'x'\n", "formation.law.kf: expected an array"),
        ("[gcs]\ncontrol_rate_hz = 0\n", "gcs: control_rate_hz must be in [1, 100]"),
        ("[link]\nlisten = 'tcp:1:2'\n", "link: endpoint 'tcp:1:2'"),
        ("[fleet]\nspawn_nice = 25\n", "fleet: spawn_nice must be 0..19, got 25"),
        ("[formation]\nsafety_radius_m = 1.5\n", "formation: safety_radius_m (1.5) must be > min_separation_m (1.5)"),
        ("[formation]\nsafety_radius_m = 0\n", "formation: safety_radius_m must be in (0, 50], got 0"),
        ("[formation]\nsafety_radius_m = 'far'\n", "formation.safety_radius_m: expected a number"),
        ("[formation]\nsafety_filter = 1\n", "formation.safety_filter: expected true or false"),
    ],
)
def test_errors_name_the_key_and_the_file(tmp_path, extra, message):
    p = _write(tmp_path, BASE + extra)
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert str(exc.value).startswith(f"{p}: ") and message in str(exc.value)


def test_the_gcs_and_the_offline_simulator_load_the_same_mission_section(tmp_path):
    """[gcs]'s end action and timeouts are one type (MissionSection): both shells' plans get them,
    and both refuse a bad one with the same words."""
    from formation.mission.plan import TIMEOUT_NAMES
    from formation.offline import mission_plan
    from formation.scenario import load_scenario

    p = _write(tmp_path, BASE + "[gcs]\nend_action = 'rtl'\nconnect_timeout_s = 7.0\npreflight_timeout_s = 8.0\n"
               "takeoff_timeout_s = 9.0\nland_timeout_s = 10.0\nhold_timeout_s = 11.0\nsysid = 200\n")
    gcs, offline = load_config(p).mission_plan(), mission_plan(load_scenario(p))
    keys = ("end_action", *TIMEOUT_NAMES)
    assert [getattr(offline, k) for k in keys] == [getattr(gcs, k) for k in keys] == ["rtl", 7.0, 8.0, 9.0, 10.0, 11.0]
    bad = _write(tmp_path, BASE + "[gcs]\nland_timeout_s = 0\n")
    for load in (load_config, lambda q: mission_plan(load_scenario(q))):
        with pytest.raises(ConfigError, match="gcs: land_timeout_s must be > 0"):
            load(bad)


def test_vehicles_at_one_point_are_refused(tmp_path):
    p = _write(tmp_path, BASE.replace("home_ne_m = [0.0, 5.0]", "home_ne_m = [0.0, 0.5]"))
    with pytest.raises(ConfigError, match=r"start 0\.5 m apart"):
        load_config(p)


def test_the_safety_keys_reach_both_plans(tmp_path):
    """[formation] safety_radius_m / safety_filter: defaults 2.0 / true; set, both shells' plans
    carry them; without the separation guard (0) any radius > 0 is accepted."""
    from formation.offline import mission_plan
    from formation.scenario import load_scenario

    default = load_config(_write(tmp_path, BASE)).mission_plan()
    assert (default.safety_radius_m, default.safety_filter) == (2.0, True)
    p = _write(tmp_path, BASE + "[formation]\nsafety_radius_m = 3.5\nsafety_filter = false\n")
    for plan in (load_config(p).mission_plan(), mission_plan(load_scenario(p))):
        assert (plan.safety_radius_m, plan.safety_filter) == (3.5, False)
    p = _write(tmp_path, BASE + "[formation]\nmin_separation_m = 0\nsafety_radius_m = 0.5\n")
    assert load_config(p).mission_plan().safety_radius_m == 0.5


def test_cli_bad_safety_radius_is_one_line_exit_2(tmp_path, capsys):
    p = _write(tmp_path, BASE + "[formation]\nmin_separation_m = 2.5\n")  # the default radius (2 m) is inside
    assert main(["--headless", "--config", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "safety_radius_m" in err and str(p) in err and "Traceback" not in err


def test_cli_bad_config_is_one_line_exit_2(tmp_path, capsys):
    p = _write(tmp_path, BASE + "[gcs]\nspeedupp = 2\n")
    assert main(["--headless", "--config", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "speedupp" in err and str(p) in err and "Traceback" not in err


@pytest.mark.e2e
def test_cli_process_bad_config_exit_2(tmp_path):
    p = _write(tmp_path, "[fleet]\nvehicles = 3\n")
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "--headless", "--config", str(p)],
                       capture_output=True, text=True, timeout=30)  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr and "fleet.vehicles" in r.stderr
