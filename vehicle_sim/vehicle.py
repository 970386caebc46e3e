"""One simulated quadrotor: airframe + sensors + autopilot + flight modes, stepped in sim time.

This is "the drone" without its radio: no sockets, no MAVLink framing. The MAVLink endpoint
(:mod:`vehicle_sim.endpoint`) calls the command methods below and reads ``telemetry()``; the
offline formation simulator uses it directly.

Time: ``time_s`` is sim seconds since boot; ``step()`` advances it by exactly ``dt_s``
(1 / SIM_RATE_HZ). Nothing here reads the wall clock.

Command methods return a ``MAV_RESULT_*`` value (what the COMMAND_ACK must carry) and queue any
STATUSTEXT the real autopilot would send (``pop_status_texts``).
"""

from __future__ import annotations

from vehicle_sim.params import ParamStore
from vehicle_sim.setpoint import GuidedCommand, Stop
from vehicle_sim.telemetry import Home, Telemetry


class Vehicle:
    """Public interface (stable; the endpoint and the offline simulator build on it).

    - ``Vehicle(sysid, home=Home(), params=None, seed=0)``
    - ``sysid``, ``params`` (a ParamStore; changes apply at the next step), ``time_s``, ``dt_s``
    - ``step()``: one physics + control step; ``run(seconds)``: many.
    - ``arm(force=False)``, ``disarm(force=False)``, ``set_mode(mode)``, ``takeoff(alt_rel_m)``:
      return MAV_RESULT_* ints.
    - ``guided_setpoint(cmd: GuidedCommand | Stop)``: a decoded SET_POSITION_TARGET_LOCAL_NED;
      ignored outside GUIDED (as ArduCopter drops it).
    - ``gcs_heartbeat(sysid)``: a HEARTBEAT from a ground station (GCS failsafe input).
    - ``pop_status_texts() -> list[tuple[int, str]]``: (MAV_SEVERITY_*, text) queued since last call.
    - ``telemetry() -> Telemetry``; ``truth`` (RigidBodyState) for tests and the offline sim.
    """

    def __init__(self, sysid: int, home: Home | None = None, params: ParamStore | None = None,
                 seed: int = 0) -> None:
        raise NotImplementedError

    def step(self) -> None:
        raise NotImplementedError

    def run(self, seconds: float) -> None:
        raise NotImplementedError

    def arm(self, force: bool = False) -> int:
        raise NotImplementedError

    def disarm(self, force: bool = False) -> int:
        raise NotImplementedError

    def set_mode(self, mode: int) -> int:
        raise NotImplementedError

    def takeoff(self, alt_rel_m: float) -> int:
        raise NotImplementedError

    def guided_setpoint(self, cmd: GuidedCommand | Stop) -> None:
        raise NotImplementedError

    def gcs_heartbeat(self, sysid: int) -> None:
        raise NotImplementedError

    def pop_status_texts(self) -> list[tuple[int, str]]:
        raise NotImplementedError

    def telemetry(self) -> Telemetry:
        raise NotImplementedError
