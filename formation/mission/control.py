"""One control tick of the formation: the leader tracks the trajectory, the followers run the
paper's sliding-mode law fed with the leader's MEASURED position, velocity (rotated to its
body frame), yaw and yaw rate. Pure: observations in, setpoints out.

With ``plan.reference_setpoints`` each setpoint also carries its reference point (the leader's
trajectory point; for a follower, its position now plus the law's error, slot minus follower as
both are predicted: not the predicted slot itself, which would lead the vehicle by its velocity ×
the latency horizon and, through the autopilot's position gain, push it beyond the law's command),
kept within ``feedforward.LEASH_M`` of the vehicle, and the law's acceleration
(``formation.feedforward``)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from formation.feedforward import follower_acceleration, leader_acceleration, leashed, slot_position
from formation.leader import leader_command
from formation.mission.effects import Setpoint, SetpointFrame
from formation.mission.observation import FleetObs, Pose
from formation.mission.plan import MissionPlan
from formation.mission.record import ControlOutput, Pose4
from formation.mission.roster import Roster
from formation.sliding_mode import FollowerInput, LawState, LeaderInput, SlidingModeParams, follower_command
from formation.trajectory import Trajectory

FRESH_LAW_STATE = LawState()  # immutable: one for every follower without a state yet
_tuple_new = tuple.__new__


def predicted(p: Pose, horizon_s: float) -> Pose:
    """``p`` carried forward ``horizon_s`` by its own velocity and yaw rate (constant-rate model)."""
    if horizon_s <= 0.0:
        return p
    return Pose(p.n_m + p.vn_m_s * horizon_s, p.e_m + p.ve_m_s * horizon_s, p.d_m + p.vd_m_s * horizon_s,
                p.vn_m_s, p.ve_m_s, p.vd_m_s, p.yaw_rad + p.yaw_rate_rad_s * horizon_s, p.yaw_rate_rad_s)


def horizon_s(plan: MissionPlan, latency_s: float | None) -> float:
    """How far ahead to predict a vehicle's pose: its link's round trip (telemetry late + setpoint
    late), capped; 0 without compensation or measurement."""
    if not plan.latency_compensation or latency_s is None:
        return 0.0
    return max(0.0, min(latency_s, plan.latency_max_s))


def law_for(plan: MissionPlan, latency_s: float | None) -> SlidingModeParams:
    """The follower's law: the plan's, or on a slow link (measured round trip at least
    ``slow_link_rtt_s``) the robust variant with the wider boundary layer (see FormationConfig)."""
    slow = plan.slow_law
    if slow is not None and plan.slow_link_rtt_s > 0.0 and latency_s is not None and latency_s >= plan.slow_link_rtt_s:
        return slow
    return plan.law


def control(
    plan: MissionPlan,
    roster: Roster,
    obs: FleetObs,
    trajectory: Trajectory,
    t_traj_s: float,
    law_states: Mapping[int, LawState],
    law_time_s: float,
    leader_override: tuple[float, float, float, float] | None = None,
) -> ControlOutput | None:
    """Setpoints for every vehicle of ``roster`` the mission commands at trajectory time ``t_traj_s``
    (the plan's law and latency settings); None if a pose is missing. An external leader
    (``roster.external_leader``) gets none: the followers follow its estimated pose, velocity and
    acceleration (``VehicleObs.accel_ned_m_s2``), and the trajectory is not read. ``leader_override``:
    the virtual stick's NED velocity (m/s) and yaw rate (rad/s) for the leader instead of the
    trajectory's (``stick``)."""
    lobs = obs[roster.leader]
    lp = lobs.pose
    if lp is None:
        return None
    lead_h = horizon_s(plan, lobs.latency_s)
    lpos = lp.pos_ned_m  # recorded as measured
    lvel = (lp.vn_m_s, lp.ve_m_s, lp.vd_m_s)
    reference = plan.reference_setpoints
    setpoints: list[Setpoint] = []
    if roster.external_leader:
        ref_pos = lpos
        lacc = (lobs.accel_ned_m_s2 or (0.0, 0.0, 0.0)) if reference else None
        lyaw_acc = 0.0
    elif leader_override is not None:
        ref_pos = lpos
        lacc, lyaw_acc = ((0.0, 0.0, 0.0) if reference else None), 0.0
        setpoints.append(Setpoint(roster.leader, SetpointFrame.NED, *leader_override, 0.0))
    else:
        ref = trajectory.sample(t_traj_s)
        ref_pos = ref.pos_ned_m
        lnow = predicted(lp, lead_h)
        lc = leader_command(ref, lnow.pos_ned_m, lnow.yaw_rad, plan.leader_params)
        lacc, lyaw_acc = (leader_acceleration(lc, trajectory, t_traj_s, lnow.pos_ned_m, lvel, lnow.yaw_rad,
                                              lp.yaw_rate_rad_s, plan.leader_params) if reference else (None, 0.0))
        setpoints.append(Setpoint(roster.leader, SetpointFrame.NED, *lc.vel_ned_m_s, lc.yaw_rate_rad_s, 0.0, lacc,
                                  leashed(ref.pos_ned_m, lpos) if reference else None))
    new_states = dict(law_states)
    errors: dict[int, tuple[float, float, float]] = {}
    cmd_body: dict[int, tuple[float, float]] = {}
    positions: dict[int, Pose4] = {roster.leader: (*lpos, lp.yaw_rad)}
    # The leader's pose as numbers, carried forward per follower below exactly as ``predicted``
    # does (same expressions, so the same floats), without a Pose per follower: at 100 vehicles
    # this loop runs 2000 times a second.
    ln, le, ld, lvn, lve, lvd, lyaw, lrate = lp.n_m, lp.e_m, lp.d_m, lp.vn_m_s, lp.ve_m_s, lp.vd_m_s, lp.yaw_rad, \
        lp.yaw_rate_rad_s
    lead_measured = lobs.latency_s is not None
    # An external leader's turn is fed forward to the slots only if the plan says so (FormationConfig).
    turn = 0.0 if roster.external_leader and not plan.external_turn_feedforward else None
    offsets = roster.offsets
    for sysid in roster.followers:
        fobs = obs[sysid]
        fp = fobs.pose
        if fp is None:
            return None
        # Both poses as they will be when this follower's setpoint acts: the leader seen late by
        # its own link and acted on late by the follower's; the follower by its own round trip.
        h = horizon_s(plan, fobs.latency_s)
        lh = (lead_h + h) / 2.0 if lead_measured else h
        if lh > 0.0:
            la_pos = (ln + lvn * lh, le + lve * lh, ld + lvd * lh)
            la_yaw = lyaw + lrate * lh
        else:
            la_pos, la_yaw = (ln, le, ld), lyaw
        if h > 0.0:
            fa_pos = (fp.n_m + fp.vn_m_s * h, fp.e_m + fp.ve_m_s * h, fp.d_m + fp.vd_m_s * h)
            fa_yaw = fp.yaw_rad + fp.yaw_rate_rad_s * h
        else:
            fa_pos, fa_yaw = (fp.n_m, fp.e_m, fp.d_m), fp.yaw_rad
        leader_in = LeaderInput.from_ned(la_pos, (lvn, lve, lvd), la_yaw, lrate, turn)
        law = law_for(plan, fobs.latency_s)
        cmd, state = follower_command(
            law_states.get(sysid, FRESH_LAW_STATE), leader_in, FollowerInput(fa_pos, fa_yaw),
            offsets[sysid], law, law_time_s,
        )
        new_states[sysid] = state
        facc = slot = None
        if lacc is not None:  # the reference point: the slot where the law takes the follower, and its acceleration
            facc = follower_acceleration(cmd, state, la_pos, lvel, lacc, la_yaw, lrate, lyaw_acc, fa_pos,
                                         (fp.vn_m_s, fp.ve_m_s, fp.vd_m_s), fa_yaw, fp.yaw_rate_rad_s,
                                         offsets[sysid], law, law_time_s)
            # The law's error (slot − follower, both as predicted) from where the follower is now:
            # the autopilot's P loop compares the point with its position from the moment it arrives.
            sn, se, sd = slot_position(la_pos, la_yaw, offsets[sysid])
            now_pos = (fp.n_m, fp.e_m, fp.d_m)
            slot = leashed((sn - fa_pos[0] + now_pos[0], se - fa_pos[1] + now_pos[1], sd - fa_pos[2] + now_pos[2]),
                           now_pos)
        # tuple.__new__: the NamedTuple without its Python-level __new__, every field in order.
        setpoints.append(_tuple_new(Setpoint, (sysid, SetpointFrame.BODY, cmd.vx_body_m_s, cmd.vy_body_m_s,
                                               cmd.vz_ned_m_s, cmd.yaw_rate_rad_s, fa_yaw, facc, slot)))
        errors[sysid] = (cmd.ex_m, cmd.ey_m, cmd.epsi_rad)
        cmd_body[sysid] = (cmd.vx_body_m_s, cmd.vy_body_m_s)
        positions[sysid] = (fp.n_m, fp.e_m, fp.d_m, fp.yaw_rad)
    return ControlOutput(setpoints, new_states, errors, cmd_body, positions, ref_pos)


def in_vehicle_frames(setpoints: list[Setpoint],
                      corrections: Mapping[int, tuple[float, float, float]]) -> list[Setpoint]:
    """``setpoints`` with each reference point moved back by its vehicle's datum correction
    (``datum.corrected`` removed it from what the law saw): the point as the vehicle's own GPS frame
    has it, the frame it flies a position in. Velocities and accelerations are the same in both."""
    if not corrections:
        return setpoints
    out = []
    for sp in setpoints:
        c = corrections.get(sp.sysid)
        p = sp.pos_ned_m
        out.append(sp if c is None or p is None else sp._replace(pos_ned_m=(p[0] + c[0], p[1] + c[1], p[2] + c[2])))
    return out


def stop_setpoints(sysids: Iterable[int]) -> list[Setpoint]:
    """Zero velocity and yaw rate: PX4's proof of life before OFFBOARD, a stop on ArduPilot."""
    return [Setpoint(s, SetpointFrame.NED, 0.0, 0.0, 0.0, 0.0) for s in sysids]
