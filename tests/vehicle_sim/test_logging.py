"""Errors that can be seen: rate-limited drop lines, logged handler failures, --log-level / --debug.

Assertions are on the log records' typed fields (logger, level, the kind and counts passed as
arguments), not on their text.
"""

from __future__ import annotations

import logging
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.vsim_wire import FakeClock, Gcs, RecordingVehicle, Sim
from vehicle_sim import cli
from vehicle_sim.ratelog import RateLimitedLog

M = mavlink2
ENDPOINT_LOGGER = "vehicle_sim.endpoint"


def _drop_records(caplog: pytest.LogCaptureFixture, kind: str) -> list[logging.LogRecord]:
    """Records of the endpoint's rate-limited log for ``kind``: args end with (kind, since last, total)."""
    return [r for r in caplog.records if r.name == ENDPOINT_LOGGER and isinstance(r.args, tuple)
            and len(r.args) >= 3 and r.args[-3] == kind]


def _counts(r: logging.LogRecord) -> tuple[object, ...]:
    """(events since the kind's last line, events in all) of a rate-limited record."""
    assert isinstance(r.args, tuple)
    return r.args[-2:]


def _bad_crc(gcs: Gcs) -> bytes:
    pkt = bytearray(gcs.pack(gcs.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)))
    pkt[-1] ^= 0xFF
    return bytes(pkt)


def test_malformed_packets_give_one_line_per_5_s_with_the_count(caplog: pytest.LogCaptureFixture,
                                                                   fake_clock: FakeClock) -> None:
    sim = Sim(log_clock=fake_clock)
    gcs = Gcs(sim)
    caplog.set_level(logging.WARNING, logger="vehicle_sim")
    for _ in range(10):
        sim.receive(_bad_crc(gcs))
        fake_clock.advance(0.1)
    assert sim.endpoint.stats.bad_data == 10
    first = _drop_records(caplog, "bad_data")
    assert [(r.levelno, _counts(r)) for r in first] == [(logging.WARNING, (1, 1))]
    fake_clock.advance(5.0)
    sim.receive(_bad_crc(gcs))
    records = _drop_records(caplog, "bad_data")
    assert len(records) == 2 and _counts(records[1]) == (10, 11)
    # Still answered afterwards: a good packet is not a drop.
    assert gcs.set_mode(M.COPTER_MODE_STABILIZE) == M.MAV_RESULT_ACCEPTED
    assert len(_drop_records(caplog, "bad_data")) == 2


def test_rate_limited_log_flush_reports_what_is_counted(caplog: pytest.LogCaptureFixture,
                                                        fake_clock: FakeClock) -> None:
    log = RateLimitedLog(logging.getLogger("vehicle_sim.test"), clock=fake_clock)
    caplog.set_level(logging.INFO, logger="vehicle_sim")
    assert log.event("send_error", logging.INFO, "dropped a packet to %s", ("h", 1)) is True
    assert log.event("send_error", logging.INFO, "dropped a packet to %s", ("h", 2)) is False
    assert log.event("recv_error", logging.INFO, "receive error") is True   # kinds are limited separately
    log.flush()
    sends = [r.args for r in caplog.records if isinstance(r.args, tuple) and r.args[-3] == "send_error"]
    assert sends == [(("h", 1), "send_error", 1, 1), (("h", 2), "send_error", 1, 2)]
    assert not log.event("x", logging.DEBUG, "below the level: not even counted")


class _BrokenSetMode(RecordingVehicle):
    def set_mode(self, mode: int) -> int:
        raise RuntimeError("a bug in set_mode")


def test_handler_exceptions_are_counted_logged_and_traced_at_debug(caplog: pytest.LogCaptureFixture) -> None:
    sim = Sim(wrap=_BrokenSetMode)
    gcs = Gcs(sim)
    caplog.set_level(logging.DEBUG, logger="vehicle_sim")
    assert gcs.set_mode(M.COPTER_MODE_GUIDED) == M.MAV_RESULT_FAILED   # still exactly one ACK
    gcs.send(gcs.mav.set_mode_encode(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, M.COPTER_MODE_GUIDED))  # no ACK
    assert sim.endpoint.stats.handler_errors == 2
    errors = _drop_records(caplog, "handler_error")
    assert errors and errors[0].levelno == logging.ERROR
    traced = [r for r in caplog.records if r.levelno == logging.DEBUG and r.exc_info is not None]
    assert len(traced) == 2 and all(r.exc_info and isinstance(r.exc_info[1], RuntimeError) for r in traced)


def test_unsigned_packets_are_logged_when_signing_is_on(caplog: pytest.LogCaptureFixture,
                                                          fake_clock: FakeClock) -> None:
    from mavwire import Signing, key_from_passphrase

    sim = Sim(log_clock=fake_clock)
    sim.endpoint.signing = Signing(key_from_passphrase("k"))
    caplog.set_level(logging.WARNING, logger="vehicle_sim")
    Gcs(sim).heartbeat()
    assert sim.endpoint.stats.rx_unsigned == 1
    assert [_counts(r) for r in _drop_records(caplog, "unsigned")] == [(1, 1)]


def test_log_level_flag_parses_and_sets_the_package_level() -> None:
    parser = cli.build_parser()
    assert parser.parse_args([]).log_level == "WARNING" and parser.parse_args([]).debug is False
    assert parser.parse_args(["--log-level", "info"]).log_level == "INFO"
    assert parser.parse_args(["--debug"]).debug is True
    with pytest.raises(cli.UsageError):
        parser.parse_args(["--log-level", "chatty"])
    pkg = logging.getLogger("vehicle_sim")
    old = pkg.level
    try:
        cli.setup_logging("ERROR", 3)
        assert pkg.getEffectiveLevel() == logging.ERROR
        cli.setup_logging("DEBUG")
        assert pkg.getEffectiveLevel() == logging.DEBUG
        assert sum(h is cli._handler for h in pkg.handlers) == 1   # replaced, not stacked
    finally:
        if cli._handler is not None:
            pkg.removeHandler(cli._handler)
            cli._handler = None
        pkg.setLevel(old)


def test_bad_command_line_in_process_is_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--sysid", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.e2e
def test_debug_flag_shows_the_traceback_of_a_fatal_error() -> None:
    run = [sys.executable, "-m", "vehicle_sim.cli", "--sysid", "0"]
    plain = subprocess.run(run, capture_output=True, text=True, timeout=20)
    debug = subprocess.run([*run, "--debug"], capture_output=True, text=True, timeout=20)
    assert plain.returncode == debug.returncode == 2
    assert len(plain.stderr.strip().splitlines()) == 1 and "Traceback" not in plain.stderr
    assert "Traceback (most recent call last)" in debug.stderr and "UsageError" in debug.stderr
    assert debug.stderr.strip().splitlines()[-1] == plain.stderr.strip()
