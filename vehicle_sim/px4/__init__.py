"""The PX4 personality (``vehicle_sim --autopilot px4``): the same airframe, dynamics and cascade,
speaking MAVLink as PX4 SITL (SIH quadrotor) does.

- :mod:`.modes`: nav states, custom modes (main/sub), their requirements and base_mode flags;
- :mod:`.params`: PX4's parameter names for what is modelled, linked onto the cascade;
- :mod:`.startup`: PX4's start-up stages as measured;
- :mod:`.vehicle`: :class:`~.vehicle.Px4Vehicle`, commander/navigator rules over a
  :class:`vehicle_sim.vehicle.Vehicle`; :mod:`.failsafe`: what a link loss ends in;
  :mod:`.navigator`: the RTL return altitude and the takeoff target;
- :mod:`.messages`: PX4's message builders; :mod:`.commands`: the commander's command handlers;
  :mod:`.endpoint`: :class:`~.endpoint.Px4Endpoint`.

Modelled and not modelled: see :mod:`.vehicle` and :mod:`.endpoint` (and ``vehicle_sim --help``).
"""
