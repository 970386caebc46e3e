"""Where the followers fly in the formation: new slots for the roster, from the operator
(``set_shape``) or from the plan's schedule of shape changes (``[[formation.changes]]``), and
who takes which slot (``[formation] assign_slots``).

Both kinds of change go the same way (``set_slots``): the slots are assigned, the roster takes
them and an ``OFFSETS`` notice says them. A scheduled change is due when the flight's own clock
(the trajectory's time: since the fly phase started, held time not counted) reaches its ``at_s``;
it is flown only in the fly phase (a held or re-forming formation takes it once it flies again).

Assignment (``assigned``): with ``assign_slots = "optimal"`` the followers are given the slots
that make the total squared distance from where they are (their poses predicted to when their
setpoints act, as the law sees them) to the slots least (``formation.assignment``), in the
leader's body frame about the pose the slots hang on (the leader's, or at form-up the
trajectory's start, where the leader will hold); the slots as given win ties; a
``SLOTS_ASSIGNED`` notice says the result. ``"fixed"``: the slots as given (follower k, slot k).
"""

from __future__ import annotations

from collections.abc import Mapping

from formation.assignment import assign
from formation.kinematics import ned_to_body
from formation.mission.context import Ctx
from formation.mission.control import horizon_s, predicted
from formation.mission.effects import AssignCause, NoticeKind
from formation.shapes import Offset, ShapeConfig, offsets_for

Anchor = tuple[float, float, float, float]  # (n, e, d m, yaw rad), formation frame: what the slots hang on


def leader_anchor(m: Ctx) -> Anchor | None:
    """The roster's leader as the law sees it (predicted by its link's latency); None: no pose."""
    lobs = m.obs[m.roster.leader]
    if lobs.pose is None:
        return None
    p = predicted(lobs.pose, horizon_s(m.plan, lobs.latency_s))
    return (p.n_m, p.e_m, p.d_m, p.yaw_rad)


def assigned(m: Ctx, offsets: Mapping[int, Offset], cause: AssignCause,
             anchor: Anchor | None = None) -> dict[int, Offset]:
    """The slots of ``offsets`` (follower → slot, as given), assigned by the plan's rule; with
    "optimal", announced. ``anchor``: default the leader. Any pose unknown: as given."""
    given = dict(offsets)
    if m.plan.assign_slots == "fixed" or not given:
        return given
    anchor = anchor if anchor is not None else leader_anchor(m)
    followers = list(given)
    poses = [m.obs[s].pose for s in followers]
    if anchor is None or any(p is None for p in poses):
        return given
    an, ae, ad, ayaw = anchor
    positions = []
    for s in followers:
        obs = m.obs[s]
        assert obs.pose is not None
        p = predicted(obs.pose, horizon_s(m.plan, obs.latency_s))
        fwd, right = ned_to_body(p.n_m - an, p.e_m - ae, ayaw)
        positions.append((fwd, right, ad - p.d_m))
    slots = [given[s] for s in followers]
    a = assign(positions, [(o.dx_m, o.dy_m, o.dalt_m) for o in slots])
    out = {s: slots[j] for s, j in zip(followers, a, strict=True)}
    m.notice(NoticeKind.SLOTS_ASSIGNED, cause=cause, slots={s: (o.dx_m, o.dy_m, o.dalt_m) for s, o in out.items()},
             moved=[followers[k] for k in a.moved], cost_m2=a.cost_m2, given_cost_m2=a.incumbent_cost_m2)
    return out


def reassign(m: Ctx, cause: AssignCause, anchor: Anchor | None = None) -> None:
    """The roster's own slots assigned anew to its followers (a new formation, a failover, a
    readmit); the slots a lost follower left are kept for it."""
    r = m.roster
    mine = {s: r.offsets[s] for s in r.followers}
    m.roster = r.with_offsets({**r.offsets, **assigned(m, mine, cause, anchor)}, r.shape)


def set_slots(m: Ctx, offsets: Mapping[int, Offset], cause: AssignCause, *,
              shape: ShapeConfig | None = None) -> None:
    """The roster's followers fly to ``offsets`` (follower → slot, leader body frame, m), assigned
    by the plan's rule; ``shape``: the shape they come from (a failover recomputes its slots from
    it; None: the plan's)."""
    out = assigned(m, offsets, cause)
    m.roster = m.roster.with_offsets(out, shape)
    m.notice(NoticeKind.OFFSETS, offsets={s: (o.dx_m, o.dy_m) for s, o in out.items()})


def current_shape(m: Ctx) -> ShapeConfig:
    """The shape the slots come from now (the plan's, or the last scheduled change's)."""
    return m.roster.shape or m.plan.shape


def fly_due_changes(m: Ctx, now_s: float) -> None:
    """Take the plan's shape changes that are due at ``now_s`` (fly phase), each one announced."""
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
                  AssignCause.SHAPE_CHANGE, shape=change.shape)
