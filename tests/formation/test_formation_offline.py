"""Closed-loop targets on the offline simulator: vehicle_sim's ArduCopter model + the formation law.

Scenario: configs/paper.toml (three paper quadrotors, all starting at the leader's home, offsets
(5, 5) and (−5, −5) m, S-curve, 250 s, law at 20 Hz). Metrics use the TRUE formation errors.
"""

from __future__ import annotations

import functools
import io
import json
import math
import os
import pty
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from formation.__main__ import ProgressBar, bar_text, main
from formation.metrics import chatter_rms
from formation.offline import OfflineResult, simulate, vehicle_params
from formation.scenario import ConfigError, Scenario, load_scenario, scenario_from_mapping

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper.toml"
NOISY = dict(pos_noise_m=0.1, vel_noise_m_s=0.05, command_delay_s=0.1, drop_probability=0.1, seed=1)
ROBUST_PHI = (2.0, 2.0, 0.5)  # the noise-robust boundary layer (paper.toml, [sim] comments)


def paper() -> Scenario:
    return load_scenario(PAPER)


@functools.cache
def fly(duration_s: float | None = None, switching: str = "sat", noisy: bool = False) -> OfflineResult:
    sc = paper().with_law(switching=switching)
    if noisy:
        sc = sc.with_sim(**NOISY).with_law(boundary_phi=ROBUST_PHI)
    return simulate(sc, duration_s=duration_s)


def test_paper_toml_is_the_papers_scenario() -> None:
    sc = paper()
    assert sc.sim.start == "common" and sc.timing.control_rate_hz == 20.0
    assert sc.flight_duration_s() == 250.0 and sc.trajectory.kind == "s_curve"
    assert [(o.dx_m, o.dy_m) for o in sc.offsets.values()] == [(5.0, 5.0), (-5.0, -5.0)]
    assert sc.formation.law.switching == "sat"


def test_paper_reproduction_ideal() -> None:
    r = fly()
    t0 = r.formation_start_s
    for sysid, m in r.metrics(settle_s=10.0).items():
        f = r.followers[sysid]
        # The paper's 5 m initial error per axis (everyone starts at one point).
        assert abs(f.ex_m[0]) == pytest.approx(5.0, abs=0.02) and abs(f.ey_m[0]) == pytest.approx(5.0, abs=0.02)
        assert m.convergence_s is not None and m.convergence_s < 5.0, m  # ... and stays < 0.1 m to 250 s
        assert m.rms_m <= 0.05 and m.max_m <= 0.15, m
        assert np.abs(f.epsi_rad).max() <= 0.08  # throughout, from formation start
        assert f.t_s[-1] - t0 >= 249.9


def test_recording_rates_and_truth() -> None:
    r = fly()
    for v in r.vehicles.values():
        assert np.diff(v.t_s).max() <= 0.1 + 1e-9  # ≥ 10 Hz
    lead = r.vehicles[1]
    # The S-curve: climbs to ~20 m and spans tens of metres, as in the paper's Figs 5–6.
    assert -lead.d_m.max() < 0.5 < 19.0 < -lead.d_m.min() < 21.0
    assert np.ptp(lead.n_m) > 15.0 and np.ptp(lead.e_m) > 30.0


def test_noise_delay_and_drops_250_s_no_divergence() -> None:
    # GPS-like noise (σ 0.1 m, 0.05 m/s), 100 ms command delay, 10 % dropped setpoints.
    r = fly(None, noisy=True)
    assert 0.08 < r.setpoints_dropped / r.setpoints_sent < 0.12
    for sysid, m in r.metrics(settle_s=10.0).items():
        f = r.followers[sysid]
        late = f.t_s >= r.formation_start_s + 200.0
        assert m.rms_m <= 0.3 and m.max_m < 1.0, m
        assert np.hypot(f.ex_m, f.ey_m)[late].max() < 1.0  # no divergence at the end
        assert m.yaw_max_abs_rad < 0.15


def test_paper_gains_limit_cycle_under_noise_and_the_slow_link_schedule_prevents_it() -> None:
    # Why a slow link flies with the wider boundary layer: the paper-tuned gains oscillate.
    sc = paper().with_sim(**NOISY)
    fixed = replace(sc, formation=replace(sc.formation, slow_link_rtt_s=0.0))  # the schedule off
    r = simulate(fixed, duration_s=40.0)
    assert max(m.rms_m for m in r.metrics(settle_s=10.0).values()) > 0.3
    scheduled = simulate(sc, duration_s=40.0)  # 100 ms of delay: a slow link, Φ 2 m
    assert max(m.rms_m for m in scheduled.metrics(settle_s=10.0).values()) < 0.3


def test_sign_chatters_and_the_boundary_layer_does_not() -> None:
    chat = {}
    for kind in ("sign", "sat"):
        r = fly(30.0, switching=kind)
        f = r.followers[2]
        chat[kind] = chatter_rms(f.t_s, f.cmd_vel_body_m_s, from_s=r.formation_start_s + 10.0)
    assert chat["sign"] > 20.0 * chat["sat"], chat
    assert chat["sat"] < 0.1, chat  # m/s²: smooth


def test_deterministic_for_a_seed() -> None:
    sc = paper().with_sim(pos_noise_m=0.1, drop_probability=0.2, command_delay_s=0.05, seed=7)
    a, b = simulate(sc, duration_s=3.0), simulate(sc, duration_s=3.0)
    c = simulate(sc.with_sim(seed=8), duration_s=3.0)
    assert np.array_equal(a.followers[2].ex_m, b.followers[2].ex_m)
    assert a.setpoints_dropped == b.setpoints_dropped
    assert not np.array_equal(a.followers[2].ex_m, c.followers[2].ex_m)


def test_gcs_homes_start_apart() -> None:
    # start = "homes": the followers start 4 m east/west as the gcs spawns them.
    r = simulate(paper().with_sim(start="homes"), duration_s=12.0)
    assert r.vehicles[2].e_m[0] == pytest.approx(4.0) and r.vehicles[3].e_m[0] == pytest.approx(-4.0)
    for m in r.metrics(settle_s=8.0).values():
        assert m.convergence_s is not None and m.max_m < 0.1


def test_bad_config_names_key_and_file(tmp_path: Path) -> None:
    text = PAPER.read_text().replace("drop_probability = 0.0", "drop_probability = 1.5")
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=r"bad\.toml: sim: drop_probability"):
        load_scenario(p)
    fleet = {"vehicles": [{"sysid": 1, "role": "leader"}, {"sysid": 2, "role": "follower", "home_ne_m": [0, 4]}]}
    with pytest.raises(ConfigError, match=r"x\.toml: fleet\.params\.NOPE: unknown vehicle parameter"):
        vehicle_params(scenario_from_mapping({"fleet": {**fleet, "params": {"NOPE": 1.0}}}, "x.toml"))
    with pytest.raises(ConfigError, match=r"x\.toml: fleet\.params\.WPNAV_ACCEL: .*outside"):
        vehicle_params(scenario_from_mapping({"fleet": {**fleet, "params": {"WPNAV_ACCEL": 1e9}}}, "x.toml"))
    bad = tmp_path / "badparam.toml"
    bad.write_text(PAPER.read_text().replace("WPNAV_ACCEL = 350.0", "WPNAV_ACCELL = 350.0"))
    assert main([str(bad), "--out", str(tmp_path / "o")]) == 2
    with pytest.raises(ConfigError, match=r"x\.toml: gcs: control_rate_hz"):
        scenario_from_mapping({"fleet": {"vehicles": [{"sysid": 1, "role": "leader"},
                                                      {"sysid": 2, "role": "follower", "home_ne_m": [0, 4]}]},
                               "gcs": {"control_rate_hz": 0.0}}, "x.toml")


def test_cli_writes_metrics_csv_and_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    out = tmp_path / "run"
    assert main([str(PAPER), "--out", str(out), "--duration-s", "6"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["2"]) == {"convergence_s", "rms_m", "max_m", "yaw_rms_rad", "yaw_max_abs_rad"}
    assert set(doc) >= {"2", "3"}
    lines = (out / "trajectory.csv").read_text().splitlines()
    assert lines[0] == "t_s,sysid,n_m,e_m,d_m,yaw_rad"
    t = sorted({float(line.split(",")[0]) for line in lines[1:]})
    assert len(lines) - 1 == 3 * len(t) and max(np.diff(t)) <= 0.1 + 1e-9
    for name in ("fig5_trajectories_3d", "fig6_trajectories_xy", "fig7_errors_xy", "fig8_yaw_error"):
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert "real time" in capsys.readouterr().err


def test_cli_bad_config_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(PAPER.read_text().replace("[sim]\n", "[sim]\nnoise = 1\n"))
    assert main([str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.toml" in err and "sim: unknown key 'noise'" in err
    assert main([str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert main([str(PAPER), "--out", str(tmp_path / "o"), "--drop", "2"]) == 2


def test_offsets_are_in_the_leader_frame_at_the_end() -> None:
    # Sanity of frames: at the end of the S the followers sit at R(ψL)·(δx, δy) from the leader.
    r = fly()
    lead = r.vehicles[1]
    psi = lead.yaw_rad[-1]
    for sysid, (dx, dy) in ((2, (5.0, 5.0)), (3, (-5.0, -5.0))):
        v = r.vehicles[sysid]
        dn = math.cos(psi) * dx - math.sin(psi) * dy
        de = math.sin(psi) * dx + math.cos(psi) * dy
        assert v.n_m[-1] - lead.n_m[-1] == pytest.approx(dn, abs=0.1)
        assert v.e_m[-1] - lead.e_m[-1] == pytest.approx(de, abs=0.1)


def test_progress_bar_text_and_line() -> None:
    assert bar_text(75.0, 250.0, width=10) == "  formation [###.......]  30%   75.0 / 250 s"
    assert bar_text(300.0, 250.0, width=4) == "  formation [####] 100%  300.0 / 250 s"
    stream = io.StringIO()
    bar = ProgressBar(stream)
    bar.done(completed=True)  # never drawn: nothing to end
    assert stream.getvalue() == ""
    bar(10.0, 20.0)
    bar(20.0, 20.0)
    bar.done(completed=True)
    text = stream.getvalue()
    assert text.count("\r") == 3 and text.endswith("100%   20.0 / 20 s\n") and text.count("\n") == 1


def _run_formation(tmp_path: Path, stderr_tty: bool) -> str:
    """`python -m formation` as a process, its stderr a pseudo-terminal or a pipe; returns stderr."""
    argv = [sys.executable, "-m", "formation", str(PAPER), "--out", str(tmp_path / "o"), "--duration-s", "12",
            "--no-plots"]
    if not stderr_tty:
        return subprocess.run(argv, capture_output=True, text=True, timeout=120, check=True).stderr
    master, slave = pty.openpty()
    try:
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=slave, stdin=subprocess.DEVNULL)
        os.close(slave)
        slave = -1
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)  # EIO once the process has exited and closed the pty
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
        assert proc.wait(timeout=120) == 0
    finally:
        if slave >= 0:
            os.close(slave)
        os.close(master)
    return b"".join(chunks).decode()


@pytest.mark.e2e
def test_offline_cli_shows_a_progress_bar_on_a_terminal_and_lines_otherwise(tmp_path: Path) -> None:
    tty = _run_formation(tmp_path, stderr_tty=True)
    assert "\r  formation [" in tty and "100%   12.0 / 12 s" in tty, tty
    assert "formation t =" not in tty
    bar_line = tty.split("\r  formation [", 1)[1].split("\n", 1)[0]
    assert bar_line.count("\r") >= 5, bar_line  # updated in place, then ended by one newline
    piped = _run_formation(tmp_path, stderr_tty=False)
    assert "\r" not in piped and "  formation t =   10.0 / 12 s\n" in piped, piped


def test_link_latency_makes_the_law_oscillate_and_the_prediction_removes_it() -> None:
    # 100 ms each way (telemetry late, setpoints late): the radio link. Uncompensated the
    # loop limit-cycles (~0.8 m RMS); predicting each pose by the round trip holds ~mm.
    sc = paper().with_sim(telemetry_delay_s=0.1, command_delay_s=0.1)
    # (the slow-link schedule off too: alone it also removes this cycle, see the test above)
    raw = simulate(replace(sc, formation=replace(sc.formation, latency_compensation=False, slow_link_rtt_s=0.0)),
                   duration_s=40.0, land=False)
    comp = simulate(sc, duration_s=40.0, land=False)
    assert min(m.rms_m for m in raw.metrics(settle_s=20.0).values()) > 0.3
    for m in comp.metrics(settle_s=20.0).values():
        assert m.rms_m < 0.05 and m.max_m < 0.1, m


def test_telemetry_delay_shows_the_vehicles_late() -> None:
    sc = paper().with_sim(telemetry_delay_s=0.2)
    r = simulate(sc, duration_s=5.0, land=False)
    f = r.followers[2]
    # The law's measured error lags the true one: early in the form-up they differ.
    assert np.max(np.abs(f.ex_meas_m - f.ex_m)) > 0.05
