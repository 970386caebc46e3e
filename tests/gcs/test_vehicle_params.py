"""Per-vehicle parameters: ``[[fleet.vehicles]] params`` over ``[fleet.params]``, checked by
``vehicle_sim --check`` before anything is spawned, passed to the spawned vehicle_sim and flown by
the offline simulator (here: one follower a slower airframe, SIM_SPEED_MAX = 1 m/s)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from formation.config import ConfigError
from formation.offline import simulate, vehicle_params
from formation.scenario import load_scenario
from gcs.config import default_config_text, load_config
from gcs.shell.spawn import vehicle_command

SLOW = 'params = { SIM_SPEED_MAX = 1.0, FS_GCS_ENABLE = 0 }\n'


def _config(tmp_path: Path, own: str = SLOW, name: str = "slow.toml") -> Path:
    """The embedded default (FS_GCS_ENABLE = 5 for every vehicle) with follower 2's own params."""
    text = default_config_text()
    marker = 'sysid = 2\nrole = "follower"\nhome_ne_m = [0.0, 4.0]\n'
    assert marker in text
    p = tmp_path / name
    p.write_text(text.replace(marker, marker + own))
    return p


def test_a_vehicles_params_are_merged_over_the_fleets(tmp_path: Path) -> None:
    cfg = load_config(_config(tmp_path))
    v1, v2, _ = cfg.fleet.vehicles
    assert cfg.fleet.params_of(v1) == {"FS_GCS_ENABLE": 5.0}
    assert cfg.fleet.params_of(v2) == {"FS_GCS_ENABLE": 0.0, "SIM_SPEED_MAX": 1.0}
    cmd = vehicle_command(cfg, 2, "127.0.0.1", 14550, 0, 1.0)
    assert "--param=SIM_SPEED_MAX=1.0" in cmd and "--param=FS_GCS_ENABLE=0.0" in cmd
    assert "--param=FS_GCS_ENABLE=5.0" not in cmd
    assert not any("SIM_SPEED_MAX" in a for a in vehicle_command(cfg, 1, "127.0.0.1", 14550, 0, 1.0))


def test_a_bad_value_type_names_the_vehicles_key(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"bad\.toml: fleet\.vehicles\[1\]\.params\.SIM_SPEED_MAX: expected a number"):
        load_config(_config(tmp_path, 'params = { SIM_SPEED_MAX = "fast" }\n', "bad.toml"))


def test_the_offline_simulator_checks_each_vehicles_params(tmp_path: Path) -> None:
    sc = load_scenario(_config(tmp_path, "params = { NOPE = 1.0 }\n", "nope.toml"))
    vehicle_params(sc, sc.fleet.vehicles[0])  # the leader has none of its own
    with pytest.raises(ConfigError, match=r"nope\.toml: fleet\.vehicles\[1\]\.params\.NOPE \(vehicle 2\): unknown"):
        vehicle_params(sc, sc.fleet.vehicles[1])
    sc = load_scenario(_config(tmp_path, "params = { SIM_SPEED_MAX = 99.0 }\n", "range.toml"))
    with pytest.raises(ConfigError, match=r"fleet\.vehicles\[1\]\.params\.SIM_SPEED_MAX \(vehicle 2\): .*outside"):
        vehicle_params(sc, sc.fleet.vehicles[1])


def _peak_speed(t: np.ndarray, n: np.ndarray, e: np.ndarray) -> float:
    dt = np.diff(t)
    ok = dt > 0
    return float(np.max(np.hypot(np.diff(n)[ok], np.diff(e)[ok]) / dt[ok]))


def test_the_offline_simulator_flies_a_slower_airframe(tmp_path: Path) -> None:
    """Both followers fly 4 m to their slots; the one limited to 1 m/s never goes faster, the other does."""
    sc = load_scenario(_config(tmp_path))
    r = simulate(sc, duration_s=5.0, land=False)
    slow, free = r.vehicles[2], r.vehicles[3]
    assert _peak_speed(slow.t_s, slow.n_m, slow.e_m) <= 1.08
    assert _peak_speed(free.t_s, free.n_m, free.e_m) > 1.5
    assert math.hypot(slow.n_m[-1] - slow.n_m[0], slow.e_m[-1] - slow.e_m[0]) > 1.0  # it did fly, slowly


@pytest.mark.e2e
def test_gcs_refuses_a_vehicles_unknown_parameter_before_spawning(tmp_path: Path) -> None:
    config = _config(tmp_path, "params = { WPNAV_SPEEDD = 100.0 }\n", "typo.toml")
    log_dir = tmp_path / "logs"
    proc = subprocess.run([sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--config", str(config),
                           "--log-dir", str(log_dir), "--listen", "udpin:127.0.0.1:0"],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith(f"gcs: error: {config}: fleet.vehicles[1].params.WPNAV_SPEEDD (vehicle 2): unknown"), last
    assert "Traceback" not in proc.stdout and not log_dir.exists()
