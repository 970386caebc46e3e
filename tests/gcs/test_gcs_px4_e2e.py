"""End to end: `gcs --headless --spawn` flying three PX4-personality vehicles (real processes).

The paper scenario (configs/paper.toml with ``[fleet] autopilot = "px4"`` and PX4 parameter
names: tests/gcs/configs/paper_px4.toml), its first 40 s at --speedup 5: the gcs waits for PX4's readiness
(STANDBY, the pre-arm bit in ``_health``), arms, takes off with NAV_TAKEOFF param7 AMSL, streams
setpoints before asking for OFFBOARD, flies the formation and lands; exit 0. And a PX4 that
refuses to arm for a reason its pre-arm bit does not show (COM_ARM_AUTH_REQ with no authorizer)
fails the mission with the vehicle's own words (at --speedup 10: it flies nothing).
"""

from __future__ import annotations

import bisect
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs.mavlink.adapters import Px4MainMode, Px4Mode

CONFIG = Path(__file__).resolve().parent / "configs" / "paper_px4.toml"
SPEEDUP = 10.0
FLYING_SPEEDUP = 5.0  # three processes and the gcs at 10x left holes in the telemetry under any other load
OFFBOARD = Px4Mode(Px4MainMode.OFFBOARD).custom_mode
HOME_ALT_M = 584.0
FLIGHT_S = 40.0  # of the paper's 250 s S-curve


def _gcs(config: Path, log_dir: Path, timeout_s: float, *extra: str,
         speedup: float = SPEEDUP) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--config", str(config),
         "--speedup", str(speedup), "--log-dir", str(log_dir), "--listen", "udpin:127.0.0.1:0", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout_s,
    )


def _setpoints(path: Path) -> tuple[dict[int, list], dict[int, list], dict[int, list]]:
    """Per vehicle: the gcs's SET_POSITION_TARGET_GLOBAL_INT (stamp, message), and the vehicle's
    GLOBAL_POSITION_INT and ATTITUDE (stamp, message), in tlog order."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    sps: dict[int, list] = {}
    gpi: dict[int, list] = {}
    att: dict[int, list] = {}
    while (msg := log.recv_match(type=["SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED",
                                       "GLOBAL_POSITION_INT", "ATTITUDE"])) is not None:
        src, t = msg.get_srcSystem(), msg._timestamp
        if src == 255:
            sps.setdefault(msg.target_system, []).append((t, msg))
        elif msg.get_type() == "GLOBAL_POSITION_INT":
            gpi.setdefault(src, []).append((t, msg))
        elif msg.get_type() == "ATTITUDE":
            att.setdefault(src, []).append((t, msg))
    return sps, gpi, att


def _latest(rows: list, t: float):
    """The newest (stamp, message) of ``rows`` at or before ``t``."""
    k = bisect.bisect_right([r[0] for r in rows], t)
    return rows[k - 1][1] if k else None


def _check_reference_setpoints(path: Path) -> None:
    """In formation flight the gcs sends each PX4 SET_POSITION_TARGET_GLOBAL_INT with a position,
    the law's velocity and its acceleration: the followers' positions are their slots (the leader's
    position plus the offset turned by its yaw, from the leader's own telemetry at the time; settled,
    the reference point's fade is 1), the accelerations are the velocity commands' rate of change."""
    from formation.geodesy import LocalTangentPlane

    sps, gpi, att = _setpoints(path)
    plane = LocalTangentPlane(-35.363262, 149.165237, HOME_ALT_M)
    offsets = {2: (5.0, 5.0), 3: (-5.0, -5.0)}
    for sysid in (1, 2, 3):
        flying = [(t, m) for t, m in sps[sysid] if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"]
        assert len(flying) > 20 * 20, (sysid, len(flying))   # > 20 s of formation flight at 20 Hz
        assert {(m.coordinate_frame, m.type_mask) for _, m in flying} == {
            (M.MAV_FRAME_GLOBAL_INT, M.POSITION_TARGET_TYPEMASK_YAW_IGNORE)}
        flying = flying[100:-20]   # settled: 5 s after the formation started, until just before the landing
        slot_err, acc_err = [], []
        for k in range(len(flying) - 20):   # windows of 20 setpoints (1 s)
            a, b, window = flying[k][1], flying[k + 20][1], [m for _, m in flying[k:k + 20]]
            dt = (b.time_boot_ms - a.time_boot_ms) / 1e3   # the vehicle's clock (sim s), as the gcs stamps it
            mean_acc = [sum(getattr(m, f) for m in window) / len(window) for f in ("afx", "afy", "afz")]
            rate = [(b.vx - a.vx) / dt, (b.vy - a.vy) / dt, (b.vz - a.vz) / dt]
            acc_err.append(math.dist(mean_acc, rate))
        for t, m in flying[::10]:
            sent = plane.to_ned(m.lat_int / 1e7, m.lon_int / 1e7, m.alt)
            if sysid == 1:
                continue
            lead, yaw = _latest(gpi[1], t), _latest(att[1], t).yaw
            ln, le, ld = plane.to_ned(lead.lat / 1e7, lead.lon / 1e7, lead.alt / 1e3)
            dx, dy = offsets[sysid]
            slot = (ln + math.cos(yaw) * dx - math.sin(yaw) * dy, le + math.sin(yaw) * dx + math.cos(yaw) * dy, ld)
            slot_err.append(math.dist(sent, slot))
        acc_rms = math.sqrt(sum(x * x for x in acc_err) / len(acc_err))
        assert acc_rms < 0.3, (sysid, acc_rms)   # m/s²
        if slot_err:
            assert max(slot_err) < 0.2, (sysid, max(slot_err))   # m (the law's prediction horizons differ a little)


def _tlog(path: Path) -> tuple[dict[int, set[int]], list]:
    """Per vehicle the custom modes its PX4 HEARTBEATs showed; the gcs's NAV_TAKEOFF commands."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    modes: dict[int, set[int]] = {}
    takeoffs = []
    while (msg := log.recv_match()) is not None:
        t = msg.get_type()
        if t == "HEARTBEAT" and msg.get_srcSystem() != 255 and msg.get_srcComponent() == 1:
            assert msg.autopilot == 12, msg
            modes.setdefault(msg.get_srcSystem(), set()).add(msg.custom_mode)
        elif t == "COMMAND_LONG" and msg.get_srcSystem() == 255 and msg.command == 22:
            takeoffs.append(msg)
    return modes, takeoffs


@pytest.mark.e2e
@pytest.mark.slow
def test_paper_scenario_flown_on_three_px4_vehicles(tmp_path: Path) -> None:
    log_dir = tmp_path / "logs"
    # 40 s of the paper's 250 s S-curve: what is checked here is PX4's side of it (readiness,
    # AMSL take-off, OFFBOARD, the setpoints' content, the formation held): > 20 s of it flown
    # settled. The whole S-curve's figures are the offline paper reproduction's.
    proc = _gcs(CONFIG, log_dir, 150, "--duration", str(FLIGHT_S), speedup=FLYING_SPEEDUP)
    out = proc.stdout
    assert proc.returncode == 0, out
    assert "OK: formation flown, 3 vehicles landed" in out, out
    metrics = json.loads((log_dir / "metrics.json").read_text())
    assert set(metrics) == {"2", "3"}, metrics
    for sysid, m in metrics.items():
        # RMS after settling; no convergence-time bound: at --speedup 10 on a loaded machine a stalled
        # process can leave one late spike (seen once: max 1.5 m, RMS 0.03 m), which resets it.
        assert m["rms_m"] is not None and m["rms_m"] < 0.1, (sysid, m)
        assert m["max_m"] < 3.0, (sysid, m)
    modes, takeoffs = _tlog(log_dir / "flight.tlog")
    assert set(modes) == {1, 2, 3}
    for sysid, seen in modes.items():
        assert OFFBOARD in seen, (sysid, [hex(m) for m in seen])
    assert {t.target_system for t in takeoffs} == {1, 2, 3}
    for t in takeoffs:
        assert t.param7 == pytest.approx(HOME_ALT_M + 5.0, abs=0.5)   # AMSL, not above home
        assert math.isnan(t.param1)                                    # PX4 style: unused params NaN
    _check_reference_setpoints(log_dir / "flight.tlog")


@pytest.mark.e2e
def test_a_px4_refusing_to_arm_is_quoted_in_the_gcs_error(tmp_path: Path) -> None:
    text = CONFIG.read_text()
    text = text.replace("NAV_DLL_ACT = 3\n", "NAV_DLL_ACT = 3\nCOM_ARM_AUTH_REQ = 1\n")
    text = text.replace('log_dir = "logs/paper_px4"\n',
                        'log_dir = "logs/paper_px4"\npreflight_timeout_s = 20.0\ntakeoff_timeout_s = 20.0\n')
    assert "COM_ARM_AUTH_REQ" in text and "takeoff_timeout_s = 20.0" in text
    config = tmp_path / "refuse.toml"
    config.write_text(text)
    proc = _gcs(config, tmp_path / "logs", timeout_s=90)
    out = proc.stdout
    assert proc.returncode != 0, out
    error = out.strip().splitlines()[-1]
    assert error.startswith("gcs: mission failed:"), out
    # As on PX4 SITL: "Arm auth: No response" comes before the ACK, "Arming denied: ..." just after it.
    assert "vehicle 1 refused to arm: Arm auth: No response" in error, error
    assert "(MAV_CMD_COMPONENT_ARM_DISARM: MAV_RESULT_TEMPORARILY_REJECTED" in error, error
    assert "retrying in" in out   # refused during start-up: retried first, as PX4 says TEMPORARILY_REJECTED


@pytest.mark.e2e
def test_an_ardupilot_parameter_for_px4_vehicles_fails_before_anything_is_spawned(tmp_path: Path) -> None:
    config = tmp_path / "ardupilot_names.toml"
    config.write_text(CONFIG.read_text().replace("MPC_ACC_HOR = 3.5", "WPNAV_ACCEL = 350.0"))
    log_dir = tmp_path / "logs"
    proc = _gcs(config, log_dir, timeout_s=60)
    assert proc.returncode == 2, proc.stdout
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith(f"gcs: error: {config}: fleet.params.WPNAV_ACCEL: unknown parameter"), proc.stdout
    assert "px4" in last and "Traceback" not in proc.stdout
    assert not log_dir.exists()   # nothing spawned, nothing written
