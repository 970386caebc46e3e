"""The headless ground station: the asyncio shell around the station core (``gcs.core.station``).

One UDP listener (``udpin``), extra ``udpout``/``tcp``/``serial`` endpoints, optional ``--out``
forwarding, a control loop on a clock scaled by ``speedup`` (sim seconds), a .tlog of everything in both
directions, and the reports at the end. The control tick runs as soon as the leader's fresh
GLOBAL_POSITION_INT has been decoded, at most at the configured rate, with a timer as the fallback
when that telemetry is late or missing (``gcs.mavlink.trigger.ControlTrigger``). What the core
returns is sent as it returns it, in its order (the order rule is the core's).

Start-up order: bind the listener, resolve the endpoints, open the bus, and only then claim the
run directory and open the tlog and the journal (``gcs.shell.runfiles``; the directory is locked,
per run unless ``RunOptions.per_run_dir`` is off), then spawn (``gcs.shell.spawned``): a station
that cannot run (``StartupError``: a port in use, a host that does not resolve, a directory
another gcs holds) has written nothing.

Quitting never kills a spawned vehicle in the air (``stop(how)``, ``gcs.shell.quitting``):
``"land"`` lands the fleet and exits once every heard vehicle is down; ``"leave"`` exits at once
without commanding anything. The first SIGINT/SIGTERM/SIGHUP lands (and waits), a second one
leaves. Spawned vehicles on the ground are stopped at exit; those still airborne are left
running, and the station prints their pids and ports and how to take them over. ``--out``
stations are served both ways by ``gcs.shell.outputs``.

With ``RunOptions.bus`` the station also opens the zenoh fleet bus (``gcs.bus.GcsBus`` over a
``gcs.bus.bridge.StationBridge``) on its own loop: ``bus.run()`` publishes at 10 Hz as a task
and the bus is closed in ``finally``. With ``RunOptions.operator`` the mission is operator-driven
(the TUI's): it waits for commands and runs until ``stop()``. ``gcs.shell.with_app`` runs the
station and the Textual TUI in one process and one loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import os
import signal
import socket
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from pathlib import Path

from formation.assignment import warm_up as assignment_warm_up
from formation.mission import Interrupt, MissionResult, Phase, VehicleExited
from formation.mission import events as ev
from formation.mission.effects import InterruptCause, Notice, NoticeKind, Reply
from formation.mission.text import describe, status_line
from formation.report import report_from_mission
from formation.safety import warm_up as safety_warm_up
from gcs.bus.bridge import StationBridge
from gcs.bus.node import BusConfig, BusEndpointInUse, GcsBus
from gcs.config import ENDPOINT_KINDS, GcsConfig, parse_endpoint
from gcs.core.station import StationCore
from gcs.mavlink.codec import Message
from gcs.mavlink.link import Outgoing
from gcs.shell.collector import no_collection, release_heap, settle_heap
from gcs.shell.journal import RunStart
from gcs.shell.outputs import OutStations
from gcs.shell.quitting import QUIT_LAND, QUIT_LEAVE, QUIT_MARGIN_S, Quit, left_flying_lines
from gcs.shell.rundir import RunDirInUse, claim_run_dir
from gcs.shell.runfiles import RunFiles
from gcs.shell.spawn import SpawnConfigError, SpawnedFleet, check_vehicle_config, spawn_params
from gcs.shell.spawned import SpawnedRun
from gcs.shell.udp import UdpLink

logger = logging.getLogger(__name__)

PROGRESS_EVERY_S = 5.0  # sim seconds between status lines


def _settle(fut: asyncio.Future[bool], value: bool) -> None:
    if not fut.done():
        fut.set_result(value)


class StartupError(Exception):
    """The station cannot run (a port in use, a host that does not resolve, a log directory
    another gcs holds): nothing has been written. One line for the user; exit status 2."""


class ScaledClock:
    """Sim seconds: wall (monotonic) time since start × speedup. ``t0_unix_s`` is the UNIX time of
    sim time 0 (the tlog stamps records with UNIX time)."""

    def __init__(self, speedup: float) -> None:
        self.speedup = speedup
        self._t0 = time.monotonic()
        self.t0_unix_s = time.time()

    def __call__(self) -> float:
        return (time.monotonic() - self._t0) * self.speedup


@dataclass(frozen=True)
class RunOptions:
    speedup: float
    log_dir: Path
    listen: str
    endpoints: tuple[str, ...] = ()
    out: tuple[str, ...] = ()
    out_commands: str = "signed"  # what --out stations may send the vehicles: signed | none | any
    spawn: bool = False
    duration_s: float | None = None
    bus: BusConfig | None = None  # open the zenoh fleet bus with this config
    operator: bool = False  # operator-driven mission (the TUI's) instead of the automatic one
    signing_key: bytes | None = field(default=None, repr=False)  # MAVLink 2 signing key (32 bytes), never printed
    signing_passphrase: str | None = field(default=None, repr=False)  # for --spawn's vehicles (environment)
    log_level: int = logging.WARNING  # also given to --spawn's vehicles
    per_run_dir: bool = False  # log_dir is a base: each run writes to its own log_dir/<UTC time>-<pid>/
    link_emulator: tuple[str, ...] | None = None  # with spawn: linkem flags, a link emulator before the vehicles


def _resolve(host: str, port: int, what: str) -> tuple[str, int]:
    try:
        return socket.gethostbyname(host), port
    except OSError as exc:
        raise StartupError(f"{what}: cannot resolve host {host!r} ({exc.strerror or exc})") from None


class GroundStation:
    def __init__(self, cfg: GcsConfig, opts: RunOptions, printer: Callable[[str], None] = print) -> None:
        self.cfg = cfg
        self.opts = opts
        self._printer = printer
        self.clock = ScaledClock(opts.speedup)
        self.core = StationCore.build(cfg, speedup=opts.speedup, operator=opts.operator, duration_s=opts.duration_s,
                                      signing_key=opts.signing_key, unused_streams_off=not opts.out,
                                      spawned=opts.spawn)
        self.link, self.fleet, self.mission = self.core.link, self.core.fleet, self.core.mission
        self._wake: asyncio.Future[bool] | None = None  # the control loop's wait; set by fresh leader telemetry
        self.bus: GcsBus | None = None
        self.bridge: StationBridge | None = None
        self.bus_ready = asyncio.Event()  # set once the bus is open (or failed to open: see bus_error)
        self.bus_error: BaseException | None = None
        self.udp: UdpLink | None = None
        self.spawn: SpawnedRun | None = None  # --spawn: the vehicles (and a link emulator) this run started
        self.spawned: SpawnedFleet | None = None  # their processes
        self.exits_told: set[int] = set()  # spawned vehicles whose exit the mission was told (once each)
        self.files: RunFiles | None = None  # the run's directory, once claimed, and what is written there
        self.log_dir: Path | None = None  # where this run writes, once claimed
        self.started = asyncio.Event()  # start-up is over: running, or failed (then run() raises)
        self.on_log_dir: Callable[[Path], None] | None = None  # called once the run directory is claimed
        self.listen_addr: tuple[str, int] | None = None  # bound host and port of the listener
        self.left_flying: dict[int, tuple[int, int]] = {}  # sysid -> (pid, UDP port) of spawned vehicles left running
        self.outs: OutStations | None = None  # --out: other ground stations served both ways
        self.quit = Quit()

    # -- plumbing --------------------------------------------------------------------------------
    @property
    def print(self) -> Callable[[str], None]:
        """The station's progress printer; a terminal that went away (SIGHUP, EIO) never stops the station."""
        return self._print_safely

    @print.setter
    def print(self, printer: Callable[[str], None]) -> None:
        self._printer = printer

    def _print_safely(self, line: str) -> None:
        try:
            self._printer(line)
        except (OSError, ValueError) as exc:  # EIO / EPIPE / a closed file
            logger.debug("progress line not printed (%s): %s", exc, line)

    def _send(self, out: list[Outgoing]) -> None:
        """Send what the core returned, in its order (see ``gcs.core.station``)."""
        if self.udp is not None:
            self.udp.flush(out)

    def request(self, make: Callable[[int], ev.Request], now_s: float,
                on_reply: Callable[[Reply], None] | None = None) -> None:
        """An operator request (the bus's): to the mission, and what it commands out at once."""
        self._send(self.core.request(make, now_s, on_reply))

    def _on_message(self, msg: Message) -> None:
        if self.core.heard(msg, self.clock()) and self._wake is not None:
            _settle(self._wake, True)  # the control loop runs the tick on the loop's next turn
        if self.outs is not None:
            self.outs.forward(msg)

    def _route_from_out(self, peer_id: Hashable, msg: Message) -> None:
        if self.outs is not None:
            self.outs.route(peer_id, msg)

    def _on_link_event(self, text: str) -> None:
        self.print(f"[gcs] {text}")  # a stream link (tcp) went down or came back

    def airborne(self) -> list[int]:
        """Heard vehicles that are not on the ground (by their last telemetry)."""
        return self.core.airborne()

    def _warm_up(self) -> None:
        """The solvers this mission will use imported now, while the vehicles boot, rather than at
        their first use in the air (~0.2 s each: a control loop held that long at a conflict or a
        failover); the modules do not import them, so a gcs that uses neither starts faster."""
        f = self.cfg.formation
        if f.safety_filter:
            safety_warm_up()
        if f.assign_slots == "optimal":
            assignment_warm_up()

    def _on_signal(self, signum: int) -> None:
        self.quit.signals += 1
        name = signal.Signals(signum).name
        if self.quit.signals > 1:
            self.print(f"[gcs] {name} again: exiting now; anything still airborne is left running")
            self.stop(QUIT_LEAVE, InterruptCause.SIGNAL, name)
            return
        hint = f" (again to exit at once, leaving airborne vehicles running; pid {os.getpid()})"
        if self.opts.operator:
            self.stop(QUIT_LAND, InterruptCause.SIGNAL, name)
            self.print(f"[gcs] {name}: exiting when the fleet is down{hint}")
            return
        up = self.airborne()
        self._send(self.core.send(Interrupt(InterruptCause.SIGNAL, name), self.clock()))
        self.print(f"[gcs] {name}: landing the fleet; exiting when it is down{hint}" if up else
                   f"[gcs] {name}: nothing airborne: stopping")

    def stop(self, how: str | None = QUIT_LAND, cause: InterruptCause = InterruptCause.QUIT,
             signal_name: str | None = None) -> None:
        """Stop the station (the TUI quit, ``how`` from ``App.exit``; ``None`` is ``"land"``).

        ``"land"``: anything airborne is told to land and the station exits once every heard
        vehicle is down (or the land timeout passed: what is still up is left running).
        ``"leave"``: exit now, commanding nothing; airborne spawned vehicles are left running."""
        interrupt = Interrupt(cause, signal_name)
        if not self.quit.ask(how, interrupt, self.clock()):
            return
        if self.quit.how == QUIT_LAND and self.airborne():
            self._send(self.core.send(interrupt, self.quit.started_s))
            said = describe(Notice(NoticeKind.INTERRUPTED, data={"cause": cause, "signal": signal_name}))
            self.print(f"[gcs] {said}, exiting when it is down")

    def _open_bus(self, loop: asyncio.AbstractEventLoop) -> asyncio.Task[None] | None:
        if self.opts.bus is None:
            return None
        try:
            self.bridge = StationBridge(self.core, self.clock, request=self.request, speedup=self.opts.speedup,
                                        shape=self.cfg.formation.shape, rate_window_s=self.link.config.rate_window_s)
            self.bus = GcsBus(self.bridge, self.bridge, self.opts.bus, loop=loop, clock=self.clock).open()
        except BusEndpointInUse as exc:
            self.bus_error = exc
            raise StartupError(f"fleet bus endpoint {exc.endpoint} is in use — another gcs (with its TUI or "
                               f"--bus)? use --bus-listen {exc.suggestion}") from exc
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
    async def _open_listener(self, host: str, port: int) -> UdpLink:
        try:
            return await UdpLink.open(self.link, host, port, clock=self.clock, on_message=self._on_message,
                                      on_event=self._on_link_event, on_message_from=self._route_from_out)
        except OSError as exc:
            where = f"udpin:{host}:{port}"
            if exc.errno == errno.EADDRINUSE:
                raise StartupError(f"{where} is in use — another gcs, QGC or MAVProxy? "
                                   f"use --listen udpin:{host}:PORT") from exc
            raise StartupError(f"cannot listen on {where}: {exc.strerror or exc}") from exc

    def _claim_log_dir(self) -> RunFiles:
        try:
            self.files = RunFiles(claim_run_dir(self.opts.log_dir, per_run=self.opts.per_run_dir))
        except RunDirInUse as exc:
            raise StartupError(str(exc)) from exc
        except OSError as exc:
            raise StartupError(f"cannot use the log directory {self.opts.log_dir}: {exc.strerror or exc}") from exc
        self.log_dir = self.files.path
        if self.on_log_dir is not None:
            self.on_log_dir(self.log_dir)
        return self.files

    async def run(self) -> MissionResult:
        loop = asyncio.get_running_loop()
        opts = self.opts
        _, host, port = parse_endpoint(opts.listen, allowed=("udpin",))
        installed = []
        bus_task: asyncio.Task[None] | None = None
        try:
            # Everything that may refuse to run comes first; nothing is written until it has passed.
            self.udp = await self._open_listener(host, port)
            assert self.udp.transport is not None
            bound_port = self.udp.transport.get_extra_info("sockname")[1]
            self.listen_addr = (host, bound_port)
            for e in opts.endpoints:
                kind, h, p = parse_endpoint(e, allowed=ENDPOINT_KINDS)
                if kind in ("tcp", "serial"):
                    self.udp.add_stream(kind, h, p)
                else:
                    self.link.add_peer(_resolve(h, p, f"--endpoint {e}"))
            if opts.out:
                addrs = [_resolve(h, p, f"--out {o}")
                         for o, (_, h, p) in ((o, parse_endpoint(o, ("udp", "udpout"))) for o in opts.out)]
                self.outs = OutStations(addrs, opts.out_commands, self.link, self.fleet, self.udp, self.print)
            if opts.spawn:
                try:   # a bad [fleet.params] name is refused before anything is spawned or written
                    check_vehicle_config(self.cfg)
                except SpawnConfigError as exc:
                    raise StartupError(str(exc)) from exc
            bus_task = self._open_bus(loop)
            files = self._claim_log_dir()
            log_dir = files.path
            files.open(self.cfg, RunStart(self.clock.t0_unix_s, opts.speedup, opts.operator, opts.duration_s,
                                          self.cfg.gcs.sysid))
            self.udp.tlog = files.tlog
            self.core.driver.journal = files.journal
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # SIGHUP: the terminal went away
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    loop.add_signal_handler(sig, self._on_signal, sig)
                    installed.append(sig)
            self.print(f"[gcs] listening on {host}:{bound_port}, {len(self.cfg.fleet.vehicles)} vehicles, "
                       f"speedup {opts.speedup:g}, logs in {log_dir}"
                       + (", MAVLink signing on" if opts.signing_key is not None else ""))
            if opts.spawn:
                self.spawn = SpawnedRun.start(self.cfg, log_dir, bound_port, opts.speedup, self.print,
                                              link_emulator=opts.link_emulator,
                                              signing_passphrase=opts.signing_passphrase, log_level=opts.log_level)
                self.spawned = self.spawn.fleet
            self._warm_up()
            self.started.set()
            settle_heap()  # start-up's objects are never walked by the collector again
            return await self._control_loop()
        finally:
            release_heap()  # a process that runs several stations (the tests) frees each one's objects
            self.started.set()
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
            if self.spawn is not None:
                self._stop_spawned(self.spawn)
            if self.udp is not None:
                self.udp.close()
            if self.files is not None:
                self.files.close(report_from_mission(self.mission, self.core.events,
                                                     separation=self.core.separation.report()),
                                 {"config": self.cfg.source, "speedup": opts.speedup,
                                  "real_time_factor": self.core.realtime.report()}, self.print)

    def _stop_spawned(self, spawn: SpawnedRun) -> None:
        """Stop the spawned vehicles on the ground; leave those in the air running, and say how to reach them."""
        self.left_flying = spawn.stop_vehicles(set(self.airborne()))
        params = spawn_params(self.cfg, self.cfg.fleet.vehicles[0])  # the GCS failsafe they were given
        for line in left_flying_lines(self.left_flying, self.listen_addr, config_source=self.cfg.source,
                                      speedup=self.opts.speedup, autopilot=self.cfg.fleet.autopilot,
                                      told_to_land=self.mission.interrupted, params=params):
            self.print(line)
        spawn.stop_emulator(self.print)

    async def _control_loop(self) -> MissionResult:
        assert self.udp is not None
        loop = asyncio.get_running_loop()
        speedup = self.opts.speedup
        shown_events = 0
        core = self.core
        next_progress_s = 0.0
        mission = self.mission
        by_telemetry = False
        while True:
            now = self.clock()
            with no_collection():  # a collection inside the tick would delay all its setpoints
                self.udp.flush(core.tick(now, by_telemetry=by_telemetry))
            if self.files is not None:
                self.files.flush()  # a SIGKILL loses at most this tick: `gcs rebuild` replays up to here
            for text in self.link.pop_warnings():
                self.print(f"[gcs] warning: {text}")
            if self.spawned is not None and mission.result is None:
                # A spawned vehicle's exit is a lost vehicle (failover, an empty slot, or the fleet
                # holds, as the plan says), told once; a vehicle out of the formation changes nothing.
                for s, rc in self.spawned.dead().items():
                    if s not in self.exits_told:
                        self.exits_told.add(s)
                        self._send(core.send(VehicleExited(s, rc), now))
            for e in core.events[shown_events:]:
                if e.notice.kind is NoticeKind.FINISHED:
                    continue  # the final "OK: ..." is the CLI's last line (once)
                self.print(f"[gcs] t={e.t_s - (mission.started_s or 0.0):7.1f}s  {describe(e.notice)}")
            shown_events = len(core.events)
            if now >= next_progress_s and mission.phase in (Phase.FORM_UP, Phase.FLY, Phase.LAND, Phase.TAKEOFF):
                self.print("[gcs] " + status_line(mission, now))
                next_progress_s = now + PROGRESS_EVERY_S
            ended = await self._quit_result(now)
            if ended is not None:
                return ended
            if mission.finished:
                assert mission.result is not None
                return mission.result
            by_telemetry = await self._wait_for_tick(loop, speedup)

    async def _wait_for_tick(self, loop: asyncio.AbstractEventLoop, speedup: float) -> bool:
        """Until the leader's fresh telemetry triggers the next tick (True) or the fallback timer does."""
        delay_wall_s = (self.core.deadline_s() - self.clock()) / speedup
        if delay_wall_s <= 0.0:
            await asyncio.sleep(0)  # let the loop breathe (IO, the bus) between back-to-back ticks
            return False
        wake: asyncio.Future[bool] = loop.create_future()
        self._wake = wake
        timer = loop.call_later(delay_wall_s, _settle, wake, False)
        try:
            await wake
        finally:
            timer.cancel()
            self._wake = None
        return wake.result()

    async def _quit_result(self, now: float) -> MissionResult | None:
        """How a requested stop ends the run now, or None to keep running (landing)."""
        if self.quit.leaving_by_signal and self.mission.result is None:
            await self._drain(2.0)  # the LAND commands of the first signal: a moment to be acknowledged
        return self.quit.outcome(now, self.airborne(), self.mission, operator=self.opts.operator)

    def plan_land_timeout_s(self) -> float:
        return float(self.mission.plan.land_timeout_s)

    def quit_wall_timeout_s(self) -> float:
        """Wall seconds a landing quit may take at most (the land timeout at this speedup, and a margin)."""
        return (self.plan_land_timeout_s() + 2 * QUIT_MARGIN_S) / self.opts.speedup + 30.0

    async def _drain(self, wall_s: float) -> None:
        end = time.monotonic() + wall_s
        while time.monotonic() < end and self.link.commands.in_flight():
            self._send(self.core.tick(self.clock()))
            await asyncio.sleep(0.02)


def run(cfg: GcsConfig, opts: RunOptions, printer: Callable[[str], None] = print) -> MissionResult:
    station = GroundStation(cfg, opts, printer)
    return asyncio.run(station.run())


__all__ = ["QUIT_LAND", "QUIT_LEAVE", "GroundStation", "RunOptions", "ScaledClock", "StartupError", "run"]
