"""End to end: ``vehicle_sim --signing-key`` over real UDP, pymavlink clients with and without the key."""

from __future__ import annotations

import hashlib
import os
import select
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import Client, has_position_estimate, start_vehicle

M = mavlink2
PASSPHRASE = "k"
pytestmark = pytest.mark.e2e


def test_signed_client_arms_unsigned_client_gets_no_ack() -> None:
    signed = Client()
    unsigned = Client()
    key = hashlib.sha256(PASSPHRASE.encode()).digest()
    s = signed.mav.signing
    s.secret_key, s.sign_outgoing, s.link_id = key, True, 0
    s.timestamp = int((time.time() - 1_420_070_400) * 100_000)
    # The signed client checks what it receives too: a vehicle sending unsigned would be dropped.
    signed.rx.signing.secret_key = key
    signed.rx.signing.timestamp = s.timestamp
    proc = start_vehicle("--sysid", "1", "--port", "0", "--gcs", f"127.0.0.1:{signed.port}",
                         "--speedup", "10", "--signing-key", PASSPHRASE)
    try:
        signed.wait("first signed HEARTBEAT", lambda: "HEARTBEAT" in signed.latest, timeout=15.0)
        assert signed.latest["HEARTBEAT"].get_signed()
        signed.wait("EKF position estimate", lambda: has_position_estimate(signed.latest))

        # Without the key: commands go to the vehicle's port, nothing comes back.
        unsigned.vehicle_addr = signed.vehicle_addr
        for confirmation in range(3):
            unsigned.send(unsigned.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, confirmation,
                                                           1, 0, 0, 0, 0, 0, 0))
        # A signed command sent after them is answered: the vehicle has read the three (commands
        # are read in arrival order) and had its chance to answer them, on loopback already queued.
        assert signed.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == M.MAV_RESULT_ACCEPTED
        r, _, _ = select.select([unsigned.sock], [], [], 0.0)
        assert not r, "the vehicle answered an unsigned client"
        assert signed.latest["HEARTBEAT"].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED == 0

        # With the key: armed.
        assert signed.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4) == M.MAV_RESULT_ACCEPTED
        assert signed.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        signed.wait("armed HEARTBEAT", lambda: signed.latest["HEARTBEAT"].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    finally:
        proc.stop(grace_s=10)  # SIGTERM: a clean exit, its counters printed
        signed.close()
        unsigned.close()
    out, err = proc.out, proc.err
    assert proc.returncode == 0, err
    assert key.hex() not in out + err
    assert "signing on" in out
    assert "dropped 3 unsigned" in out


def test_empty_signing_key_is_a_usage_error() -> None:
    r = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", "--signing-key", ""], capture_output=True,
                       text=True, timeout=20)
    assert r.returncode == 2 and "--signing-key" in r.stderr


def test_help_documents_signing_key() -> None:
    out = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", "--help"], capture_output=True, text=True,
                         timeout=20, check=True).stdout
    assert "--signing-key" in out


def test_signing_key_env_unset_is_a_usage_error() -> None:
    env = {k: v for k, v in os.environ.items() if k != "SKEIN_NO_SUCH_VAR"}
    r = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", "--sysid", "7", "--signing-key-env",
                        "SKEIN_NO_SUCH_VAR"], capture_output=True, text=True, timeout=30, env=env)
    assert r.returncode == 2
    assert r.stderr.strip() == ("vehicle_sim: error: --signing-key-env: environment variable SKEIN_NO_SUCH_VAR "
                                "is not set or empty")


def test_signing_key_from_a_file_or_the_environment(tmp_path) -> None:
    from vehicle_sim.cli import configure

    keyfile = tmp_path / "key"
    keyfile.write_text("k\n")
    args, *_ = configure(["--sysid", "7", "--signing-key-file", str(keyfile)])
    assert args.signing_key == "k"
    old = os.environ.get("SKEIN_SIGNING_KEY")
    os.environ["SKEIN_SIGNING_KEY"] = "from-env"
    try:
        args, *_ = configure(["--sysid", "7"])
        assert args.signing_key == "from-env"
    finally:
        if old is None:
            del os.environ["SKEIN_SIGNING_KEY"]
        else:
            os.environ["SKEIN_SIGNING_KEY"] = old
    r = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", "--sysid", "7", "--signing-key-file",
                        str(tmp_path / "none")], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "--signing-key-file" in r.stderr and "no such file" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
