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


def test_unset_spawn_nice_lowers_the_followers_only_for_a_fleet_that_fills_the_machine() -> None:
    from gcs.shell.spawn import AUTO_NICE, spawn_increment

    cfg = load_config(None)  # three vehicles
    assert spawn_increment(cfg, 8.0, 2) == 0  # 3 × 8 × 1.5 % = 0.36 of a core: the gcs's priority
    assert spawn_increment(cfg, 30.0, 2) == AUTO_NICE  # 1.35 cores of 2
    assert spawn_increment(cfg, 30.0, 16) == 0
    assert spawn_increment(cfg, 0.5, 2) == 0  # below real time: counted as real time
    assert spawn_increment(replace(cfg, fleet=replace(cfg.fleet, spawn_nice=3)), 1.0, 2) == 3
    assert spawn_increment(replace(cfg, fleet=replace(cfg.fleet, spawn_nice=0)), 100.0, 2) == 0
