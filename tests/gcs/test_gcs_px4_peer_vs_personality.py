"""The scripted PX4 peer (px4_peer.KinematicPX4, used by the fast mission tests) answers as the PX4
personality (vehicle_sim --autopilot px4, itself checked against PX4 SITL) does: the same command
sequence gives the same COMMAND_ACK results, in the same order, and the same STATUSTEXTs."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.adapters import Px4AutoSubMode, Px4MainMode
from tests.gcs.px4_peer import KinematicPX4
from vehicle_sim.px4.endpoint import Px4Endpoint
from vehicle_sim.px4.vehicle import Px4Vehicle

M = mavlink2
GCS = ("127.0.0.1", 14550)
NAN = math.nan


def _decode(data: bytes) -> list:
    p = M.MAVLink(None)
    return [m for m in (p.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]


class Personality:
    def __init__(self) -> None:
        self.v = Px4Vehicle(1)
        self.e = Px4Endpoint(self.v, 1, outputs=[GCS])

    def become_ready(self, ready: bool) -> None:
        self.v.run(5.5 if ready else 2.0)
        self.e.tick(self.v.time_s)

    def send(self, data: bytes) -> list:
        out = self.e.receive(data, GCS, self.v.time_s) + self.e.tick(self.v.time_s)
        return [m for buf, addr in out if addr == GCS for m in _decode(buf)]


class Scripted:
    def __init__(self) -> None:
        self.p = KinematicPX4(1)
        self.p.prearm_ok = False
        self.now = 0.0

    def become_ready(self, ready: bool) -> None:
        self.p.prearm_ok = ready

    def send(self, data: bytes) -> list:
        return _decode(self.p.receive(data, self.now))


def _script(vehicle) -> list[tuple[str, list[int], list[str]]]:
    """(step, ACK results, texts) for one fixed sequence of ground-station messages."""
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)

    def pack(msg) -> bytes:
        buf = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        return buf

    def step(name: str, msg) -> tuple[str, list[int], list[str]]:
        got = vehicle.send(pack(msg))
        acks = [m.result for m in got if m.get_type() == "COMMAND_ACK"]
        texts = [m.text for m in got if m.get_type() == "STATUSTEXT" and not m.text.startswith("Preflight")]
        return name, acks, texts

    def cmd(command: int, *params: float):
        p = list(params) + [NAN] * (7 - len(params))
        return mav.command_long_encode(1, 1, command, 0, *p)

    setpoint = mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 1479,
                                                        0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    vehicle.become_ready(False)
    vehicle.send(pack(mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)))
    out = [step("arm before ready", cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0))]
    vehicle.become_ready(True)
    vehicle.send(pack(mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)))
    out.append(step("arm", cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)))
    out.append(step("offboard without setpoints", cmd(M.MAV_CMD_DO_SET_MODE, 1, Px4MainMode.OFFBOARD, 0)))
    vehicle.send(pack(setpoint))
    out.append(step("offboard after a setpoint", cmd(M.MAV_CMD_DO_SET_MODE, 1, Px4MainMode.OFFBOARD, 0)))
    out.append(step("land", cmd(M.MAV_CMD_DO_SET_MODE, 1, Px4MainMode.AUTO, Px4AutoSubMode.LAND)))
    return out


def test_the_scripted_px4_peer_answers_as_the_personality():
    real = _script(Personality())
    scripted = _script(Scripted())
    assert real == [
        ("arm before ready", [M.MAV_RESULT_TEMPORARILY_REJECTED],
         ["Arming denied: Resolve system health failures firs", "t\t"]),
        ("arm", [M.MAV_RESULT_ACCEPTED], ["Armed by external command\t"]),
        ("offboard without setpoints", [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED],
         ["Switching to Offboard is currently not available\t"]),
        ("offboard after a setpoint", [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_ACCEPTED], []),
        ("land", [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_ACCEPTED], []),
    ], real
    # The scripted peer: the same results; the refusals' texts too (one STATUSTEXT, cut at 50
    # characters, where PX4 sends the rest as a second chunk); it says nothing on success.
    assert [(n, a) for n, a, _ in scripted] == [(n, a) for n, a, _ in real], scripted
    for (name, _, said), (_, _, real_said) in zip(scripted, real, strict=True):
        if said:
            assert said == ["".join(real_said)[:50]], (name, said, real_said)
