"""A vehicle the gcs spawned that dies in flight is a lost vehicle like any other: with
``successors`` the formation fails over to the next leader and flies on (measured before: ``FAILED:
vehicle_sim 1 exited with status -9; every vehicle holds``, exit 1), and the exit is reported."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from pathlib import Path

import pytest

from tests.support.procs import GCS_LISTENING, start, stop
from tests.support.short_flights import FAST_LANDING, V5, V5_IN_ITS_SLOTS, edited
from tests.support.wait import eventually

pytestmark = pytest.mark.e2e
SPEEDUP = 3.0  # five processes at 3x: the V of five flies at 5 in test_gcs_e2e
DURATION_S = 15.0


def spawned_pid(port: int, sysid: int) -> int | None:
    """The vehicle_sim process with ``--sysid sysid`` that sends to ``port``."""
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            argv = (d / "cmdline").read_bytes().split(b"\0")
            if (b"vehicle_sim.cli" in argv and f"127.0.0.1:{port}".encode() in argv
                    and argv[argv.index(b"--sysid") + 1] == str(sysid).encode()):
                return int(d.name)
    return None


def test_the_spawned_leader_sigkilled_in_flight_fails_over_to_its_successor(tmp_path: Path) -> None:
    # The V of five taking off in its slots at 3 m, 15 s of formation flight, landing at 1.5 m/s:
    # the point is the failover (the V's own form-up from a line abreast is flown elsewhere). Long
    # connect and form-up timeouts: on a loaded machine vehicle processes fall behind the sim clock.
    config = edited(V5, tmp_path, (*V5_IN_ITS_SLOTS, *FAST_LANDING,
                                   ("[formation]\n", "[formation]\nsuccessors = [2, 3]\n"),
                                   ("[gcs]\n", "[gcs]\nconnect_timeout_s = 300.0\npreflight_timeout_s = 300.0\n"),
                                   ("form_up_timeout_s = 30.0", "form_up_timeout_s = 120.0"),
                                   ("duration_s = 60.0", f"duration_s = {DURATION_S}")), "v5_successors.toml")
    gcs = start([sys.executable, "-m", "gcs.cli", "--headless", "--spawn", "--config", str(config), "--speedup",
                 str(SPEEDUP), "--log-dir", str(tmp_path / "logs"), "--listen", "udpin:127.0.0.1:0"],
                ready=GCS_LISTENING, merge=True)
    lines = gcs.out_lines
    try:
        def flying() -> bool:
            assert gcs.poll() is None, lines
            return any("phase fly" in line for line in lines)

        eventually(flying, 120, "the formation flying", detail=lambda: lines[-5:])
        pid = spawned_pid(gcs.port, 1)
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        rc = gcs.finish(240)
        out = "\n".join(lines)
        assert rc == 0, out
        assert "leader 1 out of the formation (vehicle_sim 1 exited with status -9): vehicle 2 leads" in out, out
        after = out[out.index("vehicle 2 leads"):]
        assert "phase fly" in after and "phase land" in after, out  # re-formed around 2, flew on, landed
        assert "FAILED" not in out, out
        assert lines[-1] == "[gcs] OK: formation flown, 4 vehicles landed", lines[-3:]
    finally:
        stop(gcs, grace_s=10)
        for s in range(1, 6):
            p = spawned_pid(gcs.port, s)
            if p is not None:
                stop(p, grace_s=10)
