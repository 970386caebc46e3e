"""``gcs --spawn``'s processes: each follower's vehicle_sim runs ``[fleet] spawn_nice`` nicer than
the gcs, the leader at the gcs's priority; each is a process group of its own (a terminal's Ctrl-C
reaches only the gcs) but in the gcs's session, hence in its Linux autogroup, where a nice value
counts."""

from __future__ import annotations

import os
import socket
from dataclasses import replace
from pathlib import Path

import pytest

from gcs.config import load_config
from gcs.shell.spawn import SpawnedFleet
from tests.support.procs import free_port


def autogroup(pid: int) -> str | None:
    """``pid``'s autogroup (``/autogroup-N nice K``), None without autogroups."""
    path = Path(f"/proc/{pid}/autogroup")
    return path.read_text() if path.exists() else None


@pytest.mark.e2e
@pytest.mark.parametrize("increment", [5, 0])
def test_spawned_vehicles_run_at_the_configured_lower_priority(increment: int) -> None:
    cfg = load_config(None)
    cfg = replace(cfg, fleet=replace(cfg.fleet, spawn_nice=increment))
    fleet = SpawnedFleet.start(cfg, free_port(socket.SOCK_DGRAM), 1.0)  # where they send: nobody listens
    try:
        ours = os.getpriority(os.PRIO_PROCESS, 0)
        assert len(fleet.processes) == len(cfg.fleet.vehicles)
        leader = cfg.fleet.leader.sysid
        for sysid, proc in fleet.processes.items():
            want = ours if sysid == leader else min(19, ours + increment)
            assert os.getpriority(os.PRIO_PROCESS, proc.pid) == want, sysid
            assert autogroup(proc.pid) == autogroup(os.getpid()), sysid  # our session's scheduling group
            assert os.getpgid(proc.pid) == proc.pid != os.getpgid(0), sysid  # not our process group
    finally:
        fleet.stop()
    assert not fleet.alive()
