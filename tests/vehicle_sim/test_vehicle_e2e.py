"""End to end over real UDP on 127.0.0.1: a `vehicle_sim` process and a raw pymavlink client.

No sleeps for correctness: every wait polls telemetry against a wall-clock deadline.
"""

from __future__ import annotations

import contextlib
import math
import random
import signal
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.procs import Child
from tests.support.vsim_wire import Client, has_position_estimate, start_vehicle

M = mavlink2
pytestmark = pytest.mark.e2e


def test_guided_flight_over_udp(client: Client, vehicle_proc: Child) -> None:
    hb = client.latest["HEARTBEAT"]
    assert (hb.type, hb.autopilot, hb.custom_mode) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0)
    client.wait("EKF position estimate", lambda: has_position_estimate(client.latest))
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
    assert vehicle_proc.poll() is None


def test_garbage_over_udp_then_still_answers(client: Client, vehicle_proc: Child) -> None:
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
    client.wait("heartbeats after garbage", lambda: vehicle_proc.poll() is None and "HEARTBEAT" in client.latest)
    assert client.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == M.MAV_RESULT_ACCEPTED
    assert client.command(31337) == M.MAV_RESULT_UNSUPPORTED
    assert vehicle_proc.poll() is None


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_shuts_down_cleanly(client: Client, vehicle_proc: Child, sig: int) -> None:
    vehicle_proc.send_signal(sig)
    assert vehicle_proc.finish(10) == 0, vehicle_proc.err
    out, err = vehicle_proc.out, vehicle_proc.err
    assert "stopped" in out and "sysid 1" in out
    assert "Traceback" not in err


def _one_line_error(*args: str) -> str:
    with start_vehicle(*args) as proc:
        return _the_error_line(proc)


def _the_error_line(proc: Child) -> str:
    """A vehicle_sim that exited 2 with one line on stderr naming what was wrong: that line."""
    assert proc.finish(20) == 2, proc.output
    err = proc.err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vehicle_sim: error:"), err
    return lines[0]


def test_bad_command_lines_exit_2(tmp_path) -> None:
    def bad(case: str, text: str) -> str:   # each case's own file, every one named bad.toml
        (tmp_path / case).mkdir()
        (path := tmp_path / case / "bad.toml").write_text(text)
        return str(path)
    # (arguments, what the one error line must name); all started at once: each case is a process start-up
    cases = [
        (("--sysid", "0"), ("1..250",)),
        (("--sysid", "251"), ("1..250",)),
        (("--sysid", "one"), ("--sysid",)),
        (("--home", "1,2,3"), ("--home",)),
        (("--home", "95,0,0,0"), ("--home",)),
        (("--gcs", "nohostport"), ("--gcs",)),
        (("--speedup", "0"), ("--speedup",)),
        (("--config", bad("unknown", "[params]\nNO_SUCH_PARAM = 1\n")), ("bad.toml", "NO_SUCH_PARAM")),
        (("--config", bad("range", "[params]\nGUID_TIMEOUT = 99\n")), ("GUID_TIMEOUT",)),
        (("--config", bad("type", "[params]\nGUID_TIMEOUT = 'fast'\n")), ("GUID_TIMEOUT",)),
        (("--config", bad("table", "[parameters]\nGUID_TIMEOUT = 1\n")), ("parameters",)),
        (("--config", bad("syntax", "[params\n")), ("bad.toml",)),
        (("--config", str(tmp_path / "missing.toml")), ("missing.toml",)),
        (("--param", "FOO=1"), ("FOO",)),
    ]
    with contextlib.ExitStack() as stack:
        procs = [stack.enter_context(start_vehicle(*args)) for args, _ in cases]
        for (args, names), proc in zip(cases, procs, strict=True):
            line = _the_error_line(proc)
            assert all(n in line for n in names), (args, line)


def test_port_in_use_exits_2() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", 0))
        port = s.getsockname()[1]
        assert str(port) in _one_line_error("--port", str(port))


def test_help_documents_every_flag() -> None:
    out = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", "--help"], capture_output=True, text=True,
                         timeout=20, check=True).stdout
    for flag in ("--sysid", "--gcs", "--port", "--home", "--speedup", "--config", "--param", "--seed", "--log-level",
                 "--debug"):
        assert flag in out


def test_config_file_applies_parameters(client: Client, tmp_path) -> None:
    cfg = tmp_path / "v.toml"
    cfg.write_text("[params]\nFOLL_SYSID = 3\nGUID_TIMEOUT = 1.5\n")
    with start_vehicle("--sysid", "1", "--port", "0", "--gcs", f"127.0.0.1:{client.port}",
                       "--config", str(cfg), "--param", "GUID_TIMEOUT=2.5"):
        client.wait("HEARTBEAT", lambda: "HEARTBEAT" in client.latest, timeout=15.0)
        values: dict[str, float] = {}
        for name in ("FOLL_SYSID", "GUID_TIMEOUT"):
            client.send(client.mav.param_request_read_encode(1, 1, name.encode(), -1))
            client.wait(name, lambda n=name: (v := client.latest.get("PARAM_VALUE")) is not None and v.param_id == n)
            values[name] = client.latest["PARAM_VALUE"].param_value
        assert values == {"FOLL_SYSID": 3.0, "GUID_TIMEOUT": 2.5}


def test_readme_home_with_a_negative_latitude_and_a_gcs_host_name() -> None:
    """The README's `vehicle_sim --sysid 2 --home -35.363262,149.165300,584,0` (no '='; sysid 1 here,
    the one the test client hears), sending to `localhost`, a name resolved at start: the vehicle
    is where --home says."""
    client = Client()
    proc = start_vehicle("--sysid", "1", "--home", "-35.363262,149.165300,584,0", "--gcs", f"localhost:{client.port}",
                         "--port", "0", "--bind", "127.0.0.1")
    try:
        # Before the EKF origin is set (start-up) ArduCopter reports lat = lon = 0.
        client.wait("position", lambda: "GLOBAL_POSITION_INT" in client.latest
                    and client.latest["GLOBAL_POSITION_INT"].lat != 0, timeout=15.0)
        pos = client.latest["GLOBAL_POSITION_INT"]
        assert abs(pos.lat - (-353632620)) < 20 and abs(pos.lon - 1491653000) < 20, pos
    finally:
        proc.stop(grace_s=20)  # SIGTERM: a clean exit
        client.close()
    assert proc.returncode == 0, proc.err
    assert "-> 127.0.0.1:" in proc.out, proc.out  # the output as resolved at start


def test_gcs_host_that_does_not_resolve_exits_2() -> None:
    line = _one_line_error("--gcs", "nosuchhost.invalid:14550", "--port", "0")
    assert "--gcs nosuchhost.invalid:14550: cannot resolve host" in line, line
    assert "latitude" in _one_line_error("--home", "-95,0,0,0")  # a negative value still reaches the check
