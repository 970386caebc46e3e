"""One control tick of the formation: the leader tracks the trajectory, the followers run the
paper's sliding-mode law fed with the leader's MEASURED position, velocity (rotated to its
body frame), yaw and yaw rate. Pure: observations in, setpoints out."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from formation.leader import leader_command
from formation.mission.effects import Setpoint, SetpointFrame
from formation.mission.observation import FleetObs
from formation.mission.plan import MissionPlan
from formation.mission.record import ControlOutput, Pose4
from formation.sliding_mode import FollowerInput, LawState, LeaderInput, follower_command
from formation.trajectory import Trajectory


def control(
    plan: MissionPlan,
    obs: FleetObs,
    trajectory: Trajectory,
    t_traj_s: float,
    law_states: Mapping[int, LawState],
    law_time_s: float,
) -> ControlOutput | None:
    """Setpoints for every vehicle at trajectory time ``t_traj_s``; None if a pose is missing."""
    lp = obs[plan.leader].pose
    if lp is None:
        return None
    ref = trajectory.sample(t_traj_s)
    lpos = lp.pos_ned_m
    lc = leader_command(ref, lpos, lp.yaw_rad, plan.leader_params)
    setpoints = [Setpoint(plan.leader, SetpointFrame.NED, *lc.vel_ned_m_s, lc.yaw_rate_rad_s)]
    leader_in = LeaderInput.from_ned(lpos, lp.vel_ned_m_s, lp.yaw_rad, lp.yaw_rate_rad_s)
    new_states = dict(law_states)
    errors: dict[int, tuple[float, float, float]] = {}
    cmd_body: dict[int, tuple[float, float]] = {}
    positions: dict[int, Pose4] = {plan.leader: (*lpos, lp.yaw_rad)}
    for sysid in plan.followers:
        fp = obs[sysid].pose
        if fp is None:
            return None
        fpos = fp.pos_ned_m
        cmd, new_states[sysid] = follower_command(
            law_states.get(sysid, LawState()), leader_in, FollowerInput(fpos, fp.yaw_rad), plan.offsets[sysid],
            plan.law, law_time_s,
        )
        setpoints.append(Setpoint(sysid, SetpointFrame.BODY, cmd.vx_body_m_s, cmd.vy_body_m_s, cmd.vz_ned_m_s,
                                  cmd.yaw_rate_rad_s, yaw_rad=fp.yaw_rad))
        errors[sysid] = (cmd.ex_m, cmd.ey_m, cmd.epsi_rad)
        cmd_body[sysid] = (cmd.vx_body_m_s, cmd.vy_body_m_s)
        positions[sysid] = (*fpos, fp.yaw_rad)
    return ControlOutput(setpoints, new_states, errors, cmd_body, positions, ref.pos_ned_m)


def stop_setpoints(sysids: Iterable[int]) -> list[Setpoint]:
    """Zero velocity and yaw rate: PX4's proof of life before OFFBOARD, a stop on ArduPilot."""
    return [Setpoint(s, SetpointFrame.NED, 0.0, 0.0, 0.0, 0.0) for s in sysids]
