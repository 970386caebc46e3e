"""MAVLink 2 signing in the ground station's link core: byte level, fake clocks, pymavlink vehicles."""

from __future__ import annotations

import hashlib
import itertools
import os
import re
import tomllib

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs import cli
from gcs.config import ConfigError, GcsSection, default_config_text, load_config
from gcs.mavlink.codec import PeerCodec
from gcs.mavlink.commands import CommandSpec
from gcs.mavlink.link import LinkConfig, LinkManager
from mavwire import NEW_STREAM_MAX_BEHIND, Signing, key_from_passphrase, wall_timestamp

M = mavlink2
KEY = key_from_passphrase("swarm-passphrase")
WALL_T0 = 1_800_000_000.0
PEER = ("10.0.0.5", 14561)
OTHER_PEER = ("10.0.0.6", 14562)


class Vehicle:
    """A vehicle (sysid/compid 1) that signs with pymavlink's own implementation."""

    def __init__(self, key: bytes | None, sysid: int = 1, timestamp: int | None = None) -> None:
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
        if key is not None:
            s = self.mav.signing
            s.secret_key, s.sign_outgoing, s.link_id = key, True, 0
            s.timestamp = wall_timestamp(WALL_T0) if timestamp is None else timestamp
        self.rx = M.MAVLink(None)
        self.rx.robust_parsing = True
        if key is not None:
            self.rx.signing.secret_key = key
            self.rx.signing.timestamp = wall_timestamp(WALL_T0)

    def pack(self, msg) -> bytes:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def heartbeat(self) -> bytes:
        return self.pack(self.mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 81, 0,
                                                   M.MAV_STATE_STANDBY))

    def parse(self, data: bytes) -> list:
        return [m for m in self.rx.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]


def signing_link(key: bytes | None = KEY) -> LinkManager:
    return LinkManager(LinkConfig(signing_key=key), signing_clock=lambda: WALL_T0)


def test_signed_vehicle_is_discovered_and_everything_we_send_is_signed() -> None:
    link = signing_link()
    v = Vehicle(KEY)
    assert [m.get_type() for m in link.receive(PEER, v.heartbeat(), 0.0)] == ["HEARTBEAT"]
    assert 1 in link.vehicles
    out = link.tick(0.0)
    link.submit_command(1, CommandSpec.make(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    out += link.data_to_send()
    parsed = [m for o in out for m in v.parse(o.data)]
    assert len(parsed) == len(out) and all(m.get_signed() for m in parsed)
    assert "COMMAND_LONG" in {m.get_type() for m in parsed}
    stamps = [int.from_bytes(bytes(m.get_msgbuf()[-12:-6]), "little") for m in parsed]
    assert stamps[0] == wall_timestamp(WALL_T0)
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert link.codec(PEER).stats.rx_signing_rejects == 0
    assert link.pop_warnings() == []


def test_unsigned_vehicle_is_not_discovered_and_warned_once() -> None:
    link = signing_link()
    v = Vehicle(None)
    for t in range(5):
        assert link.receive(PEER, v.heartbeat(), float(t)) == []
    assert link.vehicles == {}
    assert link.codec(PEER).stats.rx_unsigned == 5
    warnings = link.pop_warnings()
    assert len(warnings) == 1 and "unsigned" in warnings[0] and "HEARTBEAT" in warnings[0]
    link.receive(PEER, v.heartbeat(), 6.0)
    assert link.pop_warnings() == []


def test_unsigned_radio_status_is_accepted() -> None:
    link = signing_link()
    v = Vehicle(None)
    msgs = link.receive(PEER, v.pack(v.mav.radio_status_encode(200, 190, 100, 10, 5, 0, 0)), 0.0)
    assert [m.get_type() for m in msgs] == ["RADIO_STATUS"]


def test_wrong_key_is_rejected_per_peer() -> None:
    link = signing_link()
    good, bad = Vehicle(KEY, sysid=1), Vehicle(key_from_passphrase("other"), sysid=2)
    link.receive(PEER, good.heartbeat(), 0.0)
    link.receive(OTHER_PEER, bad.heartbeat(), 0.0)
    assert set(link.vehicles) == {1}
    assert link.codec(OTHER_PEER).stats.rx_bad_signature == 1
    assert link.codec(PEER).stats.rx_signing_rejects == 0
    (warning,) = link.pop_warnings()
    assert "bad signature" in warning and "10.0.0.6" in warning


def test_replay_is_rejected() -> None:
    link = signing_link()
    v = Vehicle(KEY)
    hb = v.heartbeat()
    assert link.receive(PEER, hb, 0.0)
    assert link.receive(PEER, hb, 0.1) == []
    assert link.receive(OTHER_PEER, hb, 0.1) == []   # the same stream from another address
    assert link.codec(PEER).stats.rx_replayed == 1 and link.codec(OTHER_PEER).stats.rx_replayed == 1
    stale = Vehicle(KEY, sysid=3, timestamp=wall_timestamp(WALL_T0) - NEW_STREAM_MAX_BEHIND - 1)
    assert link.receive(PEER, stale.heartbeat(), 0.2) == []
    assert 3 not in link.vehicles


def test_link_without_key_accepts_signed_packets() -> None:
    # Without a key we do not check signatures (pymavlink's rule): a signing vehicle is still heard.
    link = signing_link(key=None)
    assert link.receive(PEER, Vehicle(KEY).heartbeat(), 0.0)
    assert link.signing is None


def test_signing_timestamps_follow_the_order_of_sending() -> None:
    """A command queued (data_to_send) while setpoints go out at once (send_to) must not carry an
    older timestamp than they do when it is finally sent: the vehicle would drop it as a replay."""
    link = signing_link()
    v = Vehicle(KEY)
    link.receive(PEER, v.heartbeat(), 0.0)
    link.data_to_send()
    link.submit_command(1, CommandSpec.make(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    sent = [link.send_to(1, M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)) for _ in range(3)]
    sent += link.data_to_send()
    stamps = [int.from_bytes(o.data[-12:-6], "little") for o in sent]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert [m.get_type() for o in sent for m in v.parse(o.data)] == ["HEARTBEAT"] * 3 + ["COMMAND_LONG"]


def test_key_never_in_reprs() -> None:
    link = signing_link()
    codec = PeerCodec(signing=Signing(KEY))
    for text in (repr(link.config), repr(link.signing), repr(codec.stats)):
        assert KEY.hex() not in text and repr(KEY) not in text
    assert hashlib.sha256(b"swarm-passphrase").digest() == KEY


# ------------------------------------------------------------------ configuration and command line
def _config_with_env(tmp_path, env_name: str):
    text = default_config_text().replace("[gcs]\n", f'[gcs]\nsigning_passphrase_env = "{env_name}"\n', 1)
    tomllib.loads(text)
    path = tmp_path / "signing.toml"
    path.write_text(text)
    return path


def test_config_signing_passphrase_env(tmp_path) -> None:
    assert load_config(_config_with_env(tmp_path, "SKEIN_KEY")).gcs.signing_passphrase_env == "SKEIN_KEY"
    assert load_config(None).gcs.signing_passphrase_env is None
    with pytest.raises(ValueError):
        GcsSection(signing_passphrase_env="A=B")
    with pytest.raises(ConfigError):
        load_config(_config_with_env(tmp_path, ""))


def _captured_options(monkeypatch, argv):
    import gcs.shell.station as runner

    seen = {}

    def fake_run(cfg, opts, printer):
        seen["opts"] = opts
        return runner.MissionResult(True)

    monkeypatch.setattr(runner, "run", fake_run)
    rc = cli.main(["--headless", *argv])
    return rc, seen.get("opts")


def test_cli_signing_key_flag_and_env(monkeypatch, tmp_path, capsys) -> None:
    rc, opts = _captured_options(monkeypatch, ["--signing-key", "swarm-passphrase"])
    assert rc == 0 and opts.signing_key == KEY and KEY.hex() not in repr(opts)
    cfg = str(_config_with_env(tmp_path, "SKEIN_TEST_SIGNING"))
    monkeypatch.setenv("SKEIN_TEST_SIGNING", "swarm-passphrase")
    rc, opts = _captured_options(monkeypatch, ["--config", cfg])
    assert rc == 0 and opts.signing_key == KEY
    monkeypatch.delenv("SKEIN_TEST_SIGNING")
    assert "SKEIN_TEST_SIGNING" not in os.environ
    rc, opts = _captured_options(monkeypatch, ["--config", cfg])
    assert rc == 2 and opts is None
    assert "SKEIN_TEST_SIGNING is not set" in capsys.readouterr().err
    rc, opts = _captured_options(monkeypatch, ["--signing-key", "k", "--spawn"])
    assert rc == 0 and opts.signing_passphrase == "k" and "'k'" not in repr(opts)
    rc, opts = _captured_options(monkeypatch, [])
    assert rc == 0 and opts.signing_key is None


@pytest.mark.e2e
def test_spawned_signed_fleet_flies(tmp_path):
    """`gcs --spawn --signing-key`: the vehicles get the key through their environment."""
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--speedup", "10", "--duration", "10",
         "--log-dir", str(tmp_path), "--listen", "udpin:127.0.0.1:0", "--signing-key", "swarm passphrase"],
        capture_output=True, text=True, timeout=120,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "MAVLink signing on" in r.stdout
    log = (tmp_path / "vehicles.log").read_text()
    assert len(re.findall(r"vehicle_sim: sysid \d+ (?:\(\w+\) )?on udp .*signing on", log)) == 3, log
    assert re.findall(r"(\d+) replayed packets", log) == ["0"] * 3, log  # we sign in the order we send
    assert "swarm passphrase" not in r.stdout + r.stderr + log


def test_cli_signing_key_file_env_and_config_key(monkeypatch, tmp_path, capsys) -> None:
    """Keys from a file or the environment (not in ps); the passphrase on the command line warns."""
    monkeypatch.delenv("SKEIN_SIGNING_KEY", raising=False)
    keyfile = tmp_path / "key.txt"
    keyfile.write_text("swarm-passphrase\n")
    keyfile.chmod(0o644)
    rc, opts = _captured_options(monkeypatch, ["--signing-key-file", str(keyfile)])
    assert rc == 0 and opts.signing_key == KEY and opts.signing_passphrase == "swarm-passphrase"
    assert f"warning: {keyfile} is accessible to other users (mode 0644): chmod 600" in capsys.readouterr().err
    keyfile.chmod(0o600)
    rc, opts = _captured_options(monkeypatch, ["--signing-key-file", str(keyfile)])
    assert rc == 0 and opts.signing_key == KEY
    assert "warning" not in capsys.readouterr().err
    rc, _ = _captured_options(monkeypatch, ["--signing-key", "swarm-passphrase"])
    assert rc == 0 and "warning: --signing-key puts the passphrase in the process list" in capsys.readouterr().err
    monkeypatch.setenv("SKEIN_SIGNING_KEY", "swarm-passphrase")
    rc, opts = _captured_options(monkeypatch, [])
    assert rc == 0 and opts.signing_key == KEY
    monkeypatch.delenv("SKEIN_SIGNING_KEY")
    cfg = tmp_path / "c.toml"  # the config's key file, relative to the config
    cfg.write_text(default_config_text().replace("[gcs]\n", '[gcs]\nsigning_key_file = "key.txt"\n', 1))
    rc, opts = _captured_options(monkeypatch, ["--config", str(cfg)])
    assert rc == 0 and opts.signing_key == KEY
    for argv, message in (
            (["--signing-key-file", str(tmp_path / "none.txt")], "--signing-key-file: .*none.txt: no such file"),
            (["--signing-key-file", str(keyfile), "--signing-key", "x"], "give one")):
        rc, opts = _captured_options(monkeypatch, argv)
        err = capsys.readouterr().err
        assert rc == 2 and opts is None and re.search(message, err) and len(err.strip().splitlines()) == 1, err
    keyfile.write_text("\n")
    rc, _ = _captured_options(monkeypatch, ["--signing-key-file", str(keyfile)])
    assert rc == 2 and "is empty" in capsys.readouterr().err
