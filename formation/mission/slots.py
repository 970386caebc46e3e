"""Where the followers fly in the formation: new slots for the roster, from the operator
(``set_shape``) or from the plan's schedule of shape changes (``[[formation.changes]]``).

Both go the same way (``set_slots``): the roster takes the slots and an ``OFFSETS`` notice says
them. A scheduled change is due when the flight's own clock (the trajectory's time: since the
fly phase started, held time not counted) reaches its ``at_s``; it is flown only in the fly
phase (a held or re-forming formation takes it once it flies again).
"""

from __future__ import annotations

from collections.abc import Mapping

from formation.mission.context import Ctx
from formation.mission.effects import NoticeKind
from formation.shapes import Offset, ShapeConfig, offsets_for


def set_slots(m: Ctx, offsets: Mapping[int, Offset], *, shape: ShapeConfig | None = None) -> None:
    """The roster's followers fly to ``offsets`` (follower → slot, leader body frame, m); ``shape``:
    the shape they come from (a failover recomputes its slots from it; None: the plan's)."""
    m.roster = m.roster.with_offsets(offsets, shape)
    m.notice(NoticeKind.OFFSETS, offsets={s: (o.dx_m, o.dy_m) for s, o in offsets.items()})


def current_shape(m: Ctx) -> ShapeConfig:
    """The shape the slots come from now (the plan's, or the last scheduled change's)."""
    return m.roster.shape or m.plan.shape


def fly_due_changes(m: Ctx, now_s: float) -> None:
    """Take the plan's shape changes that are due at ``now_s`` (fly phase): the last one due wins,
    each one due is announced."""
    changes, f = m.plan.changes, m.flight
    t = f.traj_time_s(now_s)
    while f.changes_done < len(changes) and changes[f.changes_done].at_s <= t:
        change = changes[f.changes_done]
        f.changes_done += 1
        m.notice(NoticeKind.SHAPE_CHANGED, index=f.changes_done, of=len(changes), at_s=change.at_s,
                 shape=change.shape.kind)
        followers = m.roster.followers
        # Validated at load for every follower of the plan; the roster's are as many or fewer.
        set_slots(m, dict(zip(followers, offsets_for(change.shape, len(followers)), strict=True)),
                  shape=change.shape)
