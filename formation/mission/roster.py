"""Who flies the formation now: the live roster, apart from the configured plan.

The plan (``plan.MissionPlan``) is the configuration and never changes during a run. The roster
starts as the plan's and changes when the formation does: a failover (a successor leads, the slots
are recomputed for the rest), a dropped follower (its slot stays empty), a readmitted vehicle, a
new shape. ``lost`` are the configured vehicles the formation went on without: still part of the
fleet (the operator may command them), no longer of the formation. Pure values: each change
returns a new roster.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

from formation.scenario import slot_problem
from formation.shapes import Offset, ShapeConfig, offsets_for


@dataclass(frozen=True)
class Roster:
    leader: int
    followers: tuple[int, ...]
    offsets: Mapping[int, Offset]  # follower → slot in the leader's body frame (m)
    successors: tuple[int, ...] = ()  # who leads next if the leader is lost, in order
    lost: tuple[int, ...] = ()  # configured vehicles out of the formation (failover, dropped)
    # The shape the slots were last made from by the plan's schedule (None: the plan's own): a
    # failover or a readmit recomputes the slots from it.
    shape: ShapeConfig | None = None
    # The leader flies itself (``[trajectory] kind = "external"``): the mission never arms, takes off,
    # moves, holds or lands it; a failover's successor is the mission's own again.
    external_leader: bool = False

    @property
    def sysids(self) -> tuple[int, ...]:
        """The vehicles flying the formation: the leader first."""
        return (self.leader, *self.followers)

    @property
    def commanded(self) -> tuple[int, ...]:
        """The vehicles of the formation the mission commands: all of them, but an external leader."""
        return self.followers if self.external_leader else self.sysids

    def role(self, sysid: int) -> str:
        return "leader" if sysid == self.leader else "follower"

    def without_follower(self, sysid: int) -> Roster:
        """``sysid`` leaves its slot empty; the others keep theirs."""
        return replace(self, followers=tuple(f for f in self.followers if f != sysid),
                       successors=tuple(c for c in self.successors if c != sysid), lost=(*self.lost, sysid))

    def led_by(self, new: int, shape: ShapeConfig) -> Roster:
        """A failover: ``new`` (a follower) leads, the old leader is lost, and the shape's slots are
        recomputed for the remaining followers in their order. The mission commands the new leader."""
        followers = tuple(f for f in self.followers if f != new)
        return Roster(new, followers, dict(zip(followers, offsets_for(shape, len(followers)), strict=True)),
                      tuple(c for c in self.successors if c != new), (*self.lost, self.leader), self.shape)

    def with_offsets(self, offsets: Mapping[int, Offset], shape: ShapeConfig | None = None) -> Roster:
        """New slots; ``shape``: the shape they were made from (None: the plan's)."""
        return replace(self, offsets=dict(offsets), shape=shape)

    def readmitted(self, sysid: int, shape: ShapeConfig, min_separation_m: float,
                   max_offset_m: float) -> Roster | str:
        """``sysid`` (lost) back in as the last follower: its old slot if it still has one that fits,
        else the shape's slots for the larger set; or the slot problem (English from
        ``scenario.slot_problem``) when no slots fit."""
        followers = (*self.followers, sysid)
        offsets = {f: self.offsets[f] for f in self.followers if f in self.offsets}
        if sysid in self.offsets:
            offsets[sysid] = self.offsets[sysid]
        if set(offsets) != set(followers) or slot_problem(list(offsets.values()), min_separation_m,
                                                          max_offset_m) is not None:
            # Its old slot is gone (the slots were recomputed after a failover) or now too close to
            # another: the shape's slots for the larger set, in the followers' order.
            offsets = dict(zip(followers, offsets_for(shape, len(followers)), strict=True))
        problem = slot_problem(list(offsets.values()), min_separation_m, max_offset_m)
        if problem is not None:
            return problem
        return replace(self, followers=followers, offsets=offsets, lost=tuple(x for x in self.lost if x != sysid))
