"""Collision avoidance between the law and the wire: a fleet-wide control-barrier-function
safety filter (``filter``), its barrier (``barrier``), its QP with the solver kept between ticks
(``qp``) and the neighbour grid (``grid``). Pure (arrays in, arrays out); the mission applies it
to every velocity setpoint it emits (``formation.mission.avoidance``)."""

from formation.safety.barrier import SafetyParams
from formation.safety.filter import (
    Filtered,
    FleetState,
    barrier_slack_m_s,
    filter_velocities,
    interaction_range_m,
    warm_up,
)
from formation.safety.qp import SolverCache

__all__ = ["Filtered", "FleetState", "SafetyParams", "SolverCache", "barrier_slack_m_s", "filter_velocities",
           "interaction_range_m", "warm_up"]
