"""``gcs tui --connect`` as a real process: no ground station (a one-line error and status 1 when
not in a terminal; visibly retrying in one, then ``--timeout-s``), and ``q`` with vehicles in the
air in a real terminal (tmux): the question, then "land and quit" sends the fleet-wide land over
the bus and waits for its reply before exiting.

Ports are picked per test; every wait has a deadline; what a test starts it stops in ``finally``.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from gcs.bus.node import BusConfig, GcsBus, SnapshotBoard
from gcs.bus.schema import CommandRequest, LinkInfo, VehicleState
from tests.support.bus import open_on_a_free_port
from tests.support.procs import free_port
from tests.support.wait import eventually, eventually_async

GCS = shutil.which("gcs", path=str(Path(sys.executable).parent)) or "gcs"
needs_tmux = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")


def _tmux(sock: str, *args: str) -> str:
    return subprocess.run(["tmux", "-L", sock, *args], capture_output=True, text=True, timeout=10).stdout


def unused_endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"  # nothing listens there


@pytest.mark.e2e
def test_no_station_non_interactive_is_one_line_and_status_1():
    ep = unused_endpoint()
    t0 = time.monotonic()
    p = subprocess.run([GCS, "tui", "--connect", ep, "--timeout-s", "1.5"], capture_output=True, text=True,
                       timeout=30, stdin=subprocess.DEVNULL)
    took = time.monotonic() - t0
    assert p.returncode == 1, (p.stdout, p.stderr)
    assert p.stderr.strip() == f"gcs tui: no ground station answers at {ep} (fleet 'default') after 1.5 s"
    assert p.stdout == "" and took < 15  # no terminal codes, no waiting for ever


@pytest.mark.e2e
@needs_tmux
def test_no_station_in_a_terminal_says_where_retries_then_times_out(tmp_path):
    ep = unused_endpoint()
    sock = f"skein-{uuid.uuid4().hex[:8]}"
    done = tmp_path / "status"
    cmd = f"{GCS} tui --connect {ep} --timeout-s 4; echo $? > {done}; sleep 30"  # Textual draws on stderr
    env = {**os.environ, "TERM": "xterm-256color"}
    subprocess.run(["tmux", "-L", sock, "new-session", "-d", "-x", "120", "-y", "40", "-s", "tui", cmd],
                   check=True, env=env, timeout=10)
    try:
        def pane() -> str:
            return _tmux(sock, "capture-pane", "-p", "-t", "tui")
        screen = eventually(lambda: showing(pane(), "retrying ("), 15, "'retrying' on screen", poll_s=0.2,
                            detail=pane)
        assert f"no ground station answers at {ep} — retrying (" in screen, screen
        assert "NO GROUND STATION" in screen, screen
        eventually(done.exists, 20, "the TUI's exit status", poll_s=0.2, detail=pane)
        screen = pane()
        assert done.exists() and done.read_text().strip() == "1", screen
        assert f"gcs tui: no ground station answers at {ep} (fleet 'default') after 4 s" in screen, screen
    finally:
        subprocess.run(["tmux", "-L", sock, "kill-server"], capture_output=True, timeout=10)


def showing(screen: str, text: str, *, absent: bool = False) -> str:
    """``screen`` if ``text`` is on it (or, ``absent``, is not), else "" (for a wait)."""
    return screen if (text in screen) != absent else ""


def flying(sysid: int) -> VehicleState:
    return VehicleState(sysid=sysid, t_s=1.0, autopilot="ardupilot", mode="GUIDED", armed=True, airborne=True,
                        landed_state="IN_AIR", n_m=4.0 * sysid, d_m=-5.0, gps_fix=3, gps_sats=10, battery_pct=90.0,
                        battery_v=12.4, prearm_ok=True, link=LinkInfo(rate_hz=50.0, last_heard_s=0.05))


@pytest.mark.e2e
@needs_tmux
@pytest.mark.asyncio
async def test_remote_quit_while_flying_asks_then_lands_and_waits_for_the_reply(tmp_path):
    board = SnapshotBoard()
    for i in (1, 2, 3):
        board.set_vehicle(flying(i))
    received: list[CommandRequest] = []

    async def sink(req: CommandRequest) -> str:
        received.append(req)
        await asyncio.sleep(0.5)  # the TUI waits for the reply, not just for the send
        return "LAND accepted by every vehicle"

    fleet = f"quit-{uuid.uuid4().hex[:6]}"  # its own fleet name: no other test's station can be seen
    bus, ep = open_on_a_free_port(lambda endpoint: GcsBus(board, sink, BusConfig(fleet=fleet, listen=(endpoint,))))
    sock = f"skein-{uuid.uuid4().hex[:8]}"
    done = tmp_path / "status"
    task = None
    try:
        task = asyncio.create_task(bus.run(0.05))
        # the line printed after the TUI exits is read from the pane
        tui_log = tmp_path / "tui.log"
        cmd = f"{GCS} tui --connect {ep} --fleet {fleet} --log-file {tui_log}; echo $? > {done}; sleep 30"
        env = {**os.environ, "TERM": "xterm-256color"}
        subprocess.run(["tmux", "-L", sock, "new-session", "-d", "-x", "120", "-y", "40", "-s", "tui", cmd],
                       check=True, env=env, timeout=10)

        def pane() -> str:
            return _tmux(sock, "capture-pane", "-p", "-t", "tui")

        def seen() -> str:
            log = tui_log.read_text() if tui_log.exists() else "(no TUI log)"
            return f"screen:\n{pane()}\nTUI log:\n{log[-3000:]}"

        async def screen_with(text: str, timeout_s: float, *, absent: bool = False) -> str:
            """The screen once ``text`` is on it (or, ``absent``, gone from it)."""
            return await eventually_async(lambda: showing(pane(), text, absent=absent), timeout_s,
                                          f"{text!r} {'gone from' if absent else 'on'} screen", poll_s=0.2,
                                          detail=seen)

        await screen_with("station connected", 20)
        await screen_with(" IN_AIR", 20)  # the detail pane fills with the next state (slow on a loaded machine)
        _tmux(sock, "send-keys", "-t", "tui", "q")
        await screen_with("3 vehicles airborne (1, 2, 3): land and quit / quit and leave them flying", 5)
        assert received == []  # asking commands nothing
        _tmux(sock, "send-keys", "-t", "tui", "c")  # cancel: the question goes, the TUI keeps running
        await screen_with("land and quit", 5, absent=True)
        _tmux(sock, "send-keys", "-t", "tui", "q")  # it asks again: it still runs, and "c" sent nothing
        await screen_with("land and quit", 5)
        assert not done.exists() and received == []
        _tmux(sock, "send-keys", "-t", "tui", "l")
        await eventually_async(done.exists, 20, "the TUI's exit status", poll_s=0.2, detail=seen)
        screen = pane()
        assert done.exists() and done.read_text().strip() == "0", screen
        assert [(r.verb, r.sysid) for r in received] == [("land", None)]
        assert "gcs tui: land → all: LAND accepted by every vehicle" in screen, screen
    finally:
        subprocess.run(["tmux", "-L", sock, "kill-server"], capture_output=True, timeout=10)
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        bus.close()
