"""Byte-level helpers for the vehicle endpoint tests: a scripted ground station, a fake clock."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.endpoint import Endpoint
from vehicle_sim.modes import Mode
from vehicle_sim.params import ParamStore
from vehicle_sim.vehicle import Vehicle

M = mavlink2
GCS_ADDR = ("10.0.0.1", 14550)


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


def of_type(msgs, name: str) -> list:
    return [m for m in msgs if m.get_type() == name]


class Sim:
    """A real Vehicle + Endpoint stepped in sim time; every packet sent is recorded."""

    def __init__(self, sysid: int = 1, **vehicle_kw) -> None:
        self.vehicle = Vehicle(sysid, **vehicle_kw)
        self.endpoint = Endpoint(self.vehicle, sysid, outputs=[GCS_ADDR])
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


def take_off(sysid: int = 1, home=None, alt_m: float = 10.0, settle_s: float = 0.0, **params):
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
