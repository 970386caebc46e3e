"""ArduCopter's flight modes, one small pure unit each.

Every mode is a function of (its own state, :class:`Inputs`) that returns its new state and the
:class:`~vehicle_sim.autopilot.Request` it makes of the autopilot at this control step; modes
without state take only the inputs. :class:`~vehicle_sim.vehicle.Vehicle` owns the states, picks
the mode from its dispatch table and applies the transitions; nothing here reads a clock or
changes anything in place.

- :mod:`.loiter`: LOITER (stop and hold) and BRAKE (the same, harder).
- :mod:`.land`: LAND, with its typed :class:`~.land.LandStage` (descent, final).
- :mod:`.rtl`: RTL, with its typed :class:`~.rtl.RtlPhase` (climb, return, loiter, land).
- :mod:`.guided`: GUIDED targets (position, velocity, acceleration), the user takeoff, GUID_TIMEOUT.
- :mod:`.follow`: FOLLOW (AP_Follow): the leader estimate and the velocity request.

STABILIZE has no unit: with no pilot connected its throttle is zero (motors idle).
"""

from vehicle_sim.flight_modes.common import Inputs, hold
from vehicle_sim.flight_modes.follow import FollowState, Leader
from vehicle_sim.flight_modes.guided import GuidedState
from vehicle_sim.flight_modes.land import LandStage
from vehicle_sim.flight_modes.rtl import RtlPhase, RtlState

__all__ = ["FollowState", "GuidedState", "Inputs", "LandStage", "Leader", "RtlPhase", "RtlState", "hold"]
