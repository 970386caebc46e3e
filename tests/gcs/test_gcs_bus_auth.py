"""The authenticated fleet bus: loopback by default, authentication beyond it, read-only observers.

Unit tests for the checks (``gcs.bus.auth``), the CLI's one-line refusal, and end-to-end tests
with a real station bus (``GcsBus``, its own zenoh session on 127.0.0.1) and peers as separate
processes (``bus_auth_client.py``): with user/password and with mutual TLS (throwaway certificates
made with ``openssl`` in the test), an unauthenticated peer sees nothing and commands nothing, an
observer sees the fleet but its command is refused (and never reaches the station), a commander
commands.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import shutil
import subprocess
import sys
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from gcs.bus.auth import BusAuth, BusAuthError, access_control, check_listen, is_loopback
from gcs.bus.node import BusConfig, GcsBus, SnapshotBoard
from gcs.cli import main as gcs_main
from gcs.cli import parse_options
from tests.gcs.test_gcs_bus import RecordingSink, vstate
from tests.support.procs import free_port
from tests.support.wait import eventually_async

HERE = Path(__file__).parent
FLEET = "sec"


# ---------------------------------------------------------------------------------------------
# the checks


@pytest.mark.parametrize(("ep", "loop"), [
    ("tcp/127.0.0.1:7447", True), ("tcp/127.1.2.3:7447", True), ("tcp/[::1]:7447", True),
    ("tcp/localhost:7447", True), ("tls/127.0.0.1:7447#iface=lo", True),
    ("tcp/0.0.0.0:7447", False), ("tcp/[::]:7447", False), ("tcp/192.168.1.5:7447", False),
    ("tls/gcs.example.org:7447", False), ("udp/10.0.0.1:7447", False),
])
def test_loopback_endpoints(ep: str, loop: bool) -> None:
    assert is_loopback(ep) is loop


def users_file(tmp_path: Path, text: str = "alice:apass\nbob:bpass\n") -> str:
    p = tmp_path / "users.txt"
    p.write_text(text)
    return str(p)


def test_listening_beyond_loopback_needs_authentication(tmp_path: Path) -> None:
    check_listen(("tcp/127.0.0.1:7447",), BusAuth())  # loopback: as before
    with pytest.raises(BusAuthError, match=r"tcp/0\.0\.0\.0:7447 is not loopback: refusing to listen without"):
        BusConfig(listen=("tcp/0.0.0.0:7447",))
    with pytest.raises(BusAuthError, match="tls/ needs --bus-tls-ca"):
        BusConfig(listen=("tls/127.0.0.1:7447",))
    auth = BusAuth(users_file=users_file(tmp_path), commanders=("alice",))
    BusConfig(listen=("tcp/0.0.0.0:7447",), auth=auth)  # user/password: every link authenticates


def test_auth_needs_roles_and_roles_need_auth(tmp_path: Path) -> None:
    with pytest.raises(BusAuthError, match="name who may command"):
        BusConfig(listen=("tcp/0.0.0.0:7447",), auth=BusAuth(users_file=users_file(tmp_path)))
    with pytest.raises(BusAuthError, match="need bus authentication"):
        BusConfig(auth=BusAuth(observers=("bob",)))
    with pytest.raises(BusAuthError, match="no user 'carol'"):
        BusAuth(users_file=users_file(tmp_path), commanders=("carol",))
    with pytest.raises(BusAuthError, match="both a commander and an observer"):
        BusAuth(users_file=users_file(tmp_path), commanders=("bob",), observers=("bob",))


def test_bad_files_are_one_line(tmp_path: Path) -> None:
    with pytest.raises(BusAuthError, match=r"--bus-users: .*nope\.txt: no such file"):
        BusAuth(users_file=str(tmp_path / "nope.txt"))
    with pytest.raises(BusAuthError, match="line 2: expected 'user:password'"):
        BusAuth(users_file=users_file(tmp_path, "alice:apass\nbob\n"))
    creds = tmp_path / "c.txt"
    creds.write_text("alice\n")
    with pytest.raises(BusAuthError, match="expected one line 'user:password'"):
        BusAuth(credentials_file=str(creds))
    creds.write_bytes(b"\xff\xfe:x\n")
    with pytest.raises(BusAuthError, match="not UTF-8"):
        BusAuth(credentials_file=str(creds))
    with pytest.raises(BusAuthError, match="needs all three files"):
        BusAuth(tls_ca_file=str(creds))


def test_access_control_grants_commands_only_to_commanders() -> None:
    acl = access_control("f", ("alice",), ("bob",))
    assert acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    granted = {p["id"]: set(p["rules"]) for p in acl["policies"]}
    assert "command-in" in granted["commanders"] and "command-in" not in granted["observers"]
    assert rules["command-in"]["messages"] == ["query"] and rules["command-in"]["key_exprs"] == ["skein/f/cmd/**"]
    observer_msgs = {m for r in granted["observers"] for m in rules[r]["messages"]}
    assert not observer_msgs & {"query", "declare_queryable"}
    assert "put" not in rules["watch-in"]["messages"]  # nobody may publish into the fleet's keys


def test_cli_refuses_an_open_bus_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    rc = gcs_main(["--headless", "--bus", "--bus-listen", "tcp/0.0.0.0:7447"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and "not loopback: refusing to listen without authentication" in err


def test_cli_and_config_build_the_auth(tmp_path: Path) -> None:
    (tmp_path / "users.txt").write_text("ops:secret\nviewer:v\n")
    cfg = tmp_path / "c.toml"
    default = (Path(__file__).parents[2] / "gcs" / "default.toml").read_text()
    cfg.write_text(default + '\n[bus]\nusers_file = "users.txt"\ncommanders = ["ops"]\nobservers = ["viewer"]\n')
    _, opts, _ = parse_options(["--headless", "--config", str(cfg), "--bus", "--bus-listen", "tcp/0.0.0.0:7447"])
    assert opts.bus is not None and opts.bus.secured
    assert opts.bus.auth.users_file == str(tmp_path / "users.txt")  # relative to the config file
    assert opts.bus.auth.commanders == ("ops",) and opts.bus.auth.observers == ("viewer",)


# ---------------------------------------------------------------------------------------------
# end to end: a station bus and peers in other processes


@contextlib.asynccontextmanager
async def station_bus(listen: str, auth: BusAuth,
                      connect: tuple[str, ...] = ()) -> AsyncIterator[tuple[GcsBus, RecordingSink]]:
    board = SnapshotBoard()
    board.set_vehicle(vstate(1))
    sink = RecordingSink()
    bus = GcsBus(board, sink, BusConfig(fleet=FLEET, listen=(listen,), connect=connect, auth=auth))
    bus.open()
    task = asyncio.create_task(bus.run(0.05))
    try:
        yield bus, sink
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        bus.close()


async def peer(endpoint: str, *flags: str, wait_s: float = 4.0) -> dict:
    """One bus peer in its own process; its JSON line."""
    cmd = [sys.executable, str(HERE / "bus_auth_client.py"), endpoint, FLEET, str(wait_s), *flags]
    proc = await asyncio.to_thread(subprocess.run, cmd, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def assert_commands(out: dict) -> None:
    assert out["seen"] and out["sysids"] == [1], out
    assert out["reply"]["ok"], out


def assert_watches_only(out: dict) -> None:
    assert out["seen"] and out["sysids"] == [1] and out["gcs_alive"], out
    assert not out["reply"]["ok"] and out["reply"]["error"].startswith("refused:"), out


def assert_sees_nothing(out: dict) -> None:
    if "open_error" in out:
        return
    assert not out["seen"] and out["sysids"] == [] and not out["gcs_alive"], out
    assert not out["reply"]["ok"], out


@pytest.mark.e2e
@pytest.mark.asyncio
async def test_user_password_bus(tmp_path: Path) -> None:
    users = users_file(tmp_path, "ops:ops-secret\nviewer:viewer-secret\nidle:idle-secret\n")
    creds = {}
    for user, password in (("ops", "ops-secret"), ("viewer", "viewer-secret"), ("idle", "idle-secret"),
                           ("ops", "wrong")):
        f = tmp_path / f"{user}-{password}.txt"
        f.write_text(f"{user}:{password}\n")
        creds[(user, password)] = str(f)
    port = free_port()
    listen = f"tcp/0.0.0.0:{port}"  # beyond loopback: allowed because every peer must log in
    ep = f"tcp/127.0.0.1:{port}"
    auth = BusAuth(users_file=users, commanders=("ops",), observers=("viewer",))
    async with station_bus(listen, auth) as (_bus, sink):
        observer, stranger, wrong, idle = await asyncio.gather(
            peer(ep, "--bus-credentials", creds[("viewer", "viewer-secret")]),
            peer(ep, wait_s=2.0),
            peer(ep, "--bus-credentials", creds[("ops", "wrong")], wait_s=2.0),
            peer(ep, "--bus-credentials", creds[("idle", "idle-secret")], wait_s=2.0))
        assert_watches_only(observer)
        for out in (stranger, wrong, idle):
            assert_sees_nothing(out)
        assert sink.requests == []  # nothing but a commander's command reaches the station
        commander = await peer(ep, "--bus-credentials", creds[("ops", "ops-secret")])
        assert_commands(commander)
        assert [(r.verb, r.sysid) for r in sink.requests] == [("land", 1)]


def make_pki(d: Path) -> dict[str, tuple[str, str]]:
    """A throwaway CA and certificates (CN gcs, ops, viewer), plus a self-signed 'ops' impostor."""
    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True, timeout=30)

    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    run("req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "1", "-subj", "/CN=skein test CA")
    (d / "san.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    out = {}
    for cn in ("gcs", "ops", "viewer"):
        run("req", *ec, "-keyout", f"{cn}.key", "-out", f"{cn}.csr", "-subj", f"/CN={cn}")
        run("x509", "-req", "-in", f"{cn}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
            "-out", f"{cn}.pem", "-days", "1", "-extfile", "san.cnf")
        out[cn] = (str(d / f"{cn}.pem"), str(d / f"{cn}.key"))
    run("req", "-x509", *ec, "-keyout", "fake.key", "-out", "fake.pem", "-days", "1", "-subj", "/CN=ops")
    out["impostor"] = (str(d / "fake.pem"), str(d / "fake.key"))
    return out


@pytest.mark.e2e
@pytest.mark.asyncio
@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl to make throwaway certificates")
async def test_mutual_tls_bus(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    certs = make_pki(tmp_path)
    ca = str(tmp_path / "ca.pem")
    port = free_port()
    ep = f"tls/127.0.0.1:{port}"
    auth = BusAuth(tls_ca_file=ca, tls_cert_file=certs["gcs"][0], tls_key_file=certs["gcs"][1],
                   commanders=("ops",), observers=("viewer",))

    def tls(who: str) -> list[str]:
        return ["--bus-tls-ca", ca, "--bus-tls-cert", certs[who][0], "--bus-tls-key", certs[who][1]]

    caplog.set_level(logging.INFO, logger="gcs.bus.server")
    async with station_bus(f"tls/0.0.0.0:{port}", auth) as (_bus, sink):
        observer, impostor, plain = await asyncio.gather(
            peer(ep, *tls("viewer")), peer(ep, *tls("impostor"), wait_s=2.0),
            peer(f"tcp/127.0.0.1:{port}", wait_s=2.0))
        assert_watches_only(observer)
        assert_sees_nothing(impostor)  # a certificate the CA did not sign, with a commander's CN
        assert_sees_nothing(plain)  # plain TCP to the TLS port
        assert sink.requests == []
        commander = await peer(ep, *tls("ops"))
        assert_commands(commander)
        assert [(r.verb, r.sysid) for r in sink.requests] == [("land", 1)]
    joined = [r.getMessage() for r in caplog.records if "joined as" in r.getMessage()]
    assert any("'viewer' (watch only: its commands are refused)" in m for m in joined), joined
    assert any("'ops' (may command)" in m for m in joined), joined


@pytest.mark.e2e
@pytest.mark.asyncio
async def test_the_in_process_tui_needs_no_credentials_on_a_secured_bus(tmp_path: Path) -> None:
    """Plain ``gcs`` with an authenticated bus: its own TUI shares the station's session, so it
    sees the fleet and its commands are answered, while the bus admits only logged-in peers."""
    from gcs.bus.schema import CommandRequest
    from gcs.config import load_config
    from gcs.shell.station import GroundStation, RunOptions
    from gcs.shell.with_app import run_station_with_app

    auth = BusAuth(users_file=users_file(tmp_path), commanders=("alice",))
    bus = BusConfig(fleet=FLEET, listen=(f"tcp/0.0.0.0:{free_port()}",), auth=auth)
    opts = RunOptions(speedup=5.0, log_dir=tmp_path / "run", listen="udpin:127.0.0.1:0",
                      spawn=True, bus=bus, operator=True)
    station = GroundStation(load_config(None), opts, printer=lambda _line: None)
    seen: dict = {}

    class App:
        def __init__(self, client) -> None:
            self.client = client
            self.return_value = None

        def exit(self, result=None) -> None:
            self.return_value = result

    async def script(app: App) -> None:
        await eventually_async(lambda: (s := app.client.snapshot()).gcs_alive and len(s.vehicles) == 3, 30,
                               "the station and its three vehicles on the bus", poll_s=0.05)
        seen["vehicles"] = sorted(app.client.snapshot().vehicles)
        seen["reply"] = await app.client.send(CommandRequest(verb="start_formation"), timeout_s=10)
        app.exit(None)

    result = await asyncio.wait_for(run_station_with_app(station, App, script), 90)
    assert result is not None
    assert seen["vehicles"] == [1, 2, 3], seen
    reply = seen["reply"]
    # The mission itself answered (the fleet is on the ground: no formation yet), not the bus.
    assert not reply.ok and reply.error and not reply.error.startswith(("refused:", "no ground station", "no reply",
                                                                        "bus error")), reply
