"""One datum for the fleet over UDP (ardupilot#7871): ``gcs --spawn --speedup 5`` flies three
vehicle_sim processes whose GPSs disagree (followers 2 m above/below and 1 m off the leader, plus a
seeded wander); the formation's TRUE error comes from the vehicles' own truth: SIM_STATE, which a
second station on the gcs's ``--out`` asks each vehicle for (SET_MESSAGE_INTERVAL, as one asks
ArduPilot SITL; the gcs forwards it), so the vehicles stream it to the gcs and it is in flight.tlog.
Small with the frames aligned, metres without; a vehicle 5 m off is refused before anything takes off."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from formation.geodesy import LocalTangentPlane
from formation.kinematics import formation_error
from formation.scenario import follower_offsets
from gcs.config import load_config
from tests.support.procs import stop

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SPEEDUP = 5.0
SETTLE_S = 10.0   # sim s after the first follower setpoint
DEG_PER_M = 1.0 / 110_946.0   # latitude degrees per metre at CMAC (SIM_GPS1_GLTCH_X is degrees)
DEG_PER_M_LON = DEG_PER_M / np.cos(np.radians(-35.363262))
BIASES = {
    "[0.0, 4.0]": f"{{ SIM_GPS1_GLTCH_X = {DEG_PER_M:.9f}, SIM_GPS1_ALT_OFS = 2.0 }}",
    "[0.0, -4.0]": f"{{ SIM_GPS1_GLTCH_Y = {-DEG_PER_M_LON:.9f}, SIM_GPS1_ALT_OFS = -2.0 }}",
}


def _config(tmp_path: Path, *, align: bool = True, biases: dict[str, str] = BIASES) -> Path:
    """configs/paper.toml with per-vehicle GPS biases and a seeded wander."""
    text = (CONFIGS / "paper.toml").read_text()
    for home, params in biases.items():
        old = f"home_ne_m = {home}\nhome_hdg_deg = 0.0\n"
        assert old in text
        text = text.replace(old, f"{old}params = {params}\n")
    # spawn_nice 0: the vehicles at the gcs's priority (this measures the datum, not the scheduler).
    text = text.replace("takeoff_stagger_s = 0.0\n", f"takeoff_stagger_s = 0.0\nalign_frames = {str(align).lower()}\n"
                                                    "spawn_nice = 0\n")
    # (LAND_SPEED 150: the landing, after what is measured, at 1.5 m/s instead of 0.5)
    text = text.replace("[fleet.params]\n", "[fleet.params]\nSIM_GPS_BIAS_H = 0.1\nSIM_GPS_BIAS_V = 0.1\n"
                                            "SIM_GPS_BIAS_T = 600.0\nLAND_SPEED = 150\n")
    path = tmp_path / "biased.toml"
    path.write_text(text)
    return path


class TruthStation(threading.Thread):
    """A ground station on the gcs's ``--out`` (MAVLink system 250) asking every vehicle for
    SIM_STATE at 20 Hz until it comes (the gcs forwards the request to the vehicle's link)."""

    def __init__(self, sysids: list[int]) -> None:
        super().__init__(daemon=True)
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        self.m = mavlink2
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.missing = set(sysids)
        self.done = threading.Event()

    def run(self) -> None:
        mav = self.m.MAVLink(None, srcSystem=250, srcComponent=190)
        mav.robust_parsing = True
        asked: dict[int, float] = {}
        with self.sock:
            while not self.done.is_set():
                try:
                    data, gcs = self.sock.recvfrom(65536)
                except TimeoutError:
                    continue
                for msg in mav.parse_buffer(data) or []:
                    if msg.get_type() == "SIM_STATE":
                        self.missing.discard(msg.get_srcSystem())
                now = time.monotonic()
                for s in list(self.missing):
                    if now - asked.get(s, -10.0) >= 1.0:
                        asked[s] = now
                        cmd = mav.command_long_encode(s, 1, self.m.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                      self.m.MAVLINK_MSG_ID_SIM_STATE, 50_000, 0, 0, 0, 0, 0)
                        self.sock.sendto(cmd.pack(mav), gcs)


def _fly(cfg: Path, log_dir: Path, duration_s: float = 25.0) -> tuple[int, str]:
    station = TruthStation([1, 2, 3])
    station.start()
    gcs = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "--headless", "--config", str(cfg), "--spawn", "--speedup", str(SPEEDUP),
         "--duration", str(duration_s), "--log-dir", str(log_dir), "--listen", "udpin:127.0.0.1:0",
         "--out", f"udp:127.0.0.1:{station.port}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = gcs.communicate(timeout=240)
    finally:
        stop(gcs)
        station.done.set()
        station.join(5.0)
    return gcs.returncode, out


def true_errors(cfg_path: Path, tlog: Path, flown_s: float) -> tuple[float, float]:
    """Worst follower's true horizontal formation RMS and vertical RMS against the leader, from
    SIM_STATE, from SETTLE_S after the first follower setpoint (the law's first tick) to ``flown_s``
    (sim s) after it. Each SIM_STATE takes the ``time_boot_ms`` of its vehicle's GLOBAL_POSITION_INT
    sent at the same instant (both at 20 Hz on the same grid), put on the tlog's clock by the vehicle's
    least-delayed sample (receive times alone carry the station's read batching), then interpolated
    onto the leader's samples."""
    from pymavlink import mavutil

    cfg = load_config(cfg_path)
    plane = LocalTangentPlane(cfg.fleet.origin_lat_deg, cfg.fleet.origin_lon_deg, cfg.fleet.origin_alt_m)
    rows: dict[int, list[tuple[float, ...]]] = {}
    boot: dict[int, float] = {}   # the latest GLOBAL_POSITION_INT's time_boot_ms per vehicle (sim s)
    offset: dict[int, float] = {}   # tlog wall s - sim s / SPEEDUP, least delayed
    setpoint_t: list[float] = []
    followers = [v.sysid for v in cfg.fleet.followers]
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    while (m := log.recv_match()) is not None:
        kind, src = m.get_type(), m.get_srcSystem()
        if kind == "GLOBAL_POSITION_INT":
            boot[src] = m.time_boot_ms / 1000.0
            offset[src] = min(offset.get(src, np.inf), m._timestamp - boot[src] / SPEEDUP)
        elif kind == "SIM_STATE" and src in boot:
            n, e, d = plane.to_ned(m.lat_int / 1e7, m.lon_int / 1e7, m.alt)
            rows.setdefault(src, []).append((boot[src], n, e, d, m.yaw))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED" and src == 255 and m.target_system in followers:
            setpoint_t.append(m._timestamp)
    truth = {s: [(offset[s] + r[0] / SPEEDUP, *r[1:]) for r in v] for s, v in rows.items()}
    assert set(truth) == {v.sysid for v in cfg.fleet.vehicles}, f"SIM_STATE only from {sorted(truth)}"
    lead = np.asarray(truth[cfg.fleet.leader.sysid])
    keep = (lead[:, 0] >= setpoint_t[0] + SETTLE_S / SPEEDUP) & (lead[:, 0] <= setpoint_t[0] + flown_s / SPEEDUP)
    lead = lead[keep]
    assert len(lead) > 100, len(lead)
    offsets = follower_offsets(cfg.fleet, cfg.formation)
    worst_h = worst_v = 0.0
    for s in followers:
        f = np.asarray(truth[s])
        fn, fe, fd, fy = (np.interp(lead[:, 0], f[:, 0], f[:, k]) for k in (1, 2, 3, 4))
        err = [formation_error((ln, le), ly, (n, e), y, offsets[s].xy)
               for (_, ln, le, _, ly), n, e, y in zip(lead, fn, fe, fy, strict=True)]
        h = float(np.sqrt(np.mean([ex * ex + ey * ey for ex, ey, _ in err])))
        v = float(np.sqrt(np.mean((fd - lead[:, 3]) ** 2)))
        worst_h, worst_v = max(worst_h, h), max(worst_v, v)
    return worst_h, worst_v


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.parametrize("align", [True, False], ids=["aligned", "not_aligned"])
def test_gps_biases_over_udp_true_error(tmp_path: Path, align: bool) -> None:
    cfg = _config(tmp_path, align=align)
    log_dir = tmp_path / "logs"
    code, out = _fly(cfg, log_dir)
    assert code == 0, out
    run = json.loads((log_dir / "run.json").read_text())
    h, v = true_errors(cfg, log_dir / "flight.tlog", run["end_s"] - run["formation_start_s"])
    gcs_rms = {s: m["rms_m"] for s, m in json.loads((log_dir / "metrics.json").read_text()).items()}
    frames = run["extras"]["frame_alignment"]
    print(f"{'aligned' if align else 'not aligned'}: true horizontal RMS {h:.3f} m, vertical {v:.3f} m "
          f"(the gcs's own: {gcs_rms}); {frames}")
    if align:
        assert h <= 0.2 and v <= 0.2, (h, v)
        assert frames["aligned"] is True
        assert frames["corrections_m"]["2"] == pytest.approx([1.0, 0.0, -2.0], abs=0.35), frames
        assert frames["corrections_m"]["3"] == pytest.approx([0.0, -1.0, 2.0], abs=0.35), frames
        assert "frames aligned to the leader's" in out and "vehicle 2 read" in out, out
    else:
        assert h > 0.7 and v > 1.7, (h, v)   # the biases, flown
        assert frames["aligned"] is False and "frames not aligned ([fleet] align_frames = false)" in out, out


@pytest.mark.e2e
def test_a_vehicle_5_m_off_is_refused_before_take_off(tmp_path: Path) -> None:
    cfg = _config(tmp_path, biases={"[0.0, -4.0]": "{ SIM_GPS1_ALT_OFS = -5.0 }"})
    log_dir = tmp_path / "logs"
    code, out = _fly(cfg, log_dir, duration_s=10.0)
    assert code == 1, out
    assert "vehicle 3 not taken off" in out and "below the leader's (limit 3 m" in out, out
    run = json.loads((log_dir / "run.json").read_text())
    assert not run["ok"] and "vehicle 3 not taken off" in run["reason"], run
    assert not any(e["kind"] == "all_armed" for e in run["events"]), run["events"]
