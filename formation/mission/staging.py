"""Group take-off and landing without conflicts: who climbs or descends when. Pure.

Frames: the common formation frame, NED metres; ``radius_m`` is the safety radius (3-D, m).

- **Take-off in layers.** Vehicles whose homes are closer than the radius (horizontally) cannot
  hover side by side at one altitude without being inside it, and cannot be kept apart during a
  vertical climb either: their horizontal distance is their homes'. So close homes get different
  layers (a greedy colouring of the "homes closer than the radius" graph, in the plan's order; a
  vehicle with no close home is layer 0), layer ``k`` takes off to its altitude + ``k`` × radius, and
  the highest layer climbs first: layer ``k`` starts once every vehicle of the layers above it is a
  radius up. Two vehicles of one layer are a radius apart horizontally; of two layers, the higher
  one is at least a radius above the lower from the moment the lower leaves the ground (the
  climbs have the same rate limit) to the end. Before that both stand on their homes: the bound
  there is the homes' distance, which no staging can change.
- **Landing by columns.** LAND descends vertically where the vehicle is, so two landing vehicles
  come no closer than their horizontal distance unless one descends onto the other: a vehicle
  lands once no other vehicle in the air is within the radius horizontally and lower (by more than
  ``SAME_LEVEL_M``; side by side at one level they descend together at the same rates and keep
  their distance). A vehicle landing by itself (a failsafe) is such a lower vehicle: the others wait
  above it. Lowest first, then the next.
- **A fleet RTL in turns.** RTL climbs to the return altitude, flies a straight leg home at it and
  descends over home: a vehicle starts its return once its leg (its position to its home, in plan)
  keeps the radius from every other vehicle still in the air (the hovering ones and the legs of those
  returning) and its home column is clear; when nobody is returning and nobody can start, the first
  waiting vehicle lands where it is instead (its column rule), so the others' legs clear.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

SAME_LEVEL_M = 0.5  # vehicles within this of one altitude descend side by side (LAND's rates are the same)
LAYER_UP_MARGIN_M = 0.2  # a layer starts once those above it are a radius + this up

Point = tuple[float, float, float]  # NED, m
NE = tuple[float, float]


def takeoff_layers(homes: Mapping[int, NE], radius_m: float) -> dict[int, int]:
    """Layer of each vehicle (``homes``: north, east, m, in the plan's order): the smallest layer no
    vehicle earlier in the order with a home closer than ``radius_m`` has."""
    layers: dict[int, int] = {}
    for s, h in homes.items():
        taken = {layers[o] for o in layers if math.dist(h, homes[o]) < radius_m}
        layers[s] = next(k for k in range(len(homes) + 1) if k not in taken)
    return layers


def layer_released(layer: int, layers: Mapping[int, int], up_m: Mapping[int, float | None],
                   radius_m: float) -> bool:
    """May layer ``layer`` take off: every vehicle of a higher layer is ``radius_m`` up (``up_m``:
    height above its home, None: unknown)."""
    return all((h := up_m.get(s)) is not None and h >= radius_m + LAYER_UP_MARGIN_M
               for s, k in layers.items() if k > layer)


def clear_to_land(sysid: int, where: Mapping[int, Point], radius_m: float) -> bool:
    """``sysid`` may descend: no other vehicle of ``where`` (those in the air) within ``radius_m``
    horizontally and lower by more than ``SAME_LEVEL_M``."""
    n, e, d = where[sysid]
    return not any(o != sysid and od > d + SAME_LEVEL_M and math.hypot(on - n, oe - e) < radius_m
                   for o, (on, oe, od) in where.items())


def clear_to_return(sysid: int, where: Mapping[int, Point], home: NE, returning: Mapping[int, tuple[NE, NE]],
                    radius_m: float) -> bool:
    """``sysid`` may start its RTL: its leg (position → ``home``, in plan) is ``radius_m`` from
    every other vehicle in the air (``where``) that is not returning, and from every leg of those
    ``returning`` (sysid → (from, home)); its home column is clear of the others."""
    n, e, _ = where[sysid]
    leg = ((n, e), home)
    for o, (on, oe, _) in where.items():
        if o == sysid or o in returning:
            continue
        if _point_segment_m((on, oe), leg) < radius_m:
            return False
    return all(_segments_m(leg, other) >= radius_m for o, other in returning.items() if o != sysid)


def _point_segment_m(p: NE, seg: tuple[NE, NE]) -> float:
    (an, ae), (bn, be) = seg
    dn, de = bn - an, be - ae
    L2 = dn * dn + de * de
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((p[0] - an) * dn + (p[1] - ae) * de) / L2))
    return math.hypot(p[0] - (an + t * dn), p[1] - (ae + t * de))


def _segments_m(s1: tuple[NE, NE], s2: tuple[NE, NE]) -> float:
    """Least distance between two segments in the plane (0 when they cross)."""
    if _cross(s1, s2):
        return 0.0
    return min(_point_segment_m(s1[0], s2), _point_segment_m(s1[1], s2), _point_segment_m(s2[0], s1),
               _point_segment_m(s2[1], s1))


def _cross(s1: tuple[NE, NE], s2: tuple[NE, NE]) -> bool:
    def orient(a: NE, b: NE, c: NE) -> float:
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    (a, b), (c, d) = s1, s2
    return (orient(a, b, c) * orient(a, b, d) < 0.0) and (orient(c, d, a) * orient(c, d, b) < 0.0)
