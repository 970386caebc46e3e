"""Helpers for the vehicle tests (imported by test modules and conftest.py; never a test module).

- In process, byte level: ``Sim`` (a real Vehicle + Endpoint in sim time), ``Gcs`` (a scripted
  ground station), ``RecordingVehicle`` (an EndpointVehicle that records what the endpoint calls).
- Over real UDP: ``start_vehicle`` (a ``vehicle_sim`` process: a ``tests.support.procs.Child``;
  give it ``--port 0``, the client learns its address from the first datagram), ``Client`` (a raw
  pymavlink GCS).
- ``FakeClock`` for anything that takes a clock.
"""

from __future__ import annotations

import select
import socket
import sys
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.support.procs import Child
from tests.support.wait import eventually
from vehicle_sim.autopilot import Estimate
from vehicle_sim.endpoint import Endpoint, EndpointVehicle
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import GuidedCommand, Stop
from vehicle_sim.telemetry import Home, Telemetry
from vehicle_sim.vehicle import Vehicle

M = mavlink2
GCS_ADDR = ("10.0.0.1", 14550)
SPEEDUP = 10.0      # --speedup of the e2e vehicle processes


class FakeClock:
    """A clock that moves only when told: ``clock()`` returns ``t``; ``advance(dt)``."""

    def __init__(self, t: float = 1_000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


class RecordingVehicle:
    """An :class:`~vehicle_sim.endpoint.EndpointVehicle` that passes every call to a real Vehicle
    and records the commands and reports the endpoint makes (name, args, kwargs)."""

    def __init__(self, inner: Vehicle) -> None:
        self.inner = inner
        self.calls: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []

    def of(self, name: str) -> list[tuple[tuple[Any, ...], dict[str, Any]]]:
        return [(a, kw) for n, a, kw in self.calls if n == name]

    def _record(self, name: str, *args: Any, **kw: Any) -> None:
        self.calls.append((name, args, kw))

    @property
    def params(self) -> ParamStore:
        return self.inner.params

    @property
    def armed(self) -> bool:
        return self.inner.armed

    @property
    def estimate(self) -> Estimate:
        return self.inner.estimate

    def telemetry(self) -> Telemetry:
        return self.inner.telemetry()

    def pop_status_texts(self) -> list[tuple[int, str]]:
        return self.inner.pop_status_texts()

    def gcs_heartbeat(self, sysid: int) -> None:
        self._record("gcs_heartbeat", sysid)
        self.inner.gcs_heartbeat(sysid)

    def arm(self, force: bool = False) -> int:
        self._record("arm", force=force)
        return self.inner.arm(force=force)

    def disarm(self, force: bool = False) -> int:
        self._record("disarm", force=force)
        return self.inner.disarm(force=force)

    def set_mode(self, mode: int) -> int:
        self._record("set_mode", mode)
        return self.inner.set_mode(mode)

    def takeoff(self, alt_rel_m: float) -> int:
        self._record("takeoff", alt_rel_m)
        return self.inner.takeoff(alt_rel_m)

    def guided_setpoint(self, cmd: GuidedCommand | Stop) -> None:
        self._record("guided_setpoint", cmd)
        self.inner.guided_setpoint(cmd)

    def follow_target(self, sysid: int, lat_deg: float, lon_deg: float, alt_msl_m: float, vn_m_s: float,
                      ve_m_s: float, vd_m_s: float, hdg_rad: float | None, now_s: float,
                      rel_alt_m: float | None = None) -> None:
        args = (sysid, lat_deg, lon_deg, alt_msl_m, vn_m_s, ve_m_s, vd_m_s, hdg_rad, now_s)
        kw = {} if rel_alt_m is None else {"rel_alt_m": rel_alt_m}
        self._record("follow_target", *args, **kw)
        self.inner.follow_target(*args, rel_alt_m=rel_alt_m)


def decode(packets: list[tuple[bytes, object]], addr: object) -> list[mavlink2.MAVLink_message]:
    """Decode the packets sent to ``addr`` (one fresh parser per packet: each is a datagram)."""
    out = []
    for data, dest in packets:
        if dest != addr:
            continue
        p = mavlink2.MAVLink(None)
        msgs = p.parse_buffer(data) or []
        assert len(msgs) == 1, "one MAVLink packet per datagram"
        out.append(msgs[0])
    return out


def has_position_estimate(latest: dict[str, Any]) -> bool:
    """The latest EKF_STATUS_REPORT shows an absolute horizontal position, not in constant-position
    mode (what ArduCopter needs to arm in GUIDED; the GPS fix comes earlier)."""
    ekf = latest.get("EKF_STATUS_REPORT")
    return ekf is not None and bool(ekf.flags & M.EKF_POS_HORIZ_ABS) and not ekf.flags & M.EKF_CONST_POS_MODE


def of_type(msgs, name: str) -> list:
    return [m for m in msgs if m.get_type() == name]


class Sim:
    """A real Vehicle + Endpoint stepped in sim time; every packet sent is recorded.

    ``wrap`` puts something between the endpoint and the vehicle (e.g. ``RecordingVehicle``):
    the endpoint talks to ``sim.link_vehicle``; the sim steps ``sim.vehicle``."""

    def __init__(self, sysid: int = 1, wrap: Callable[[Vehicle], EndpointVehicle] | None = None,
                 log_clock: Callable[[], float] = time.monotonic, **vehicle_kw: Any) -> None:
        self.vehicle = Vehicle(sysid, **vehicle_kw)
        self.link_vehicle = self.vehicle if wrap is None else wrap(self.vehicle)
        self.endpoint = Endpoint(self.link_vehicle, sysid, outputs=[GCS_ADDR], log_clock=log_clock)
        self.sent: list[tuple[bytes, object]] = []

    @property
    def now(self) -> float:
        return self.vehicle.time_s

    def run(self, seconds: float) -> list[tuple[bytes, object]]:
        """Step the vehicle, ticking the endpoint after every step; returns what was sent."""
        out = []
        for _ in range(round(seconds / self.vehicle.dt_s)):
            self.vehicle.step()
            out += self.endpoint.tick(self.now)
        self.sent += out
        return out

    def receive(self, data: bytes, addr=GCS_ADDR) -> list[tuple[bytes, object]]:
        out = self.endpoint.receive(data, addr, self.now)
        self.sent += out
        return out


class Gcs:
    """A ground station peer (sysid 255, compid 190 like QGC) talking to a Sim."""

    def __init__(self, sim: Sim, addr=GCS_ADDR, sysid: int = 255, compid: int = 190) -> None:
        self.sim = sim
        self.addr = addr
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)

    def pack(self, msg) -> bytes:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def send(self, msg) -> list[mavlink2.MAVLink_message]:
        """Send one message; return the decoded replies addressed to us."""
        return decode(self.sim.receive(self.pack(msg), self.addr), self.addr)

    def heartbeat(self):
        return self.send(self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))

    def command_long(self, command: int, *params: float, confirmation: int = 0, target=(1, 1)):
        p = list(params) + [0.0] * (7 - len(params))
        return self.send(self.mav.command_long_encode(target[0], target[1], command, confirmation, *p))

    def command_int(self, command: int, frame: int, *params: float, x: int = 0, y: int = 0, z: float = 0.0,
                    target=(1, 1)):
        p = list(params) + [0.0] * (4 - len(params))
        return self.send(self.mav.command_int_encode(target[0], target[1], frame, command, 0, 0, *p, x, y, z))

    def ack(self, replies, command: int) -> int:
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, f"exactly one COMMAND_ACK expected, got {acks}"
        assert acks[0].command == command
        assert (acks[0].target_system, acks[0].target_component) == (self.mav.srcSystem, self.mav.srcComponent)
        return acks[0].result

    def set_mode(self, mode: int) -> int:
        return self.ack(self.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode),
                        M.MAV_CMD_DO_SET_MODE)

    def arm(self, force: bool = False) -> int:
        return self.ack(self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989 if force else 0),
                        M.MAV_CMD_COMPONENT_ARM_DISARM)

    def takeoff(self, alt_m: float) -> int:
        return self.ack(self.command_long(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m), M.MAV_CMD_NAV_TAKEOFF)

    def velocity(self, vn: float, ve: float, vd: float, yaw_rate: float = 0.0, frame: int = M.MAV_FRAME_LOCAL_NED):
        return self.send(self.mav.set_position_target_local_ned_encode(
            0, 1, 1, frame, 1479, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, yaw_rate))


def airborne(alt_m: float = 5.0) -> tuple[Sim, Gcs]:
    """A Sim hovering at ``alt_m`` in GUIDED, armed."""
    sim = Sim()
    gcs = Gcs(sim)
    sim.run(2.5)   # GPS lock
    assert gcs.set_mode(M.COPTER_MODE_GUIDED) == M.MAV_RESULT_ACCEPTED
    assert gcs.arm() == M.MAV_RESULT_ACCEPTED
    assert gcs.takeoff(alt_m) == M.MAV_RESULT_ACCEPTED
    for _ in range(40):
        sim.run(0.5)
        if sim.vehicle.telemetry().landed_state == M.MAV_LANDED_STATE_IN_AIR:
            break
    assert sim.vehicle.telemetry().landed_state == M.MAV_LANDED_STATE_IN_AIR
    return sim, gcs


def take_off(sysid: int = 1, home: Home | None = None, alt_m: float = 10.0, settle_s: float = 0.0,
             **params: float) -> Vehicle:
    """An in-process Vehicle (no MAVLink) in GUIDED, armed and hovering at ``alt_m``: GPS lock,
    GUIDED, arm, NAV_TAKEOFF until the takeoff completes, then ``settle_s`` more of hover."""
    ok = mavlink2.MAV_RESULT_ACCEPTED
    v = Vehicle(sysid, home=home, params=ParamStore(params))
    v.run(2.5)  # GPS lock
    assert v.set_mode(Mode.GUIDED) == ok
    assert v.arm() == ok
    assert v.takeoff(alt_m) == ok
    for _ in range(40):
        v.run(0.5)
        if not v.taking_off:
            break
    assert not v.taking_off and not v.landed
    v.run(settle_s)
    return v


# ---------------------------------------------------------------- real processes over UDP
def start_vehicle(*args: str, **popen: Any) -> Child:
    """A ``vehicle_sim`` process (stdout and stderr read as they come; ``stop`` it when done)."""
    return Child([sys.executable, "-m", "vehicle_sim.cli", *args], **popen)


class Client:
    """A GCS (``sysid``/190) on its own UDP socket; the vehicle is started with --gcs pointing here."""

    def __init__(self, sysid: int = 255) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.rx = mavlink2.MAVLink(None)
        self.rx.robust_parsing = True
        self.latest: dict[str, mavlink2.MAVLink_message] = {}
        self.acks: list[mavlink2.MAVLink_message] = []
        self.texts: list[str] = []
        self.vehicle_addr: tuple[str, int] | None = None
        self._last_hb = 0.0

    def close(self) -> None:
        self.sock.close()

    def send(self, msg) -> None:
        assert self.vehicle_addr is not None
        self.sock.sendto(bytes(msg.pack(self.mav)), self.vehicle_addr)
        self.mav.seq = (self.mav.seq + 1) % 256

    def pump(self, timeout: float = 0.02) -> None:
        """Receive whatever arrives within ``timeout``; send our 1 Hz heartbeat."""
        if self.vehicle_addr and time.monotonic() - self._last_hb > 1.0:
            self._last_hb = time.monotonic()
            self.send(self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
        end = time.monotonic() + timeout
        while True:
            r, _, _ = select.select([self.sock], [], [], max(0.0, end - time.monotonic()))
            if not r:
                return
            data, addr = self.sock.recvfrom(65535)
            for m in self.rx.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA" or m.get_srcSystem() != 1:
                    continue
                self.vehicle_addr = addr
                self.latest[m.get_type()] = m
                if m.get_type() == "COMMAND_ACK":
                    self.acks.append(m)
                elif m.get_type() == "STATUSTEXT":
                    self.texts.append(m.text)

    def wait(self, what: str, pred: Callable[[], bool], timeout: float = 10.0,
             every: Callable[[], None] | None = None) -> None:
        """Until ``pred()``, pumping the socket (and calling ``every``) between tries."""
        def between() -> None:
            self.pump()
            if every:
                every()
        self.pump()
        eventually(pred, timeout, what, between=between,
                   detail=lambda: f"latest={sorted(self.latest)} texts={self.texts[-5:]}")

    def command(self, command: int, *params: float, timeout: float = 5.0) -> int:
        """COMMAND_LONG with MAVSDK-style retries (confirmation += 1); returns the ACK result."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(5):
            self.acks.clear()
            self.send(self.mav.command_long_encode(1, 1, command, confirmation, *p))
            deadline = time.monotonic() + timeout / 5
            while time.monotonic() < deadline:
                self.pump()
                for a in self.acks:
                    if a.command == command:
                        return a.result
        raise AssertionError(f"no COMMAND_ACK for {command}")

    def velocity(self, vn: float, ve: float, vd: float, yaw_rate: float) -> None:
        self.send(self.mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479, 0, 0, 0,
                                                                vn, ve, vd, 0, 0, 0, 0, yaw_rate))

    def rel_alt_m(self) -> float:
        g = self.latest.get("GLOBAL_POSITION_INT")
        return g.relative_alt / 1000 if g else -1.0
