"""``--spawn`` as a run has it: the vehicles (and, with ``--link-emulator``, the link emulator
before them) started once the station can run, their output in the run's ``vehicles.log``, and
stopped at its end, except those still in the air: never killed while flying, they are left
running and the operator is told how to take them over (``gcs.shell.quitting.left_flying_lines``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Collection
from pathlib import Path
from typing import BinaryIO

from gcs.config import GcsConfig
from gcs.shell.spawn import SpawnedEmulator, SpawnedFleet

VEHICLES_LOG = "vehicles.log"


class SpawnedRun:
    def __init__(self, fleet: SpawnedFleet, emulator: SpawnedEmulator | None, log: BinaryIO) -> None:
        self.fleet = fleet
        self.emulator = emulator
        self.log = log
        self.left_flying: dict[int, tuple[int, int]] = {}  # sysid -> (pid, UDP port) of vehicles left running

    @classmethod
    def start(cls, cfg: GcsConfig, log_dir: Path, gcs_port: int, speedup: float, say: Callable[[str], None], *,
              link_emulator: tuple[str, ...] | None = None, signing_passphrase: str | None = None,
              log_level: int = logging.WARNING) -> SpawnedRun:
        """Start the fleet sending to the station's ``gcs_port`` (through the emulator, if any)."""
        log = (log_dir / VEHICLES_LOG).open("wb")
        try:
            emulator = None
            vehicles_port = gcs_port
            if link_emulator is not None:
                emulator = SpawnedEmulator.start(link_emulator, gcs_port)
                vehicles_port = emulator.port
                say(f"[gcs] link emulator between the vehicles and the gcs: UDP 127.0.0.1:{vehicles_port} -> "
                    f"{gcs_port} ({' '.join(link_emulator) or 'transparent'}; its delays are wall-clock)")
            fleet = SpawnedFleet.start(cfg, vehicles_port, speedup, log=log, signing_passphrase=signing_passphrase,
                                       log_level=logging.getLevelName(log_level))
        except BaseException:
            log.close()
            raise
        say(f"[gcs] spawned vehicle_sim for sysids {sorted(fleet.processes)}")
        return cls(fleet, emulator, log)

    def stop_vehicles(self, airborne: Collection[int]) -> dict[int, tuple[int, int]]:
        """Stop the vehicles on the ground and leave those in ``airborne`` running; returns those
        left (sysid -> (pid, UDP port))."""
        self.left_flying = self.fleet.detach([s for s in self.fleet.alive() if s in airborne])
        self.fleet.stop()
        return self.left_flying

    def stop_emulator(self, say: Callable[[str], None]) -> None:
        """Then the emulator, unless it carries a vehicle left flying (their only way to the next
        gcs); its counters go to the vehicles' log, which is closed."""
        if self.emulator is not None:
            if self.left_flying:
                say(f"[gcs] the link emulator (pid {self.emulator.process.pid}) is left running too: the vehicles "
                    f"left flying send to it (UDP 127.0.0.1:{self.emulator.port})")
            else:
                self.log.write(self.emulator.stop().encode())
        self.log.close()


__all__ = ["VEHICLES_LOG", "SpawnedRun"]
