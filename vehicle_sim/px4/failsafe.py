"""PX4's failsafe facts for the two links it supervises here: the offboard setpoints and the GCS. Pure.

(PX4: ``src/modules/commander/failsafe/failsafe.cpp``, ``framework.cpp``; measured on PX4 SITL.)
A :class:`Failsafe` is active from its start until the user's mode is chosen again (or, for the
offboard loss, until the setpoints come back). What it ends in comes from the parameters:
- the offboard loss: COM_OBL_RC_ACT; Position / Altitude / Stabilized (0–2) need RC, and there is
  none, so NAV_RCL_ACT instead (Return by default); 3 Return, 4 Land, 5 Hold;
- the datalink loss: NAV_DLL_ACT (0 disabled, 1 Hold, 2 Return, 3 Land, else Disarm/Terminate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from vehicle_sim.px4.modes import Nav


class Cause(Enum):
    OFFBOARD = "offboard"
    DATALINK = "datalink"


@dataclass(frozen=True, slots=True)
class Failsafe:
    """An active failsafe: why, what it ends in (a nav state, or None: disarmed), and when (before
    that it holds: the datalink loss's COM_FAIL_ACT_T)."""

    cause: Cause
    action: Nav | None
    act_at_s: float = -math.inf


def link_loss_action(value: int) -> Nav | None:
    """NAV_DLL_ACT / NAV_RCL_ACT → the nav state it ends in (None: disarm; Disarm and Terminate)."""
    return {1: Nav.AUTO_LOITER, 2: Nav.AUTO_RTL, 3: Nav.AUTO_LAND}.get(value)


def offboard_loss_action(p: dict[str, float]) -> Nav | None:
    """What the loss of the offboard setpoints ends in (``p``: PX4's parameter values)."""
    act = int(p["COM_OBL_RC_ACT"])
    if act in (0, 1, 2):   # Position / Altitude / Stabilized need RC: there is none → NAV_RCL_ACT
        return link_loss_action(int(p["NAV_RCL_ACT"]))
    return {3: Nav.AUTO_RTL, 4: Nav.AUTO_LAND, 5: Nav.AUTO_LOITER}.get(act)
