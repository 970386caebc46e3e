"""``--spawn``: start one vehicle_sim OS process per configured vehicle, and stop them all.

gcs never imports vehicle_sim (it must fly real vehicles); it only runs it as a separate
program, ``python -m vehicle_sim.cli``. Each process gets its sysid, home, speedup and seed
from the config, the ``[fleet.params]`` parameter overrides (with the vehicle's own ``params``
over them), a free local UDP port, and ``--gcs`` pointing at our listener. ``stop()``
terminates them (SIGTERM, then SIGKILL after a grace period) and is safe to call twice; an
``atexit`` hook makes sure no process outlives gcs, except those ``detach``ed on purpose (the
station never kills a vehicle in the air: it leaves it running and says how to reach it).
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import os
import re
import select
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import IO

from gcs.config import GcsConfig, VehicleConfig, spawn_home

logger = logging.getLogger(__name__)

STOP_GRACE_S = 3.0
SIGNING_ENV = "SKEIN_SIGNING_PASSPHRASE"  # how a spawned vehicle gets the passphrase (not argv: ps shows argv)

# What a spawned vehicle does when its gcs goes silent, unless [fleet.params] sets it (0: off): it
# lands where it is, so a failed or killed run's fleet never hovers on with nobody in charge (and
# takes the machine from the next run). ArduCopter: FS_GCS_ENABLE 5 (Land) once no HEARTBEAT of
# MAV_GCS_SYSID came for FS_GCS_TIMEOUT (5 s by default); PX4: NAV_DLL_ACT 3 (Land) after
# COM_DL_LOSS_T (10 s) and a Hold of COM_FAIL_ACT_T (5 s). Both only once a GCS was heard.
GCS_FAILSAFE: dict[str, tuple[str, float]] = {"ardupilot": ("FS_GCS_ENABLE", 5), "px4": ("NAV_DLL_ACT", 3)}


def free_udp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


def _hold_udp_ports(n: int, host: str = "127.0.0.1") -> list[socket.socket]:
    """``n`` bound UDP sockets on distinct free ports (the caller closes them)."""
    held: list[socket.socket] = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            held.append(s)
            s.bind((host, 0))
    except BaseException:
        for s in held:
            s.close()
        raise
    return held


def spawn_params(cfg: GcsConfig, v: VehicleConfig) -> dict[str, float]:
    """The parameters spawned vehicle ``v`` gets: ``[fleet.params]`` with its own over them, and
    the GCS failsafe (``GCS_FAILSAFE``) where they do not set it."""
    name, value = GCS_FAILSAFE[cfg.fleet.autopilot]
    return {name: value, **cfg.fleet.params_of(v)}


def vehicle_command(cfg: GcsConfig, sysid: int, gcs_host: str, gcs_port: int, port: int, speedup: float, *,
                    bind_host: str = "127.0.0.1") -> list[str]:
    v = next(v for v in cfg.fleet.vehicles if v.sysid == sysid)
    lat, lon, alt, hdg = spawn_home(cfg.fleet, v)
    return [
        sys.executable, "-m", "vehicle_sim.cli",
        "--sysid", str(sysid),
        "--gcs", f"{gcs_host}:{gcs_port}",
        "--port", str(port),
        "--bind", bind_host,
        f"--home={lat:.9f},{lon:.9f},{alt:.3f},{hdg % 360.0:.3f}",  # "=": a negative latitude is no flag
        "--speedup", f"{speedup:g}",
        "--seed", str(sysid),
        "--autopilot", cfg.fleet.autopilot,   # [fleet] autopilot: which personality
        # [fleet.params], this vehicle's own params over them: the simulated airframe's tuning
        # (vehicle_sim checks the names), and the GCS failsafe unless they set it.
        *(f"--param={name}={value!r}" for name, value in spawn_params(cfg, v).items()),
    ]


# The share of one core a vehicle_sim takes at real time with the gcs's streams (README, "where a
# vehicle's CPU goes"): what ``spawn_increment`` expects a spawned fleet to need.
VEHICLE_CORE_SHARE = 0.015
AUTO_NICE = 10


def usable_cpus() -> int | None:
    """The cores this process may run on (its affinity: a container's share), else the machine's."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count()


def spawn_increment(cfg: GcsConfig, speedup: float, cpu_count: int | None) -> int:
    """How much nicer than the gcs its spawned followers run: ``[fleet] spawn_nice`` if set; unset,
    ``AUTO_NICE`` when the fleet would take at least half of the machine's ``cpu_count`` cores
    (vehicles × speedup × ``VEHICLE_CORE_SHARE``), else 0. A nicer process waits behind the gcs for
    a CPU (tens of ms under Linux's EEVDF whenever the gcs runs): the price of a gcs on time at 100
    vehicles, but for a handful of vehicles at --speedup 8 it only made holes of up to 0.8 sim s
    in their telemetry, and the formation swung (configs/v5.toml, 3 runs of 5: up to 0.42 m RMS against 0.007 m)."""
    if cfg.fleet.spawn_nice is not None:
        return cfg.fleet.spawn_nice
    need = len(cfg.fleet.vehicles) * max(speedup, 1.0) * VEHICLE_CORE_SHARE
    return AUTO_NICE if need >= 0.5 * max(1, cpu_count or 1) else 0


def _lower_priority(pid: int, increment: int) -> None:
    """Make process ``pid`` ``increment`` nicer than this one (``spawn_increment``), capped at
    19. Set from here, right after the start, rather than in the child (a pre-exec hook is not
    safe in a process with threads: zenoh's); a vehicle that runs a few ms at our priority first
    loses nothing. Raising niceness needs no privilege; where it fails the vehicle keeps ours.

    This works because the vehicles stay in our session (see ``SpawnedFleet.start``): where
    Linux's autogroup scheduling is on (``/proc/sys/kernel/sched_autogroup_enabled``, the default
    of most kernels) every session is a scheduling group of its own, and a nice value only ranks
    the processes inside one group."""
    if increment <= 0 or not hasattr(os, "setpriority"):
        return
    try:
        os.setpriority(os.PRIO_PROCESS, pid, min(19, os.getpriority(os.PRIO_PROCESS, 0) + increment))
    except OSError as e:  # the process already exited (it reports that itself), or a sandbox forbids it
        logger.info("could not lower the CPU priority of pid %d: %s", pid, e)


class SpawnConfigError(ValueError):
    """The configuration would make every spawned vehicle_sim refuse to start (its one-line reason)."""


def check_vehicle_config(cfg: GcsConfig, timeout_s: float = 30.0) -> None:
    """Run ``vehicle_sim --check`` with what the vehicles would get ([fleet] autopilot, [fleet.params],
    each vehicle's own ``params``): a parameter the personality does not have, or a bad value, is
    an error naming the key, the vehicle and the config file before anything is spawned (gcs may
    not import vehicle_sim: it asks the program). One check for the fleet's parameters (the first
    vehicle), one more per vehicle with parameters of its own."""
    for i, v in enumerate(cfg.fleet.vehicles):
        if i == 0 or v.params:
            _check_vehicle(cfg, i, timeout_s)


def _check_vehicle(cfg: GcsConfig, index: int, timeout_s: float) -> None:
    v = cfg.fleet.vehicles[index]
    cmd = [*vehicle_command(cfg, v.sysid, "127.0.0.1", 14550, 0, 1.0), "--check"]
    proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=timeout_s)
    if proc.returncode == 0:
        return
    reason = (proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
    reason = reason.removeprefix("vehicle_sim: error: ")
    name = reason.split(":")[0].removeprefix("--param").strip().split("=")[0]
    if name and " " not in name:
        key = (f"fleet.vehicles[{index}].params.{name} (vehicle {v.sysid})" if name in v.params
               else f"fleet.params.{name}")
        raise SpawnConfigError(f"{cfg.source}: {key}: {reason.partition(': ')[2] or reason} "
                               f"(fleet.autopilot = {cfg.fleet.autopilot!r})")
    raise SpawnConfigError(f"{cfg.source}: vehicle_sim {v.sysid} would not start: {reason}")


@dataclass
class SpawnedFleet:
    processes: dict[int, subprocess.Popen[bytes]] = field(default_factory=dict)
    ports: dict[int, int] = field(default_factory=dict)

    @classmethod
    def start(cls, cfg: GcsConfig, gcs_port: int, speedup: float, *, gcs_host: str = "127.0.0.1",
              log: IO[bytes] | None = None, signing_passphrase: str | None = None,
              log_level: str | None = None) -> SpawnedFleet:
        fleet = cls()
        env = None
        if signing_passphrase is not None:
            env = {**os.environ, SIGNING_ENV: signing_passphrase}
        atexit.register(fleet.stop)
        # Every vehicle's port is chosen while the others' are still held: a port closed and handed
        # over at once can be chosen again by the next pick (random ephemeral ports: with 100
        # vehicles two picks collided about once in five fleets); each is let go just before its
        # vehicle starts.
        increment = spawn_increment(cfg, speedup, usable_cpus())
        held = _hold_udp_ports(len(cfg.fleet.vehicles))
        try:
            for v, sock in zip(cfg.fleet.vehicles, held, strict=True):
                port = sock.getsockname()[1]
                sock.close()
                cmd = vehicle_command(cfg, v.sysid, gcs_host, gcs_port, port, speedup)
                if env is not None:
                    cmd += ["--signing-key-env", SIGNING_ENV]
                if log_level is not None:
                    cmd += ["--log-level", log_level]
                # Own process group: a terminal's Ctrl-C reaches gcs only; gcs lands, then stops
                # them. Not a session of its own: with Linux autogroups each session weighs as
                # much as the whole gcs whatever its nice value (100 vehicles kept the gcs waiting
                # for a CPU a third of the time), and only root may renice an autogroup in a loop.
                logger.debug("spawning vehicle %d: %s", v.sysid, " ".join(cmd))  # argv never holds the key
                proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log or subprocess.DEVNULL,
                                        stderr=log or subprocess.DEVNULL, process_group=0,
                                        env=env)
                # The leader's telemetry clocks every follower's setpoint (it triggers the control
                # tick): a late leader sample delays the whole formation, so it keeps our priority.
                if v.role != "leader":
                    _lower_priority(proc.pid, increment)
                logger.info("vehicle_sim %d started: pid %d, UDP port %d", v.sysid, proc.pid, port)
                fleet.processes[v.sysid] = proc
                fleet.ports[v.sysid] = port
        except BaseException:
            fleet.stop()
            raise
        finally:
            for sock in held:
                sock.close()
        return fleet

    def alive(self) -> list[int]:
        """Sysids of the spawned vehicles still running."""
        return [s for s, p in self.processes.items() if p.poll() is None]

    def detach(self, sysids: list[int]) -> dict[int, tuple[int, int]]:
        """Stop managing these vehicles: ``stop()`` (and the exit hook) will not touch them, so they
        outlive gcs (vehicles left in the air). Returns sysid -> (pid, UDP port)."""
        left = {}
        for s in sysids:
            proc = self.processes.pop(s)
            left[s] = (proc.pid, self.ports.pop(s))
            logger.info("vehicle_sim %d (pid %d) left running", s, proc.pid)
        return left

    def dead(self) -> dict[int, int]:
        """Spawned vehicles that have exited: sysid → return code."""
        return {s: p.returncode for s, p in self.processes.items() if p.poll() is not None}

    def stop(self) -> None:
        procs = list(self.processes.values())
        for p in procs:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.terminate()
        for p in procs:
            try:
                p.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                logger.warning("vehicle_sim pid %d ignored SIGTERM for %g s: killing it", p.pid, STOP_GRACE_S)
                with contextlib.suppress(ProcessLookupError):
                    p.kill()
                p.wait()


@dataclass
class SpawnedEmulator:
    """``gcs --spawn --link-emulator FLAGS``: one ``python -m gcs.shell.linkem`` between the spawned
    vehicles and the gcs (vehicles → ``port`` → the gcs's listener), in its own session."""

    process: subprocess.Popen[str]
    port: int
    flags: tuple[str, ...]

    @classmethod
    def start(cls, flags: Sequence[str], gcs_port: int, *, host: str = "127.0.0.1",
              timeout_s: float = 20.0) -> SpawnedEmulator:
        cmd = [sys.executable, "-m", "gcs.shell.linkem", "--listen", f"{host}:0", "--to", f"{host}:{gcs_port}",
               *flags]
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, start_new_session=True)
        assert proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        seen = []
        while time.monotonic() < deadline:  # its first line names the port it bound (port 0: any free)
            if not select.select([proc.stdout], [], [], max(0.0, deadline - time.monotonic()))[0]:
                break
            line = proc.stdout.readline()
            if not line:
                break
            seen.append(line.strip())
            m = re.match(r"linkem: listening on [^ ]*:(\d+) ", line)
            if m:
                return cls(proc, int(m.group(1)), tuple(flags))
        with contextlib.suppress(ProcessLookupError):
            proc.kill()
        proc.wait()
        raise OSError(f"the link emulator did not start: {' / '.join(seen) or 'no output'}")

    def stop(self) -> str:
        """SIGTERM; returns its counters (what it printed at exit)."""
        if self.process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.process.terminate()
        try:
            out, _ = self.process.communicate(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            out, _ = self.process.communicate()
        return out or ""
