"""The same formation flown offline and over the network agrees: the network path adds no hidden error.

tests/gcs/configs/agreement.toml (3-vehicle V flying north, ideal conditions) is flown by
``formation.offline.simulate`` and by gcs + three vehicle_sim processes over UDP on 127.0.0.1
(``--spawn --speedup 5``, 35 s of formation flight). Both fly the same mission
(``formation.mission``), so they form up by the same rule: the trajectory clock starts within
``FLY_START_TOLERANCE_S`` of formation start in both. From fly start on, per follower, the
trajectories (aligned on the trajectory clock) never differ by more than ``PATH_MAX_M``; after
settling (formation start + ``SETTLED_S``) the formation-error RMS of the two runs and the RMS
distance between the paths agree within ``TOLERANCE_M``.

Measured when this was written: fly start 2.248 s vs 2.25 s after formation start; path RMS
0.012–0.013 m (max 0.024 m) after settling, max 0.06–0.11 m from fly start; RMS difference 0.005 m.
(Before the two shells shared the mission, form-up differed by ~1 m and the fly start by ~0.4 s,
and the tolerance was 0.05 m after settling only.)
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from formation.kinematics import formation_error
from formation.offline import simulate
from formation.scenario import load_scenario
from tests.support.short_flights import edited

CONFIG = Path(__file__).resolve().parent / "configs" / "agreement.toml"
DURATION_S = 35.0
SPEEDUP = 5.0  # 10 was more than 2 cores hold steadily: holes of up to 6 sim s in the telemetry under load
SETTLED_S = 10.0  # since formation start
TOLERANCE_M = 0.05  # measured 0.012-0.013 m on a quiet machine; CPU contention adds timing noise
PATH_MAX_M = 0.25
FLY_START_TOLERANCE_S = 0.15


# The landing, after what is compared (the offline run ends with the formation flight), at 1.5 m/s.
LANDING_AT_1_5_M_S = (("[formation]\n", "[fleet.params]\nLAND_SPEED = 150\n\n[formation]\n"),)


def _gcs_run(config: Path, log_dir: Path) -> tuple[dict, dict[int, np.ndarray]]:
    proc = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--headless", "--config", str(config), "--spawn",
         "--speedup", str(SPEEDUP), "--duration", str(DURATION_S), "--log-dir", str(log_dir),
         "--listen", "udpin:127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stdout
    run = json.loads((log_dir / "run.json").read_text())
    rows: dict[int, list[list[float]]] = {}
    with (log_dir / "trajectory.csv").open() as f:
        for row in csv.DictReader(f):
            rows.setdefault(int(row["sysid"]), []).append(
                [float(row[k]) for k in ("t_s", "n_m", "e_m", "d_m", "yaw_rad")])
    return run, {s: np.asarray(v) for s, v in rows.items()}


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


@pytest.mark.e2e
@pytest.mark.slow
def test_offline_and_gcs_over_udp_agree(tmp_path):
    config = edited(CONFIG, tmp_path, LANDING_AT_1_5_M_S)
    sc = load_scenario(config)
    assert sc.fleet.params["LAND_SPEED"] == 150
    off = simulate(sc, duration_s=DURATION_S)
    run, g = _gcs_run(config, tmp_path / "logs")
    assert run["ok"], run["reason"]
    gcs_fly_s = run["fly_start_s"] - run["formation_start_s"]  # trajectory.csv t_s: since formation start
    assert abs(gcs_fly_s - (off.fly_start_s - off.formation_start_s)) <= FLY_START_TOLERANCE_S
    leader = g[sc.fleet.leader.sysid]
    followers = sorted(off.followers)
    assert followers == sorted(s for s in g if s != sc.fleet.leader.sysid)
    for sysid in followers:
        gf = g[sysid]
        assert len(gf) == len(leader)
        t_g = gf[:, 0]
        err_g = np.array([math.hypot(*formation_error((ld[1], ld[2]), ld[4], (f[1], f[2]), f[4],
                                                      sc.offsets[sysid].xy)[:2])
                          for ld, f in zip(leader, gf, strict=True)])
        fs = off.followers[sysid]
        t_o = fs.t_s - off.formation_start_s
        err_o = np.hypot(fs.ex_m, fs.ey_m)
        rms_g, rms_o = _rms(err_g[t_g >= SETTLED_S]), _rms(err_o[t_o >= SETTLED_S])
        assert abs(rms_g - rms_o) <= TOLERANCE_M, (sysid, rms_g, rms_o)
        assert rms_g <= 0.1 and rms_o <= 0.1, (sysid, rms_g, rms_o)

        # Trajectories on the trajectory clock (both runs fly the same reference from fly start).
        vo = off.vehicles[sysid]
        tv_o = vo.t_s - off.fly_start_s
        tf_g = t_g - gcs_fly_s
        window = (t_g >= SETTLED_S) & (tf_g <= tv_o[-1])
        assert window.sum() >= (DURATION_S - SETTLED_S - 2.0) * 20 * 0.8  # 20 Hz samples
        n_o = np.interp(tf_g[window], tv_o, vo.n_m)
        e_o = np.interp(tf_g[window], tv_o, vo.e_m)
        d_o = np.interp(tf_g[window], tv_o, vo.d_m)
        dist = np.sqrt((gf[window, 1] - n_o) ** 2 + (gf[window, 2] - e_o) ** 2 + (gf[window, 3] - d_o) ** 2)
        assert _rms(dist) <= TOLERANCE_M, (sysid, _rms(dist), float(dist.max()))

        # From fly start on (form-up included), the two paths stay together too.
        flying = (tf_g >= 0.0) & (tf_g <= tv_o[-1])
        dn = gf[flying, 1] - np.interp(tf_g[flying], tv_o, vo.n_m)
        de = gf[flying, 2] - np.interp(tf_g[flying], tv_o, vo.e_m)
        assert float(np.hypot(dn, de).max()) <= PATH_MAX_M, (sysid, float(np.hypot(dn, de).max()))
