"""The separation guard (formation.mission.supervision.too_close) against a check of every pair."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from formation.mission import FleetObs, MissionPlan, Pose, VehicleObs
from formation.mission.effects import Failure, FailureKind
from formation.mission.failures import TooClose
from formation.mission.roster import Roster
from formation.mission.supervision import SEPARATION_LOOKAHEAD_S
from formation.mission.supervision import too_close as too_close_of_roster
from formation.shapes import Offset


def plan(n: int, limit_m: float) -> MissionPlan:
    followers = tuple(range(2, n + 1))
    return MissionPlan(leader=1, followers=followers, offsets={s: Offset(0.0, 5.0 * s) for s in followers},
                       takeoff_alt_m=dict.fromkeys(range(1, n + 1), 5.0),
                       takeoff_delay_s=dict.fromkeys(range(1, n + 1), 0.0), duration_s=10.0,
                       min_separation_m=limit_m)


def too_close(p: MissionPlan, obs: FleetObs) -> Failure | None:
    """The guard over the plan's whole fleet (the roster as configured)."""
    return too_close_of_roster(p, Roster(p.leader, p.followers, p.offsets), obs)


def every_pair(p: MissionPlan, obs: FleetObs) -> Failure | None:
    """The guard as a check of every pair in the plan's order (what the grid must agree with)."""
    limit, h = p.min_separation_m, SEPARATION_LOOKAHEAD_S
    known = [(s, o.pose) for s in p.sysids if (o := obs[s]).pose is not None]
    for i, (a, pa) in enumerate(known):
        for b, pb in known[i + 1:]:
            now_m = math.dist(pa.pos_ned_m, pb.pos_ned_m)
            soon_m = math.dist([x + v * h for x, v in zip(pa.pos_ned_m, pa.vel_ned_m_s, strict=True)],
                               [x + v * h for x, v in zip(pb.pos_ned_m, pb.vel_ned_m_s, strict=True)])
            if now_m < limit or soon_m < limit:
                return Failure(FailureKind.TOO_CLOSE, a, TooClose(b, now_m, soon_m, limit))
    return None


coord = st.floats(-30.0, 30.0, allow_nan=False)
speed = st.floats(-8.0, 8.0, allow_nan=False)
pose = st.one_of(st.none(), st.builds(Pose, coord, coord, st.floats(-10.0, 0.0), speed, speed, speed,
                                      st.just(0.0), st.just(0.0)))


@settings(max_examples=300, deadline=None)
@given(st.lists(pose, min_size=2, max_size=30), st.floats(0.5, 6.0))
def test_the_grid_finds_the_pair_a_check_of_every_pair_finds(poses: list[Pose | None], limit_m: float) -> None:
    p = plan(len(poses), limit_m)
    obs = FleetObs({s: VehicleObs(s, pose=q) for s, q in zip(p.sysids, poses, strict=True)})
    got, want = too_close(p, obs), every_pair(p, obs)
    assert got == want


def test_a_hundred_in_a_line_are_apart_and_one_out_of_place_is_found() -> None:
    p = plan(100, 1.5)
    poses = {s: Pose(0.0, 5.0 * s, -5.0, 1.0, 0.0, 0.0, 0.0, 0.0) for s in p.sysids}
    assert too_close(p, FleetObs({s: VehicleObs(s, pose=q) for s, q in poses.items()})) is None
    poses[70] = Pose(0.5, 5.0 * 40 + 1.0, -5.0, 1.0, 0.0, 0.0, 0.0, 0.0)  # 1.1 m from vehicle 40
    poses[90] = Pose(0.0, float("nan"), -5.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # never close to anything
    f = too_close(p, FleetObs({s: VehicleObs(s, pose=q) for s, q in poses.items()}))
    assert f is not None and (f.sysid, f.data.other) == (40, 70)
