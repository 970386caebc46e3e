"""``gcs --spawn``'s processes: each follower's vehicle_sim runs ``[fleet] spawn_nice`` nicer than
the gcs, and so does its Linux autogroup (each vehicle is a session of its own); the leader keeps
the gcs's priority."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import pytest

from gcs.config import load_config
from gcs.shell.spawn import SpawnedFleet, free_udp_port


def autogroup_nice(pid: int) -> int | None:
    """The nice value of ``pid``'s autogroup (``/autogroup-N nice K``), None without autogroups."""
    path = Path(f"/proc/{pid}/autogroup")
    if not path.exists():
        return None
    return int(path.read_text().split()[-1])


@pytest.mark.parametrize("increment", [5, 0])
def test_spawned_vehicles_run_at_the_configured_lower_priority(increment: int) -> None:
    cfg = load_config(None)
    cfg = replace(cfg, fleet=replace(cfg.fleet, spawn_nice=increment))
    fleet = SpawnedFleet.start(cfg, free_udp_port(), 1.0)
    try:
        ours = os.getpriority(os.PRIO_PROCESS, 0)
        assert len(fleet.processes) == len(cfg.fleet.vehicles)
        leader = cfg.fleet.leader.sysid
        for sysid, proc in fleet.processes.items():
            want = ours if sysid == leader else min(19, ours + increment)
            assert os.getpriority(os.PRIO_PROCESS, proc.pid) == want, sysid
            group = autogroup_nice(proc.pid)
            lowered = increment > 0 and sysid != leader
            assert group in (None, want if lowered else 0), sysid  # a new autogroup starts at nice 0
            if group is not None:  # a session of its own: not the test's autogroup
                assert Path(f"/proc/{proc.pid}/autogroup").read_text() != Path("/proc/self/autogroup").read_text()
    finally:
        fleet.stop()
    assert not fleet.alive()
