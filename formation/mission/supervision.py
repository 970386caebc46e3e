"""Supervision: is every vehicle still there, reporting, and in the mode the mission needs?

Pure functions of the plan (its limits), the roster (who flies the formation now) and the fleet's
observations; each returns the typed failure to act
on (the first found) or None. Which checks run in which phase is the machine's business.

- link: a vehicle whose HEARTBEAT stopped (the link's timeout) is lost; the leader first, since
  without its telemetry nobody can follow. A lost vehicle cannot be commanded, so the hold
  leaves it out;
- position: in the formation, no position received for ``position_stale_s`` holds the fleet;
  a vehicle silent altogether (no HEARTBEAT either for two 1 Hz periods) is reported lost at
  once instead of waiting for the link's timeout. The law would otherwise steer the followers
  toward where the leader was;
- mode: a vehicle that left the velocity-control mode during the formation (RC takeover, a
  failsafe, PX4's offboard loss) holds the fleet; that vehicle is not commanded (the ground
  station must not fight a pilot's or an autopilot's decision);
- fell out: a vehicle that disarmed (a force-disarm leaves the mode as it was), lands, is on the
  ground or falls during the formation holds the fleet too, whatever its mode says.
"""

from __future__ import annotations

import math
from collections.abc import Collection

from formation.mission import failures as fd
from formation.mission.effects import Failure, FailureKind, FellOut
from formation.mission.observation import FleetObs, LandedState
from formation.mission.plan import MissionPlan
from formation.mission.roster import Roster
from formation.safety.grid import neighbours

HEARTBEAT_SILENT_S = 2.0  # two missed 1 Hz HEARTBEATs: the vehicle is silent, not just its position stream


def link_lost(roster: Roster, obs: FleetObs) -> Failure | None:
    lost = [s for s in roster.sysids if not obs[s].connected]
    if not lost:
        return None
    return _lost(roster, lost, obs.heartbeat_timeout_s, position_too=False)


def _lost(roster: Roster, lost: list[int], silent_s: float, *, position_too: bool) -> Failure:
    """``silent_s``: nothing heard for that long (``position_too``: no position either)."""
    s = roster.leader if roster.leader in lost else lost[0]
    return Failure(FailureKind.LINK_LOST, s, fd.LinkLost(s == roster.leader, silent_s, position_too),
                   uncommanded=tuple(lost))


def position_stale(plan: MissionPlan, roster: Roster, obs: FleetObs, now_s: float) -> Failure | None:
    limit = plan.position_stale_s
    # Receipt time, not the vehicle's clock: a vehicle whose clock runs late is not silent.
    stale = [s for s in roster.sysids if now_s - obs[s].position_rx_s > limit]
    if not stale:
        return None
    s = stale[0]
    v = obs[s]
    age = now_s - v.position_rx_s
    hb_age = now_s - v.last_heartbeat_s
    if hb_age > max(limit, HEARTBEAT_SILENT_S):
        return _lost(roster, [s], age, position_too=True)
    # HEARTBEATs come at 1 Hz: too soon to tell a dead link from a dead stream, so report what
    # is known and hold now rather than wait for the link timeout.
    return Failure(FailureKind.POSITION_STALE, s, fd.PositionStale(roster.role(s), age, hb_age, s == roster.leader))


FALLING_M_S = 3.0  # descending faster than this in the formation is not flying it (the law never asks for it)


def fell_out(roster: Roster, obs: FleetObs, settling: Collection[int]) -> Failure | None:
    """The first vehicle that stopped flying the formation: disarmed (a force-disarm keeps the
    mode), landing or on the ground, or falling. Every time, whatever its mode says."""
    for s in roster.sysids:
        if s in settling:
            continue
        v = obs[s]
        what = None
        if not v.armed:
            what = FellOut.DISARMED
        elif v.landed_state in (LandedState.ON_GROUND, LandedState.LANDING):
            what = FellOut.ON_GROUND if v.landed_state is LandedState.ON_GROUND else FellOut.LANDING
        elif v.pose is not None and v.pose.vd_m_s > FALLING_M_S:
            what = FellOut.FALLING
        if what is not None:
            return fell_out_failure(roster, s, what, obs, in_takeoff=False)
    return None


def fell_out_failure(roster: Roster, sysid: int, what: FellOut, obs: FleetObs, *, in_takeoff: bool) -> Failure:
    """``sysid`` stopped flying (``in_takeoff``: during the take-off, not the formation)."""
    v = obs[sysid]
    down = v.pose.vd_m_s if v.pose is not None else None
    return Failure(FailureKind.FELL_OUT, sysid, fd.FellOutOf(roster.role(sysid), what, down, in_takeoff,
                                                             v.recent_status_text, sysid == roster.leader),
                   uncommanded=(sysid,))


SEPARATION_LOOKAHEAD_S = 0.5  # closing vehicles are stopped this long before they would be too close


def too_close(plan: MissionPlan, roster: Roster, obs: FleetObs) -> Failure | None:
    """Two vehicles of the formation closer than ``min_separation_m`` (3-D), or closing so fast
    they will be within ``SEPARATION_LOOKAHEAD_S``: the fleet holds before they touch.

    The first such pair in the plan's order is reported (as a check of every pair would find it);
    only pairs that a grid of ``min_separation_m`` cells puts side by side, now or ahead, are
    measured, so a fleet of a hundred costs ~N, not N²/2, distance checks."""
    limit = plan.min_separation_m
    if limit <= 0.0:
        return None
    h = SEPARATION_LOOKAHEAD_S
    known = [(s, p) for s in roster.sysids if (p := obs[s].pose) is not None]
    now_pts = [p.pos_ned_m for _, p in known]
    ahead_pts = [(p.n_m + p.vn_m_s * h, p.e_m + p.ve_m_s * h, p.d_m + p.vd_m_s * h) for _, p in known]
    for i, j in sorted(neighbours(now_pts, limit) | neighbours(ahead_pts, limit)):
        now_m = math.dist(now_pts[i], now_pts[j])
        soon_m = math.dist(ahead_pts[i], ahead_pts[j])
        if now_m < limit or soon_m < limit:
            return Failure(FailureKind.TOO_CLOSE, known[i][0], fd.TooClose(known[j][0], now_m, soon_m, limit))
    return None


def left_mode(roster: Roster, obs: FleetObs, settling: Collection[int]) -> Failure | None:
    """The first vehicle not in velocity control, but those in ``settling`` (their mode command
    is still in flight or was just accepted: the next HEARTBEAT shows it) and an external leader
    (its mode is its flyer's)."""
    for s in roster.commanded:
        if s in settling:
            continue
        v = obs[s]
        if not v.in_velocity_control:
            return Failure(FailureKind.LEFT_MODE, s, fd.LeftMode(roster.role(s), v.velocity_mode_name, v.mode_name,
                                                                 v.recent_status_text, s == roster.leader),
                           uncommanded=(s,))
    return None
