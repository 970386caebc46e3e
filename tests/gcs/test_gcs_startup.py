"""A gcs that cannot start writes nothing; every run has its own, locked log directory.

Real ``gcs`` processes on 127.0.0.1 (free ports per test; every process is stopped in ``finally``;
every wait has a deadline). The first station waits for vehicles that never come (phase
connect), which is all a second one needs to collide with.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from gcs.shell.rundir import LATEST_NAME, LOCK_NAME, RunDirInUse, claim_run_dir, run_name
from tests.support.procs import GCS_LISTENING, Child, start

GCS = [sys.executable, "-m", "gcs.cli", "--headless"]


def gcs(args: list[str], cwd: Path, **kw: Any) -> Child:
    """A headless gcs process in ``cwd`` (its output read as it comes)."""
    return start([*GCS, *args], cwd=cwd, merge=True, **kw)


def _refused(args: list[str], cwd: Path) -> str:
    r = subprocess.run([*GCS, *args], cwd=cwd, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gcs: error: "), r.stderr
    assert ".rs" not in r.stderr and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def _snapshot(d: Path) -> dict[str, tuple[int, int]]:
    # ticks.f64 is the live first run's own: it grows with every control tick (gcs.shell.journal)
    return {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(d.iterdir()) if p.name != "ticks.f64"}


@pytest.mark.e2e
def test_a_second_gcs_that_cannot_start_leaves_the_first_runs_files_alone(tmp_path):
    first = gcs(["--listen", "udpin:127.0.0.1:0"], cwd=tmp_path, ready=GCS_LISTENING)  # log dir: logs/default
    port = first.port
    try:
        run_dir = tmp_path / first.wait_line(r"logs in (\S+)").group(1)
        assert run_dir.parent == tmp_path / "logs" / "default"
        assert (tmp_path / "logs" / "default" / LATEST_NAME).resolve() == run_dir.resolve()
        assert (run_dir / LOCK_NAME).read_text().split() == [str(first.pid)]
        before = _snapshot(run_dir)

        # The same listener: refused before anything is opened for writing.
        line = _refused(["--listen", f"udpin:127.0.0.1:{port}"], cwd=tmp_path)
        assert line == (f"gcs: error: udpin:127.0.0.1:{port} is in use — another gcs, QGC or MAVProxy? "
                        "use --listen udpin:127.0.0.1:PORT")
        # Its log directory, explicitly: refused by the lock.
        line = _refused(["--listen", "udpin:127.0.0.1:0", "--log-dir", str(run_dir)], cwd=tmp_path)
        assert f"log directory {run_dir} is in use by another gcs (pid {first.pid})" in line
        # A taken bus port: one line, not zenoh's text with Rust source paths.
        with socket.socket() as taken:
            taken.bind(("127.0.0.1", 0))
            taken.listen()
            bus_port = taken.getsockname()[1]
            line = _refused(["--listen", "udpin:127.0.0.1:0", "--bus",
                             "--bus-listen", f"tcp/127.0.0.1:{bus_port}"], cwd=tmp_path)
        assert line == (f"gcs: error: fleet bus endpoint tcp/127.0.0.1:{bus_port} is in use — another gcs "
                        "(with its TUI or --bus)? use --bus-listen tcp/127.0.0.1:PORT")
        assert _snapshot(run_dir) == before
        assert sorted(p.name for p in (tmp_path / "logs" / "default").iterdir()) == sorted([LATEST_NAME, run_dir.name])

        # A second station that can run gets its own directory, and `latest` follows it.
        second = gcs(["--listen", "udpin:127.0.0.1:0"], cwd=tmp_path)
        try:
            run_dir2 = tmp_path / second.wait_line(r"logs in (\S+)").group(1)
            assert run_dir2 != run_dir and run_dir2.parent == run_dir.parent
            assert (tmp_path / "logs" / "default" / LATEST_NAME).resolve() == run_dir2.resolve()
            second.send_signal(signal.SIGINT)
            assert second.finish(30) == 130, second.out_lines
        finally:
            second.stop()
        assert _snapshot(run_dir) == before
        first.send_signal(signal.SIGINT)
        assert first.finish(30) == 130, first.out_lines
    finally:
        first.stop()
    for d in (run_dir, run_dir2):
        assert {"flight.tlog", "metrics.json", "run.json", "trajectory.csv", "errors.csv"} <= set(os.listdir(d))


@pytest.mark.e2e
def test_explicit_log_dir_is_used_as_given_and_free_again_after_the_run(tmp_path):
    log_dir = tmp_path / "mine"
    for _ in range(2):  # the lock dies with its process: the same directory works for the next run
        proc = gcs(["--listen", "udpin:127.0.0.1:0", "--log-dir", str(log_dir)], cwd=tmp_path)
        try:
            assert Path(proc.wait_line(r"logs in (\S+)").group(1)) == log_dir
            proc.send_signal(signal.SIGINT)
            assert proc.finish(30) == 130, proc.out_lines
        finally:
            proc.stop()
        assert (log_dir / "metrics.json").is_file() and not (log_dir / LATEST_NAME).exists()


def test_claim_run_dir_rules(tmp_path):
    a = claim_run_dir(tmp_path / "base", per_run=True, now_unix_s=0.0)
    b = claim_run_dir(tmp_path / "base", per_run=True, now_unix_s=0.0)  # same second, same pid: still fresh
    assert a.path.name == run_name(0.0, os.getpid()) == f"19700101T000000Z-{os.getpid()}"
    assert b.path != a.path and (tmp_path / "base" / LATEST_NAME).resolve() == b.path.resolve()
    assert os.readlink(tmp_path / "base" / LATEST_NAME) == b.path.name  # relative: the tree can move
    given = claim_run_dir(tmp_path / "given", per_run=False)
    assert given.path == tmp_path / "given"
    given.release()
    again = claim_run_dir(tmp_path / "given", per_run=False)  # released: free again
    again.release()
    for r in (a, b):
        r.release()


@pytest.mark.e2e
def test_a_lock_held_by_another_process_refuses_and_names_its_pid(tmp_path):
    code = ("import sys; from pathlib import Path; from gcs.shell.rundir import claim_run_dir; "
            "claim_run_dir(Path(sys.argv[1]), per_run=False); print('held', flush=True); sys.stdin.read()")
    with Child([sys.executable, "-c", code, str(tmp_path)], stdin=subprocess.PIPE) as holder:
        holder.wait_line(r"^held$")
        with pytest.raises(RunDirInUse, match=f"pid {holder.pid}"):
            claim_run_dir(tmp_path, per_run=False)
    claim_run_dir(tmp_path, per_run=False).release()  # the kernel dropped the dead holder's lock


def test_bus_port_suggestion_keeps_the_host():
    from gcs.bus.node import BusEndpointInUse

    assert BusEndpointInUse("tcp/0.0.0.0:7447", "").suggestion == "tcp/0.0.0.0:PORT"
    assert str(BusEndpointInUse("tcp/0.0.0.0:7447", "zenoh text")) == "fleet bus endpoint tcp/0.0.0.0:7447 is in use"
