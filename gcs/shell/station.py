"""The headless ground station: the asyncio shell around LinkManager, Fleet and Mission.

One UDP listener (``udpin``), extra ``udpout``/``tcp``/``serial`` endpoints, optional ``--out`` forwarding,
a control loop at the configured rate on a clock scaled by ``speedup`` (sim seconds), a
.tlog of everything in both directions, and the reports at the end. Spawned vehicle_sim
processes are stopped whatever happens.

With ``RunOptions.bus`` the station also opens the zenoh fleet bus (``gcs.bus.GcsBus`` over a
``gcs.bus.bridge.StationBridge``) on its own loop: ``bus.run()`` publishes at 10 Hz as a task
and the bus is closed in ``finally``. With ``RunOptions.operator`` the mission is operator-driven
(the TUI's): it waits for commands and runs until ``stop()``. ``run_with_tui`` runs the station
and the Textual TUI in one process and one loop; the TUI sees the station only through a
``BusClient`` over the bus, exactly as a remote ``gcs tui --connect`` does.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import socket
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from formation.mission import OPERATOR, POSITION_STALE_S, Interrupt, Mission, MissionResult, Phase, VehicleExited
from formation.mission.effects import Failure, FailureKind
from formation.mission.text import describe, status_line
from formation.report import report_from_mission, write_reports
from gcs.bus.bridge import StationBridge
from gcs.bus.node import BusClient, BusConfig, GcsBus
from gcs.config import ENDPOINT_KINDS, GcsConfig, parse_endpoint
from gcs.mavlink.adapters import SetpointFrame
from gcs.mavlink.codec import Message
from gcs.mavlink.commands import DEFAULT_RETRY_INTERVAL_S
from gcs.mavlink.driver import MissionDriver
from gcs.mavlink.fleet import Fleet
from gcs.mavlink.link import DROP_LOG_INTERVAL_S, LinkConfig, LinkManager, UnknownVehicleError
from gcs.shell.spawn import SpawnedFleet
from gcs.shell.tlog import TlogWriter
from gcs.shell.udp import UdpLink

logger = logging.getLogger(__name__)

WALL_HEARTBEAT_TIMEOUT_S = 3.5  # QGC's comm-lost time, in wall seconds
PROGRESS_EVERY_S = 5.0  # sim seconds between status lines
TLOG_NAME = "flight.tlog"


class ScaledClock:
    """Sim seconds: wall (monotonic) time since start × speedup."""

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self._t0 = time.monotonic()

    def __call__(self) -> float:
        return (time.monotonic() - self._t0) * self.speedup


@dataclass(frozen=True)
class RunOptions:
    speedup: float
    log_dir: Path
    listen: str
    endpoints: tuple[str, ...] = ()
    out: tuple[str, ...] = ()
    spawn: bool = False
    duration_s: float | None = None
    bus: BusConfig | None = None  # open the zenoh fleet bus with this config
    operator: bool = False  # operator-driven mission (the TUI's) instead of the automatic one
    signing_key: bytes | None = field(default=None, repr=False)  # MAVLink 2 signing key (32 bytes), never printed
    signing_passphrase: str | None = field(default=None, repr=False)  # for --spawn's vehicles (environment)
    log_level: int = logging.WARNING  # also given to --spawn's vehicles


def _resolve(host: str, port: int) -> tuple[str, int]:
    return socket.gethostbyname(host), port


class GroundStation:
    def __init__(self, cfg: GcsConfig, opts: RunOptions, printer: Callable[[str], None] = print) -> None:
        self.cfg = cfg
        self.opts = opts
        self.print = printer
        self.clock = ScaledClock(opts.speedup)
        self.link = LinkManager(LinkConfig(own_system=cfg.gcs.sysid,
                                           heartbeat_timeout_s=WALL_HEARTBEAT_TIMEOUT_S * max(1.0, opts.speedup),
                                           drop_log_interval_s=DROP_LOG_INTERVAL_S * max(1.0, opts.speedup),
                                           signing_key=opts.signing_key))
        frame = SetpointFrame.LOCAL_NED if cfg.gcs.setpoint_frame == "local_ned" else SetpointFrame.BODY_NED
        self.fleet = Fleet(self.link, [v.sysid for v in cfg.fleet.vehicles], cfg.fleet.leader.sysid, frame)
        from dataclasses import replace

        # Link-health limits are wall-clock properties of the radio link: scale them like the
        # HEARTBEAT timeout so a loaded machine at --speedup does not look like a lost vehicle.
        plan = replace(cfg.mission_plan(), position_stale_s=POSITION_STALE_S * max(1.0, opts.speedup))
        if opts.duration_s is not None:
            plan = replace(plan, duration_s=opts.duration_s)
        self.mission = Mission(plan, OPERATOR) if opts.operator else Mission(plan)
        self.driver = MissionDriver(self.mission, self.fleet, retry_interval_s=self._retry_interval_s(),
                                    after_effects=self._flush)
        self.bus: GcsBus | None = None
        self.bridge: StationBridge | None = None
        self.bus_ready = asyncio.Event()  # set once the bus is open (or failed to open: see bus_error)
        self.bus_error: BaseException | None = None
        self.udp: UdpLink | None = None
        self.tlog: TlogWriter | None = None
        self.spawned: SpawnedFleet | None = None
        self._out_addrs: list[tuple[str, int]] = []
        self._stop_now = False
        self._signals = 0
        self._vehicle_log: BinaryIO | None = None

    # -- plumbing --------------------------------------------------------------------------------
    def _retry_interval_s(self) -> float:
        return DEFAULT_RETRY_INTERVAL_S * max(1.0, self.opts.speedup)  # 0.5 s of wall time

    def _flush(self) -> None:
        """Send what the mission produced outside a tick (a request's commands and setpoints)."""
        if self.udp is None:
            return
        # Commands were packed (and signed) when submitted: send them before the setpoints packed
        # now, so a signing peer never sees an older timestamp after a newer one (a "replay").
        self.udp.flush(self.link.data_to_send())
        self._send_setpoints(self.driver.pop_setpoints())

    def _send_setpoints(self, setpoints: list[tuple[int, Message]]) -> None:
        assert self.udp is not None
        for sysid, msg in setpoints:
            with contextlib.suppress(UnknownVehicleError):
                self.udp.send_to(sysid, msg)

    def _on_message(self, msg: Message) -> None:
        self.fleet.on_message(msg, self.clock())
        if self._out_addrs and msg.get_srcSystem() in self.fleet.proxies and self.udp and self.udp.transport:
            buf = bytes(msg.get_msgbuf())
            for addr in self._out_addrs:
                self.udp.transport.sendto(buf, addr)

    def _on_link_event(self, text: str) -> None:
        self.print(f"[gcs] {text}")  # a stream link (tcp) went down or came back

    def _on_signal(self, signum: int) -> None:
        self._signals += 1
        name = signal.Signals(signum).name
        if self._signals > 1 or signum == signal.SIGTERM:
            self._stop_now = True
        self.driver.send(Interrupt(f"interrupted ({name})"), self.clock())
        self.print(f"[gcs] {name}: landing the fleet" + (" and exiting" if self._stop_now else
                                                          " (again to exit at once)"))

    def stop(self, reason: str = "operator quit") -> None:
        """Stop the station (the TUI quit): anything still flying is told to land first."""
        if not self._stop_now and not all(self.mission.obs[s].is_down for s in self.fleet.sysids
                                          if self.fleet[s].heard):
            self.driver.send(Interrupt(reason), self.clock())
            self.print(f"[gcs] {reason}: landing the fleet and exiting")
        self._stop_now = True

    def _open_bus(self, loop: asyncio.AbstractEventLoop) -> asyncio.Task[None] | None:
        if self.opts.bus is None:
            return None
        try:
            self.bridge = StationBridge(self.driver, self.clock, speedup=self.opts.speedup,
                                        shape=self.cfg.formation.shape, rate_window_s=self.link.config.rate_window_s)
            self.bus = GcsBus(self.bridge, self.bridge, self.opts.bus, loop=loop, clock=self.clock).open()
        except BaseException as exc:
            self.bus_error = exc
            raise
        finally:
            self.bus_ready.set()
        where = ", ".join(self.opts.bus.listen) or "nowhere"
        self.print(f"[gcs] fleet bus '{self.opts.bus.fleet}': listening on {where}"
                   + (f", connected to {', '.join(self.opts.bus.connect)}" if self.opts.bus.connect else ""))
        return loop.create_task(self.bus.run())

    # -- run -----------------------------------------------------------------------------------------
    async def run(self) -> MissionResult:
        loop = asyncio.get_running_loop()
        opts = self.opts
        opts.log_dir.mkdir(parents=True, exist_ok=True)
        self.tlog = TlogWriter(opts.log_dir / TLOG_NAME)
        _, host, port = parse_endpoint(opts.listen, allowed=("udpin",))
        installed = []
        bus_task: asyncio.Task[None] | None = None
        try:
            self.udp = await UdpLink.open(self.link, host, port, clock=self.clock, on_message=self._on_message,
                                          tlog=self.tlog, on_event=self._on_link_event)
            assert self.udp.transport is not None
            bound_port = self.udp.transport.get_extra_info("sockname")[1]
            for e in opts.endpoints:
                kind, h, p = parse_endpoint(e, allowed=ENDPOINT_KINDS)
                if kind in ("tcp", "serial"):
                    self.udp.add_stream(kind, h, p)
                else:
                    self.link.add_peer(_resolve(h, p))
            self._out_addrs = [_resolve(h, p) for _, h, p in (parse_endpoint(o, ("udp", "udpout")) for o in opts.out)]
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    loop.add_signal_handler(sig, self._on_signal, sig)
                    installed.append(sig)
            self.print(f"[gcs] listening on {host}:{bound_port}, {len(self.cfg.fleet.vehicles)} vehicles, "
                       f"speedup {opts.speedup:g}, logs in {opts.log_dir}"
                       + (", MAVLink signing on" if opts.signing_key is not None else ""))
            if opts.spawn:
                self._vehicle_log = (opts.log_dir / "vehicles.log").open("wb")
                self.spawned = SpawnedFleet.start(self.cfg, bound_port, opts.speedup, log=self._vehicle_log,
                                                  signing_passphrase=opts.signing_passphrase,
                                                  log_level=logging.getLevelName(opts.log_level))
                self.print(f"[gcs] spawned vehicle_sim for sysids {sorted(self.spawned.processes)}")
            bus_task = self._open_bus(loop)
            return await self._control_loop()
        finally:
            self.bus_ready.set()
            if bus_task is not None:
                bus_task.cancel()
                try:
                    await bus_task
                except asyncio.CancelledError:
                    pass
                except Exception:
                    logger.exception("fleet bus publisher failed")
            if self.bus is not None:
                try:
                    self.bus.publish_once()  # the last events (landing, stop)
                except Exception:
                    logger.exception("fleet bus: the last publish failed")
                self.bus.close()
            for sig in installed:
                loop.remove_signal_handler(sig)
            if self.spawned is not None:
                self.spawned.stop()
            if self._vehicle_log is not None:
                self._vehicle_log.close()
            if self.udp is not None:
                self.udp.close()
            self.tlog.close()
            self._write_reports()

    def _write_reports(self) -> None:
        opts = self.opts
        try:
            written = write_reports(report_from_mission(self.mission, self.driver.events), opts.log_dir,
                                    extra={"config": self.cfg.source, "speedup": opts.speedup})
        except OSError as exc:  # a full disk must not hide why the run ended; the tlog is already closed
            logger.debug("writing the reports failed", exc_info=True)
            self.print(f"[gcs] could not write the reports to {opts.log_dir}: {exc}")
            return
        self.print(f"[gcs] wrote {', '.join(p.name for p in written)} and {TLOG_NAME} to {opts.log_dir}")

    async def _control_loop(self) -> MissionResult:
        assert self.udp is not None
        period_wall_s = 1.0 / (self.cfg.gcs.control_rate_hz * self.opts.speedup)
        next_wall = time.monotonic()
        shown_events = 0
        driver = self.driver
        next_progress_s = 0.0
        mission = self.mission
        while True:
            now = self.clock()
            setpoints = driver.tick(now)
            self.udp.flush(self.link.data_to_send())  # packed first (see _flush)
            self._send_setpoints(setpoints)
            for text in self.link.pop_warnings():
                self.print(f"[gcs] warning: {text}")
            if self.spawned is not None and mission.result is None:
                dead = self.spawned.dead()
                if dead:
                    s, rc = next(iter(dead.items()))
                    driver.send(VehicleExited(s, rc), now)
            for e in driver.events[shown_events:]:
                self.print(f"[gcs] t={e.t_s - (mission.started_s or 0.0):7.1f}s  {describe(e.notice)}")
            shown_events = len(driver.events)
            if now >= next_progress_s and mission.phase in (Phase.FORM_UP, Phase.FLY, Phase.LAND, Phase.TAKEOFF):
                self.print("[gcs] " + status_line(mission, now))
                next_progress_s = now + PROGRESS_EVERY_S
            if mission.finished or self._stop_now:
                if self._stop_now and self.opts.operator and mission.phase not in (Phase.LAND, Phase.FAILED):
                    quit_phase = f"operator quit in phase {mission.phase.value}"
                    return MissionResult(True, Failure(FailureKind.INTERRUPTED, data={"reason": quit_phase}))
                if self._stop_now and mission.result is None:
                    # SIGTERM / second Ctrl-C: give the LAND commands a moment to be acknowledged.
                    await self._drain(2.0)
                    return MissionResult(False, Failure(FailureKind.INTERRUPTED,
                                                        data={"reason": "interrupted before the landing finished"}),
                                         interrupted=True)
                assert mission.result is not None
                return mission.result
            next_wall += period_wall_s
            delay = next_wall - time.monotonic()
            if delay < -0.5:
                next_wall = time.monotonic()  # fell far behind: do not try to catch up
            await asyncio.sleep(max(0.0, delay))

    async def _drain(self, wall_s: float) -> None:
        end = time.monotonic() + wall_s
        while time.monotonic() < end and self.link.commands.in_flight():
            assert self.udp is not None
            setpoints = self.driver.tick(self.clock())
            self.udp.flush(self.link.data_to_send())
            self._send_setpoints(setpoints)
            await asyncio.sleep(0.02)


def run(cfg: GcsConfig, opts: RunOptions, printer: Callable[[str], None] = print) -> MissionResult:
    station = GroundStation(cfg, opts, printer)
    return asyncio.run(station.run())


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
                               run_app: Callable[[Any], Awaitable[Any]], *,
                               bus_timeout_s: float = 10.0) -> MissionResult:
    """Run ``station`` and an app fed by a ``BusClient`` on this loop; either ending stops the other.

    ``run_app(app)`` is awaited (``app.run_async()``, or a test's Pilot script)."""
    assert station.opts.bus is not None, "the TUI needs the bus"
    task = asyncio.ensure_future(station.run())
    client: BusClient | None = None
    app = None
    try:
        await asyncio.wait_for(station.bus_ready.wait(), bus_timeout_s)
        if station.bus is None:
            return await task  # the station failed before the bus opened: its exception or result
        client = BusClient(local_client_config(station.opts.bus), source="tui@local").open()
        app = make_app(client)
        if hasattr(app, "exit"):
            task.add_done_callback(lambda _t: app.exit())
        await run_app(app)
        station.stop()
        return await asyncio.wait_for(task, 30.0)
    finally:
        if not task.done():
            station.stop()
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(asyncio.shield(task), 30.0)
            if not task.done():
                task.cancel()
        if client is not None:
            client.close()


def run_with_tui(cfg: GcsConfig, opts: RunOptions, printer: Callable[[str], None], *,
                 takeoff_alt_m: float | None = None) -> MissionResult:
    """``gcs`` with a terminal: the station and the TUI in one process."""
    from gcs.tui.app import GroundStationApp

    alt = takeoff_alt_m if takeoff_alt_m is not None else cfg.fleet.takeoff_alt_m

    async def main() -> MissionResult:
        station = GroundStation(cfg, opts, printer)
        return await run_station_with_app(station, lambda c: GroundStationApp(c, takeoff_alt_m=alt),
                                          lambda app: app.run_async())

    return asyncio.run(main())


__all__ = ["GroundStation", "RunOptions", "ScaledClock", "local_client_config", "run", "run_station_with_app",
           "run_with_tui"]
