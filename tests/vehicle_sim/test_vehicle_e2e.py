"""End to end over real UDP on 127.0.0.1: a `vehicle_sim` process and a raw pymavlink client.

No sleeps for correctness: every wait polls telemetry against a wall-clock deadline.
"""

from __future__ import annotations

import math
import random
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2
SPEEDUP = 10.0
pytestmark = pytest.mark.e2e


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_vehicle(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


class Client:
    """A GCS (255/190) on its own UDP socket; the vehicle is started with --gcs pointing here."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.rx = mavlink2.MAVLink(None)
        self.rx.robust_parsing = True
        self.latest: dict[str, mavlink2.MAVLink_message] = {}
        self.acks: list[mavlink2.MAVLink_message] = []
        self.texts: list[str] = []
        self.vehicle_addr: tuple[str, int] | None = None
        self._last_hb = 0.0

    def close(self) -> None:
        self.sock.close()

    def send(self, msg) -> None:
        assert self.vehicle_addr is not None
        self.sock.sendto(bytes(msg.pack(self.mav)), self.vehicle_addr)
        self.mav.seq = (self.mav.seq + 1) % 256

    def pump(self, timeout: float = 0.02) -> None:
        """Receive whatever arrives within ``timeout``; send our 1 Hz heartbeat."""
        if self.vehicle_addr and time.monotonic() - self._last_hb > 1.0:
            self._last_hb = time.monotonic()
            self.send(self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
        end = time.monotonic() + timeout
        while True:
            r, _, _ = select.select([self.sock], [], [], max(0.0, end - time.monotonic()))
            if not r:
                return
            data, addr = self.sock.recvfrom(65535)
            for m in self.rx.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA" or m.get_srcSystem() != 1:
                    continue
                self.vehicle_addr = addr
                self.latest[m.get_type()] = m
                if m.get_type() == "COMMAND_ACK":
                    self.acks.append(m)
                elif m.get_type() == "STATUSTEXT":
                    self.texts.append(m.text)

    def wait(self, what: str, pred: Callable[[], bool], timeout: float = 10.0,
             every: Callable[[], None] | None = None) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.pump()
            if pred():
                return
            if every:
                every()
        raise AssertionError(f"timed out waiting for {what}; latest={sorted(self.latest)} texts={self.texts[-5:]}")

    def command(self, command: int, *params: float, timeout: float = 5.0) -> int:
        """COMMAND_LONG with MAVSDK-style retries (confirmation += 1); returns the ACK result."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(5):
            self.acks.clear()
            self.send(self.mav.command_long_encode(1, 1, command, confirmation, *p))
            deadline = time.monotonic() + timeout / 5
            while time.monotonic() < deadline:
                self.pump()
                for a in self.acks:
                    if a.command == command:
                        return a.result
        raise AssertionError(f"no COMMAND_ACK for {command}")

    def velocity(self, vn: float, ve: float, vd: float, yaw_rate: float) -> None:
        self.send(self.mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0,
                                                                vn, ve, vd, 0, 0, 0, 0, yaw_rate))

    def rel_alt_m(self) -> float:
        g = self.latest.get("GLOBAL_POSITION_INT")
        return g.relative_alt / 1000 if g else -1.0


@pytest.fixture
def client() -> Iterator[Client]:
    c = Client()
    yield c
    c.close()


@pytest.fixture
def vehicle(client: Client) -> Iterator[subprocess.Popen]:
    proc = start_vehicle("--sysid", "1", "--port", str(free_udp_port()), "--gcs", f"127.0.0.1:{client.port}",
                         "--speedup", str(SPEEDUP))
    try:
        client.wait("first HEARTBEAT", lambda: "HEARTBEAT" in client.latest, timeout=15.0)
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)


def test_guided_flight_over_udp(client: Client, vehicle: subprocess.Popen) -> None:
    hb = client.latest["HEARTBEAT"]
    assert (hb.type, hb.autopilot, hb.custom_mode) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0)
    client.wait("GPS fix", lambda: "GPS_RAW_INT" in client.latest and client.latest["GPS_RAW_INT"].fix_type >= 3)
    assert client.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert client.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0) == M.MAV_RESULT_ACCEPTED
    client.wait("armed GUIDED heartbeat", lambda: client.latest["HEARTBEAT"].base_mode == 217)
    client.wait("10 m", lambda: client.rel_alt_m() > 9.5, timeout=20.0)
    client.wait("IN_AIR", lambda: client.latest["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_IN_AIR)

    start = client.latest["LOCAL_POSITION_NED"]
    yaw0 = client.latest["ATTITUDE"].yaw
    t0 = time.monotonic()
    client.wait("moved 8 m north", lambda: client.latest["LOCAL_POSITION_NED"].x - start.x > 8.0, timeout=15.0,
                every=lambda: client.velocity(2.0, 0.0, 0.0, 0.3))
    assert time.monotonic() - t0 < 15.0
    pos = client.latest["LOCAL_POSITION_NED"]
    assert abs(pos.y - start.y) < 1.5 and abs(pos.z - start.z) < 1.0
    dyaw = math.remainder(client.latest["ATTITUDE"].yaw - yaw0, math.tau)
    assert dyaw > 0.3, "yaw rate positive = clockwise"
    assert client.latest["POSITION_TARGET_LOCAL_NED"].type_mask == 0x0FC7

    client.wait("stopped", lambda: math.hypot(client.latest["LOCAL_POSITION_NED"].vx,
                                              client.latest["LOCAL_POSITION_NED"].vy) < 0.2,
                timeout=15.0, every=lambda: client.velocity(0.0, 0.0, 0.0, 0.0))
    assert client.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    client.wait("landed and disarmed", lambda: (client.latest["HEARTBEAT"].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
                                                == 0 and client.latest["EXTENDED_SYS_STATE"].landed_state
                                                == M.MAV_LANDED_STATE_ON_GROUND), timeout=30.0)
    assert client.rel_alt_m() < 0.2
    assert client.latest["HEARTBEAT"].custom_mode == 9
    assert vehicle.poll() is None


def test_garbage_over_udp_then_still_answers(client: Client, vehicle: subprocess.Popen) -> None:
    assert client.command(31337) == M.MAV_RESULT_UNSUPPORTED
    rng = random.Random(7)
    hb = bytes(client.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(client.mav))
    for i in range(10_000):
        if i % 2:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280)))
        else:
            b = bytearray(hb)
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            data = bytes(b)
        client.sock.sendto(data, client.vehicle_addr)
        if i % 500 == 0:
            client.pump(0.0)
    client.wait("heartbeats after garbage", lambda: vehicle.poll() is None and "HEARTBEAT" in client.latest)
    assert client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == M.MAV_RESULT_ACCEPTED
    assert client.command(31337) == M.MAV_RESULT_UNSUPPORTED
    assert vehicle.poll() is None


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_shuts_down_cleanly(client: Client, vehicle: subprocess.Popen, sig: int) -> None:
    vehicle.send_signal(sig)
    out, err = vehicle.communicate(timeout=10)
    assert vehicle.returncode == 0
    assert "stopped" in out and "sysid 1" in out
    assert "Traceback" not in err


def _one_line_error(*args: str) -> str:
    proc = start_vehicle(*args)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vehicle_sim: error:"), err
    return lines[0]


def test_bad_command_lines_exit_2(tmp_path) -> None:
    assert "1..250" in _one_line_error("--sysid", "0")
    assert "1..250" in _one_line_error("--sysid", "251")
    assert "--sysid" in _one_line_error("--sysid", "one")
    assert "--home" in _one_line_error("--home", "1,2,3")
    assert "--home" in _one_line_error("--home", "95,0,0,0")
    assert "--gcs" in _one_line_error("--gcs", "nohostport")
    assert "--speedup" in _one_line_error("--speedup", "0")
    bad = tmp_path / "bad.toml"
    bad.write_text("[params]\nNO_SUCH_PARAM = 1\n")
    assert "bad.toml" in (line := _one_line_error("--config", str(bad))) and "NO_SUCH_PARAM" in line
    bad.write_text("[params]\nGUID_TIMEOUT = 99\n")
    assert "GUID_TIMEOUT" in _one_line_error("--config", str(bad))
    bad.write_text("[params]\nGUID_TIMEOUT = 'fast'\n")
    assert "GUID_TIMEOUT" in _one_line_error("--config", str(bad))
    bad.write_text("[parameters]\nGUID_TIMEOUT = 1\n")
    assert "parameters" in _one_line_error("--config", str(bad))
    bad.write_text("[params\n")
    assert "bad.toml" in _one_line_error("--config", str(bad))
    assert "missing.toml" in _one_line_error("--config", str(tmp_path / "missing.toml"))
    assert "FOO" in _one_line_error("--param", "FOO=1")


def test_port_in_use_exits_2() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", 0))
        port = s.getsockname()[1]
        assert str(port) in _one_line_error("--port", str(port))


def test_help_documents_every_flag() -> None:
    out = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", "--help"], capture_output=True, text=True,
                         timeout=20, check=True).stdout
    for flag in ("--sysid", "--gcs", "--port", "--home", "--speedup", "--config", "--param", "--seed"):
        assert flag in out


def test_config_file_applies_parameters(client: Client, tmp_path) -> None:
    cfg = tmp_path / "v.toml"
    cfg.write_text("[params]\nFOLL_SYSID = 3\nGUID_TIMEOUT = 1.5\n")
    proc = start_vehicle("--sysid", "1", "--port", str(free_udp_port()), "--gcs", f"127.0.0.1:{client.port}",
                         "--config", str(cfg), "--param", "GUID_TIMEOUT=2.5")
    try:
        client.wait("HEARTBEAT", lambda: "HEARTBEAT" in client.latest, timeout=15.0)
        values: dict[str, float] = {}
        for name in ("FOLL_SYSID", "GUID_TIMEOUT"):
            client.send(client.mav.param_request_read_encode(1, 1, name.encode(), -1))
            client.wait(name, lambda n=name: (v := client.latest.get("PARAM_VALUE")) is not None and v.param_id == n)
            values[name] = client.latest["PARAM_VALUE"].param_value
        assert values == {"FOLL_SYSID": 3.0, "GUID_TIMEOUT": 2.5}
    finally:
        proc.kill()
        proc.communicate(timeout=10)
