"""Errors that can be seen: the rate-limited drop log, handler failures, ``--log-level``/``--debug``.

Byte-level and in-process (fake clocks, no sockets) except the ``e2e`` ones at the end.
"""

from __future__ import annotations

import io
import logging
import socket
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

import gcs.shell.station as station
import gcs.shell.with_app as with_app
from gcs import cli
from gcs.logs import QUIET_LIBRARIES, configure_logging, logging_to
from gcs.mavlink.commands import CommandSpec
from gcs.mavlink.drops import DropKind
from gcs.mavlink.link import LinkConfig, LinkManager
from gcs.shell.udp import TIMER_PEER, UdpLink
from gcs.tui.__main__ import HeldRecords, tui_main
from mavwire import key_from_passphrase
from tests.support.procs import free_port
from tests.support.wire import fake_vehicle, heartbeat, packet

LINK_LOGGER = "gcs.mavlink.link"
PEER = ("10.0.0.5", 14561)


@pytest.fixture
def restore_logging():
    """``cli.main`` configures the root logger as a program does; put it back afterwards."""
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    quiet = {name: logging.getLogger(name).level for name in QUIET_LIBRARIES}
    yield
    root.handlers[:] = handlers
    root.setLevel(level)
    for name, lvl in quiet.items():
        logging.getLogger(name).setLevel(lvl)


def _bad_crc(sysid: int = 1) -> bytes:
    buf = bytearray(heartbeat(fake_vehicle(sysid)))
    buf[-1] ^= 0xFF
    return bytes(buf)


def _link_records(caplog) -> list[logging.LogRecord]:
    return [r for r in caplog.records if r.name == LINK_LOGGER]


# -- the drop log ---------------------------------------------------------------------------------
def test_a_flood_of_bad_datagrams_gives_one_line_then_one_with_the_count(caplog):
    caplog.set_level(logging.INFO, logger=LINK_LOGGER)
    link = LinkManager(LinkConfig(streams=()))
    for i in range(100):  # 100 bad CRCs in 4.95 s
        assert link.receive(PEER, _bad_crc(), i * 0.05, datagram=True) == []
    (first,) = _link_records(caplog)
    assert first.levelno == logging.WARNING
    assert first.getMessage().startswith(f"{DropKind.BAD_CRC}: 1 packet dropped from {PEER!r}")
    caplog.clear()
    link.tick(4.99)
    assert _link_records(caplog) == []  # not yet 5 s since the first line
    link.tick(5.0)  # the traffic stopped: the waiting count still comes out
    (second,) = _link_records(caplog)
    assert f"{DropKind.BAD_CRC}: 99 packets dropped from {PEER!r} in the last 5.0 s" in second.getMessage()
    assert "invalid MAVLink CRC" in second.getMessage()
    assert link.drop_log.totals[(PEER, DropKind.BAD_CRC)] == 100
    assert link.codec(PEER).stats.rx_bad_crc == 100 and link.codec(PEER).stats.rx_bad_data == 100
    caplog.clear()
    link.tick(60.0)
    assert _link_records(caplog) == []  # nothing pending, nothing said


def test_lines_are_per_peer_and_kind(caplog):
    caplog.set_level(logging.INFO, logger=LINK_LOGGER)
    link = LinkManager(LinkConfig(streams=()))
    v = fake_vehicle(1)
    unknown = bytearray(packet(v, v.heartbeat_encode(2, 3, 0, 0, 4)))
    unknown[7:10] = (0xEE, 0xEE, 0x0E)  # a message id no dialect has
    for t in (0.0, 0.1, 0.2):
        link.receive(PEER, _bad_crc(), t, datagram=True)
        link.receive("B", _bad_crc(), t, datagram=True)
        link.receive(PEER, bytes(unknown), t, datagram=True)
        link.receive(PEER, heartbeat(v)[:9], t, datagram=True)  # cut short
    kinds = {(r.args[0], r.args[2]) for r in _link_records(caplog)}  # args: kind, what, peer
    assert kinds == {(DropKind.BAD_CRC, PEER), (DropKind.BAD_CRC, "B"), (DropKind.UNKNOWN_ID, PEER),
                     (DropKind.TRUNCATED, PEER)}
    assert len(_link_records(caplog)) == 4  # three of each, one line each
    levels = {r.args[0]: r.levelno for r in _link_records(caplog)}
    assert levels[DropKind.UNKNOWN_ID] == logging.INFO  # maybe another dialect's message, not an error
    # A truncated datagram does not swallow the next one: its packet still decodes.
    assert [m.get_type() for m in link.receive(PEER, heartbeat(v), 0.3, datagram=True)] == ["HEARTBEAT"]


def test_signing_rejects_are_rate_limited_and_still_warned_once(caplog):
    caplog.set_level(logging.INFO, logger=LINK_LOGGER)
    link = LinkManager(LinkConfig(signing_key=key_from_passphrase("k")), signing_clock=lambda: 1_800_000_000.0)
    v = fake_vehicle(1)
    for i in range(50):
        assert link.receive(PEER, heartbeat(v), i * 0.01) == []
    (warning,) = link.pop_warnings()  # the operator's line, once per peer and kind
    assert "unsigned" in warning
    (line,) = _link_records(caplog)
    assert line.getMessage().startswith(f"{DropKind.UNSIGNED}: 1 packet dropped")
    link.tick(6.0)
    assert "49 packets dropped" in _link_records(caplog)[-1].getMessage()
    assert link.drop_log.totals[(PEER, DropKind.UNSIGNED)] == 50


# -- failing handlers -----------------------------------------------------------------------------
class _BrokenTimesyncLink(LinkManager):
    """A link whose TIMESYNC handler has a bug."""

    def _on_timesync(self, peer_id, msg, now_s):
        raise ZeroDivisionError("bug in the handler")


def test_a_link_handler_exception_is_logged_and_counted_not_raised(caplog):
    caplog.set_level(logging.INFO, logger=LINK_LOGGER)
    link = _BrokenTimesyncLink(LinkConfig(streams=()))
    v = fake_vehicle(1)
    data = heartbeat(v) + packet(v, v.timesync_encode(0, 123)) + packet(v, v.attitude_encode(1, 0, 0, 0, 0, 0, 0))
    for t in (0.0, 0.5, 1.0):
        msgs = link.receive(PEER, data, t)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT", "TIMESYNC", "ATTITUDE"]  # all still delivered
    assert "ATTITUDE" in link.vehicle(1).latest  # the messages after the failing one were handled
    (line,) = _link_records(caplog)
    assert line.levelno == logging.ERROR and line.exc_info is None  # traceback only at DEBUG
    assert line.getMessage().startswith(f"{DropKind.HANDLER_ERROR}: 1 failure on {PEER!r}")
    assert "TIMESYNC from sysid 1: ZeroDivisionError: bug in the handler" in line.getMessage()
    assert link.drop_log.totals[(PEER, DropKind.HANDLER_ERROR)] == 3


def test_with_debug_the_handler_line_carries_the_traceback(caplog):
    caplog.set_level(logging.DEBUG, logger=LINK_LOGGER)
    link = _BrokenTimesyncLink(LinkConfig(streams=()))
    v = fake_vehicle(1)
    link.receive(PEER, packet(v, v.timesync_encode(0, 123)), 0.0)
    (line,) = _link_records(caplog)
    assert line.exc_info is not None and line.exc_info[0] is ZeroDivisionError
    assert "Traceback" in caplog.text


def test_a_failing_command_callback_does_not_stop_the_others(caplog):
    caplog.set_level(logging.INFO, logger="gcs.mavlink.commands")
    link = LinkManager(LinkConfig(streams=()))
    v = fake_vehicle(1)
    link.receive(PEER, heartbeat(v), 0.0)
    txn = link.submit_command(1, CommandSpec.make(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0)
    seen = []
    txn.add_done_callback(lambda t: 1 / 0)
    txn.add_done_callback(lambda t: seen.append(t.accepted))
    ack = packet(v, v.command_ack_encode(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, mavlink2.MAV_RESULT_ACCEPTED))
    link.receive(PEER, ack, 0.1)
    assert seen == [True] and txn.accepted
    assert any("done callback raised ZeroDivisionError" in r.getMessage() for r in caplog.records)
    assert link.commands.in_flight() == []  # the queue moved on


def test_udp_shell_counts_a_raising_on_message_and_carries_on(caplog):
    caplog.set_level(logging.INFO, logger=LINK_LOGGER)
    link = LinkManager(LinkConfig(streams=()))
    got = []

    def on_message(msg):
        if msg.get_type() == "HEARTBEAT":
            raise KeyError("fleet bug")
        got.append(msg.get_type())

    now = [0.0]
    udp = UdpLink(link, clock=lambda: now[0], on_message=on_message)  # no transport: nothing is sent
    v = fake_vehicle(1)
    for i in range(20):
        now[0] = i * 0.1
        udp.datagram_received(heartbeat(v) + packet(v, v.attitude_encode(1, 0, 0, 0, 0, 0, 0)), PEER)
    assert got == ["ATTITUDE"] * 20
    assert link.drop_log.totals[(PEER, DropKind.HANDLER_ERROR)] == 20
    (line,) = _link_records(caplog)
    assert "HEARTBEAT from sysid 1: KeyError" in line.getMessage()


def test_udp_ticker_survives_a_failing_tick(caplog):
    caplog.set_level(logging.INFO, logger=LINK_LOGGER)

    class BrokenTick(LinkManager):
        ticks = 0

        def tick(self, now_s):
            self.ticks += 1
            raise RuntimeError("timer bug")

    link = BrokenTick(LinkConfig(streams=()))
    ticker = UdpLink(link, clock=lambda: 0.0)._tick_forever(0.0)
    for _ in range(5):  # asyncio.sleep(0) only yields: the coroutine runs without a loop
        ticker.send(None)
    ticker.close()
    assert link.ticks == 5 and link.drop_log.totals[(TIMER_PEER, DropKind.TICK_ERROR)] == 5
    (line,) = _link_records(caplog)  # one line for all of them (fake clock: the same 5 s)
    assert line.levelno == logging.ERROR and "RuntimeError: timer bug" in line.getMessage()


# -- the CLI: --log-level, --debug ----------------------------------------------------------------
def _fake_run(exc: BaseException | None = None):
    def run(cfg, opts, printer):
        log = logging.getLogger("gcs.shell.station")
        log.debug("a debug record")
        log.info("an info record")
        log.warning("a warning record")
        if exc is not None:
            raise exc
        return station.MissionResult(True)

    return run


@pytest.mark.usefixtures("restore_logging")
def test_log_level_is_honoured(monkeypatch, capsys):
    monkeypatch.setattr(station, "run", _fake_run())
    assert cli.main(["--headless"]) == 0
    err = capsys.readouterr().err
    assert "a warning record" in err and "an info record" not in err  # default WARNING
    assert cli.main(["--headless", "--log-level", "info"]) == 0
    err = capsys.readouterr().err
    assert "INFO gcs.shell.station: an info record" in err and "a debug record" not in err
    assert cli.main(["--headless", "--log-level", "ERROR"]) == 0
    assert "record" not in capsys.readouterr().err
    assert cli.main(["--headless", "--debug"]) == 0
    err = capsys.readouterr().err
    assert "a debug record" in err and err.count("a warning record") == 1  # one handler, not one per call


@pytest.mark.usefixtures("restore_logging")
def test_bad_log_level_is_a_usage_error(capsys):
    assert cli.main(["--headless", "--log-level", "LOUD"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid log level 'LOUD'" in err


@pytest.mark.usefixtures("restore_logging")
@pytest.mark.parametrize(("exc", "status", "line"), [
    (RuntimeError("zenoh said no"), 1, "gcs: error: RuntimeError: zenoh said no\n"),
    (OSError(98, "Address already in use"), 2, "gcs: error: [Errno 98] Address already in use\n"),
])
def test_a_fatal_error_is_one_line_and_with_debug_a_traceback(monkeypatch, capsys, exc, status, line):
    monkeypatch.setattr(station, "run", _fake_run(exc))
    assert cli.main(["--headless", "--log-level", "CRITICAL"]) == status
    assert capsys.readouterr().err == line  # exactly as before --debug existed
    assert cli.main(["--headless", "--debug"]) == status
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "raise exc" in err
    assert f"{type(exc).__name__}: {exc}" in err.splitlines()[-1]
    assert "gcs: error:" not in err


@pytest.mark.usefixtures("restore_logging")
def test_with_the_tui_log_records_go_to_gcs_log_not_the_terminal(monkeypatch, capsys, tmp_path):
    """The TUI run's lines are held until the run directory exists (claimed only after the station
    started), then written to its gcs.log with the log records; afterwards records go to stderr."""
    seen = {}

    def fake_run_with_tui(cfg, opts):
        seen["opts"] = opts
        log = with_app.RunLog()
        log("[gcs] a progress line before the run directory exists")
        assert not (tmp_path / "gcs.log").exists()
        log.open(tmp_path)
        log("[gcs] a progress line")
        logging.getLogger("gcs.shell.station").warning("a warning while the TUI runs")
        log.close()
        return station.MissionResult(True)

    monkeypatch.setattr(cli, "_wants_tui", lambda args: True)
    monkeypatch.setattr(with_app, "run_with_tui", fake_run_with_tui)
    assert cli.main(["--log-dir", str(tmp_path)]) == 0
    assert seen["opts"].operator and seen["opts"].bus is not None and not seen["opts"].per_run_dir
    err = capsys.readouterr().err
    assert "a warning while the TUI runs" not in err
    text = (tmp_path / "gcs.log").read_text()
    assert text.index("before the run directory exists") < text.index("[gcs] a progress line\n")
    assert "WARNING gcs.shell.station: a warning while the TUI runs" in text
    logging.getLogger("gcs.shell.station").warning("after the TUI")
    assert "after the TUI" in capsys.readouterr().err  # the terminal is ours again


@pytest.mark.usefixtures("restore_logging")
def test_logging_to_redirects_and_restores():
    out, file = io.StringIO(), io.StringIO()
    configure_logging(logging.INFO, out)
    log = logging.getLogger("gcs.test")
    with logging_to(file):
        log.info("in the file")
    log.info("back out")
    log.debug("below the level")
    assert "in the file" in file.getvalue() and "in the file" not in out.getvalue()
    assert "back out" in out.getvalue() and "below the level" not in out.getvalue()


# -- gcs tui ---------------------------------------------------------------------------------------
@pytest.mark.usefixtures("restore_logging")
def test_tui_bad_options_are_one_line(capsys):
    assert tui_main(["--connect", "nonsense"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gcs tui: bad zenoh endpoint") and err.count("\n") == 1
    with pytest.raises(SystemExit) as e:
        tui_main(["--log-level", "LOUD"])
    assert e.value.code == 2


def test_tui_held_records_come_out_after_the_terminal_is_restored(capsys):
    held = HeldRecords(capacity=2)
    held.setFormatter(logging.Formatter("%(message)s"))
    for text in ("one", "two", "three"):
        held.handle(logging.LogRecord("gcs.tui", logging.WARNING, __file__, 1, text, None, None))
    assert capsys.readouterr().err == ""
    held.write_out()
    assert capsys.readouterr().err == "gcs tui: (1 earlier log records not kept)\ntwo\nthree\n"


@pytest.mark.e2e
@pytest.mark.usefixtures("restore_logging")
def test_tui_without_a_station_one_line_and_with_debug_a_traceback(capsys):
    """Client mode against a port nobody listens on: zenoh refuses at once."""
    argv = ["--mode", "client", "--connect", f"tcp/127.0.0.1:{free_port()}"]
    assert tui_main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith("gcs tui: ") and err.count("\n") == 1 and "Traceback" not in err
    assert tui_main([*argv, "--debug"]) == 1
    assert "Traceback (most recent call last)" in capsys.readouterr().err


@pytest.mark.e2e
def test_gcs_process_listener_port_taken_debug_shows_the_traceback(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        base = [sys.executable, "-m", "gcs.cli", "--headless", "--listen", f"udpin:127.0.0.1:{port}",
                "--log-dir", str(tmp_path)]
        plain = subprocess.run(base, capture_output=True, text=True, timeout=60)
        debug = subprocess.run([*base, "--debug"], capture_output=True, text=True, timeout=60)
    assert plain.returncode == debug.returncode == 2
    assert plain.stderr.startswith("gcs: error: ") and plain.stderr.count("\n") == 1
    assert "Traceback (most recent call last)" in debug.stderr and "gcs: error:" not in debug.stderr
