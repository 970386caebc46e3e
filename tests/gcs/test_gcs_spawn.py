"""``gcs --spawn``'s processes: each vehicle_sim runs ``[fleet] spawn_nice`` nicer than the gcs."""

from __future__ import annotations

import os
from dataclasses import replace

import pytest

from gcs.config import load_config
from gcs.shell.spawn import SpawnedFleet, free_udp_port


@pytest.mark.parametrize("increment", [5, 0])
def test_spawned_vehicles_run_at_the_configured_lower_priority(increment: int) -> None:
    cfg = load_config(None)
    cfg = replace(cfg, fleet=replace(cfg.fleet, spawn_nice=increment))
    fleet = SpawnedFleet.start(cfg, free_udp_port(), 1.0)
    try:
        ours = os.getpriority(os.PRIO_PROCESS, 0)
        assert len(fleet.processes) == len(cfg.fleet.vehicles)
        for proc in fleet.processes.values():
            assert os.getpriority(os.PRIO_PROCESS, proc.pid) == min(19, ours + increment)
    finally:
        fleet.stop()
    assert not fleet.alive()
