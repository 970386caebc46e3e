"""The station and an app fed by the fleet bus in one process and one loop: ``gcs`` with a terminal.

``run_with_tui`` runs the ground station (``gcs.shell.station.GroundStation``) and the Textual
TUI together; the TUI sees the station only through a ``BusClient`` over the bus, exactly as a
remote ``gcs tui --connect`` does. ``run_station_with_app`` is the same for any app (the tests'
Pilot scripts); ``RunLog`` keeps the station's lines and log records in the run directory's
``gcs.log`` while the app owns the terminal.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any, TextIO

from formation.mission import MissionResult
from formation.mission.effects import InterruptCause
from gcs.bus.node import BusClient, BusConfig
from gcs.config import GcsConfig
from gcs.logs import logging_to
from gcs.shell.station import QUIT_LAND, QUIT_LEAVE, GroundStation, RunOptions


def local_client_config(bus: BusConfig) -> BusConfig:
    """How a client on this machine reaches a station with config ``bus`` (its listen endpoints,
    with wildcard hosts made loopback; else the same endpoints it connects to)."""
    eps = []
    for ep in bus.listen:
        proto, _, addr = ep.partition("/")
        host, _, port = addr.rpartition(":")
        if host in ("0.0.0.0", "[::]", "::", ""):
            host = "127.0.0.1"
        eps.append(f"{proto}/{host}:{port}")
    return BusConfig.client(eps or bus.connect, fleet=bus.fleet, lease_ms=bus.lease_ms)


async def run_station_with_app(station: GroundStation, make_app: Callable[[BusClient], Any],
                               run_app: Callable[[Any], Awaitable[Any]], *, bus_timeout_s: float = 10.0,
                               printer_after_app: Callable[[str], None] | None = None) -> MissionResult:
    """Run ``station`` and an app fed by a ``BusClient`` on this loop; either ending stops the other.

    ``run_app(app)`` is awaited (``app.run_async()``, or a test's Pilot script). The app starts
    once the station has started (bound, bus open, run directory claimed, vehicles spawned). When
    it ends, ``app.return_value`` says how to quit (``station.stop``): ``"land"`` (land, wait until
    down, exit), ``"leave"`` (exit at once, leave the airborne ones flying) or ``None`` (nothing
    was flying; if something is after all, ``"land"``). From then on the station's lines also go
    to ``printer_after_app`` (the terminal is no longer the app's)."""
    assert station.opts.bus is not None, "the TUI needs the bus"
    task = asyncio.ensure_future(station.run())
    client: BusClient | None = None
    app = None
    try:
        started = asyncio.ensure_future(station.started.wait())
        await asyncio.wait({task, started}, timeout=bus_timeout_s, return_when=asyncio.FIRST_COMPLETED)
        started.cancel()
        if task.done() or station.bus is None:
            return await task  # the station failed to start: its exception
        # A secured bus admits only authenticated peers: the in-process TUI shares the station's session.
        shared = station.bus.session if station.opts.bus.secured else None
        client = BusClient(local_client_config(station.opts.bus), session=shared, source="tui@local").open()
        app = make_app(client)
        if hasattr(app, "exit"):
            task.add_done_callback(lambda _t: app.exit())
        await run_app(app)
        if printer_after_app is not None:
            station.print = printer_after_app
        how = getattr(app, "return_value", None)
        station.stop(how if how in (QUIT_LAND, QUIT_LEAVE) else None)
        return await asyncio.wait_for(task, station.quit_wall_timeout_s())
    finally:
        if not task.done():  # the app failed: land what flies, bounded; a cancel leaves it flying
            if printer_after_app is not None:
                station.print = printer_after_app
            station.stop(QUIT_LAND, InterruptCause.UI_STOPPED)
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(asyncio.shield(task), station.quit_wall_timeout_s())
            if not task.done():
                task.cancel()
        if client is not None:
            client.close()


class RunLog:
    """The TUI run's progress lines and log records, to ``gcs.log`` in the run directory.

    The directory exists only once the station has started (nothing is written before it knows
    it can run), so lines printed before are held and written when ``open(run_dir)`` is called;
    log records go to the file from then on (``gcs.logs.logging_to``) until ``close()``."""

    NAME = "gcs.log"

    def __init__(self) -> None:
        self.held: list[str] = []
        self.file: TextIO | None = None
        self._stack = contextlib.ExitStack()

    def __call__(self, line: str) -> None:
        if self.file is None:
            self.held.append(line)
        else:
            print(line, file=self.file, flush=True)

    def open(self, run_dir: Path) -> None:
        self.file = self._stack.enter_context((run_dir / self.NAME).open("a", encoding="utf-8"))
        self._stack.enter_context(logging_to(self.file))
        for line in self.held:
            print(line, file=self.file)
        self.held.clear()
        self.file.flush()

    def close(self) -> None:
        self._stack.close()
        self.file = None


def run_with_tui(cfg: GcsConfig, opts: RunOptions, printer: Callable[[str], None] | None = None, *,
                 takeoff_alt_m: float | None = None) -> MissionResult:
    """``gcs`` with a terminal: the station and the TUI in one process.

    While the TUI runs, the station's lines and the log records go to ``gcs.log`` in the run
    directory; after it has exited (a landing quit waits for the fleet), also to ``printer``
    (default: stdout)."""
    from gcs.tui.app import GroundStationApp

    alt = takeoff_alt_m if takeoff_alt_m is not None else cfg.fleet.takeoff_alt_m
    log = RunLog()
    out = printer or (lambda s: print(s, flush=True))

    def after_app(line: str) -> None:
        log(line)
        out(line)

    async def main() -> MissionResult:
        station = GroundStation(cfg, opts, log)
        station.on_log_dir = log.open
        return await run_station_with_app(station, lambda c: GroundStationApp(c, takeoff_alt_m=alt),
                                          lambda app: app.run_async(), printer_after_app=after_app)

    try:
        return asyncio.run(main())
    finally:
        log.close()
        for line in log.held:  # the station never started: its lines were never shown
            out(line)


__all__ = ["RunLog", "local_client_config", "run_station_with_app", "run_with_tui"]
