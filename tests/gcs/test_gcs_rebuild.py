"""The run journal and the tlog reader that ``gcs rebuild`` replays (the e2e tests rebuild real runs:
test_gcs_e2e compares a rebuild with the run's own reports, test_gcs_failsafe_e2e rebuilds a
SIGKILLed run)."""

from __future__ import annotations

import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.mission import events as ev
from formation.mission.actions import ARM, LAND, takeoff
from formation.mission.effects import InterruptCause
from formation.shapes import Offset
from gcs.cli import main
from gcs.shell.journal import Journal, RunStart, decode_event, encode_event, read_requests, read_start, read_ticks
from gcs.shell.tlog import TlogWriter, read_tlog
from mavwire.header import source_system

EVENTS = [
    ev.Arm(request_id=3), ev.Takeoff(alt_m=4.5), ev.Takeoff(), ev.StartFormation(7),
    ev.Hold(request_id=5), ev.Land(rtl=True),
    ev.SetOffsets({2: Offset(-3.0, 2.5), 3: Offset(-3.0, -2.5, 1.0)}, request_id=9),
    ev.VehicleCommands((2,), (ARM, takeoff(3.0), LAND), take_over=False, takeoff_alt_m=2.0),
    ev.Readmit(3, request_id=4), ev.Interrupt(InterruptCause.SIGNAL, "SIGTERM"), ev.Interrupt(),
    ev.VehicleExited(3, -9),
]


@pytest.mark.parametrize("event", EVENTS, ids=lambda e: type(e).__name__)
def test_every_outside_event_survives_the_journal(event):
    t, back = decode_event(encode_event(12.5, event))
    assert t == 12.5 and back == event


def test_ticks_and_command_results_are_not_journal_events():
    with pytest.raises(TypeError):
        encode_event(0.0, ev.CommandResult(1, 2, ARM, True))


def test_journal_files_and_a_torn_last_line(tmp_path):
    start = RunStart(1700000000.25, 5.0, True, 60.0, 255)
    j = Journal(tmp_path, start, "[gcs]\n")
    for i, e in enumerate(EVENTS[:3]):
        j(float(i), e)
        j(i + 0.05, None)  # a control tick
    j.close()
    with open(tmp_path / "ticks.f64", "ab") as f:
        f.write(b"\x00\x01\x02")  # killed mid-write
    assert read_ticks(tmp_path) == [0.05, 1.05, 2.05]
    with open(tmp_path / "requests.jsonl", "a") as f:
        f.write('{"t_s": 9, "type": "Arm", "ev')  # killed mid-write
    assert read_start(tmp_path) == start and start.sim_time_s(1700000002.25) == 10.0
    assert (tmp_path / "config.toml").read_text() == "[gcs]\n"
    assert read_requests(tmp_path) == [(float(i), e) for i, e in enumerate(EVENTS[:3])]
    (tmp_path / "requests.jsonl").write_text('garbage\n{"t_s": 1, "type": "Arm", "event": {}}\n')
    with pytest.raises(ValueError, match="not a journal line"):
        read_requests(tmp_path)


def test_tlog_reader_gives_back_every_frame_and_stops_at_a_torn_record(tmp_path):
    mav = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)
    frames = [mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav),
              mav.statustext_encode(6, b"hello").pack(mav)]
    signed = mavlink2.MAVLink(None, srcSystem=8, srcComponent=1)
    signed.signing.secret_key = bytes(32)
    signed.signing.link_id = 1
    signed.signing.sign_outgoing = True
    frames.append(signed.heartbeat_encode(2, 3, 0, 0, 4).pack(signed))
    with TlogWriter(tmp_path / "f.tlog") as w:
        for i, f in enumerate(frames):
            w.write_packet(f, 100.0 + i)
    with open(tmp_path / "f.tlog", "ab") as f:
        f.write(struct.pack(">Q", 200_000_000) + frames[0][:7])
    got = list(read_tlog(tmp_path / "f.tlog"))
    assert got == [(100.0 + i, f) for i, f in enumerate(frames)]
    assert [source_system(f) for _, f in got] == [7, 7, 8]


def test_rebuild_of_a_directory_that_is_no_run_is_one_line(tmp_path, capsys):
    assert main(["rebuild", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no flight.tlog or start.json" in err, err
