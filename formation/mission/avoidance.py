"""Every velocity setpoint the mission emits passes the safety filter (``formation.safety``) here.

``safe(plan, obs, setpoints, log)`` is the one place between the law and the wire: the
setpoints of the vehicles the mission commands go in, together with every other airborne vehicle
it observes (a vehicle out of the formation, landing in a failsafe, flown by someone else: an
obstacle flying its own velocity), and the setpoints to send come out. Poses are predicted to
when the setpoints act, by each link's round trip, as the law's are (``control.predicted``).
A setpoint the filter leaves alone is passed on as the very same object (nobody near: the
paper's command, bit for bit); a changed one goes out in NED with the law's yaw rate.

Frames: the formation frame (NED about the leader's home); BODY setpoints are rotated by their
``yaw_rad`` (the follower's predicted yaw) to NED for the filter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from formation.mission.control import horizon_s, predicted
from formation.mission.effects import Setpoint, SetpointFrame
from formation.mission.observation import FleetObs
from formation.mission.plan import DEFAULT_ACCEL_M_S2, MissionPlan
from formation.safety import FleetState, SafetyParams, SolverCache, filter_velocities

__all__ = ["SafetyLog", "safe"]

# A vehicle whose measured velocity stays this far from what it would fly if it followed its
# setpoints, for this long, does not do what it is told (a slower airframe, wind, a stalled
# process): the filter stops counting on it and treats it as an obstacle flying its measured
# velocity, which the others go around. "What it would fly": the setpoints it was sent, followed
# at its acceleration limit (the velocity loop's reference model), not the last setpoint itself:
# a filter that turns a vehicle round sends setpoints its velocity needs seconds to reach, and
# compared with those every vehicle in a crowd looked unresponsive (then flew its law's raw
# command into the others: the crossing over UDP).
UNRESPONSIVE_M_S = 1.0
UNRESPONSIVE_S = 2.0


@dataclass
class SafetyLog:
    """What the filter did over the run: per vehicle, the control ticks whose setpoint it changed
    (``interventions``) and those on which it had to brake the vehicle (``braked``, counted in the
    interventions too); ``last`` is its previous answer per vehicle (NED m/s), the warm start."""

    interventions: dict[int, int] = field(default_factory=dict)
    braked: dict[int, int] = field(default_factory=dict)
    last: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    sent: dict[int, tuple[float, float, float]] = field(default_factory=dict)  # last setpoint out, NED m/s
    # The velocity each vehicle would have if it followed what it was sent (NED m/s) and when.
    expected: dict[int, tuple[tuple[float, float, float], float]] = field(default_factory=dict)
    lagging_since_s: dict[int, float] = field(default_factory=dict)  # measured velocity far from it since
    solvers: SolverCache = field(default_factory=SolverCache)  # the filter's QP solver, kept between ticks

    def summary(self) -> dict[str, dict[str, int]]:
        """run.json's ``extras.safety_filter``: per vehicle (sysid as a string), the ticks whose
        setpoint the filter changed and those it braked on."""
        return {"interventions": {str(s): n for s, n in sorted(self.interventions.items())},
                "braked": {str(s): n for s, n in sorted(self.braked.items())}}

    def unresponsive(self, sysid: int, vel: tuple[float, float, float], now_s: float,
                     accel_m_s2: float = DEFAULT_ACCEL_M_S2) -> bool:
        """Whether ``sysid`` has not flown what it was sent for ``UNRESPONSIVE_S``: its measured
        velocity more than ``UNRESPONSIVE_M_S`` from its expected one all that time (the sent
        setpoints followed at ``accel_m_s2``, from its measured velocity when first sent one)."""
        sent = self.sent.get(sysid)
        if sent is None:
            self.expected.pop(sysid, None)
            self.lagging_since_s.pop(sysid, None)
            return False
        prev = self.expected.get(sysid)
        exp = vel if prev is None else _towards(prev[0], sent, accel_m_s2 * max(0.0, now_s - prev[1]))
        self.expected[sysid] = (exp, now_s)
        if math.dist(exp, vel) <= UNRESPONSIVE_M_S:
            self.lagging_since_s.pop(sysid, None)
            return False
        return now_s - self.lagging_since_s.setdefault(sysid, now_s) >= UNRESPONSIVE_S


def _towards(v: tuple[float, float, float], target: tuple[float, float, float],
             step: float) -> tuple[float, float, float]:
    """``v`` moved towards ``target`` by at most ``step`` (m/s, the vector's length)."""
    gap = math.dist(v, target)
    if gap <= step:
        return target
    k = step / gap
    return (v[0] + (target[0] - v[0]) * k, v[1] + (target[1] - v[1]) * k, v[2] + (target[2] - v[2]) * k)


def _ned(sp: Setpoint) -> tuple[float, float, float]:
    if sp.frame is SetpointFrame.NED:
        return (sp.vx_m_s, sp.vy_m_s, sp.vz_m_s)
    c, s = math.cos(sp.yaw_rad), math.sin(sp.yaw_rad)
    return (c * sp.vx_m_s - s * sp.vy_m_s, s * sp.vx_m_s + c * sp.vy_m_s, sp.vz_m_s)


def limits(plan: MissionPlan, sysid: int) -> tuple[float, float, float]:
    """A vehicle's (horizontal speed m/s, vertical speed m/s, acceleration m/s²) limits: the
    speeds its law commands at most (the leader's or the followers'), the acceleration its
    autopilot's velocity loop allows."""
    accel = plan.accel_limit_m_s2.get(sysid, DEFAULT_ACCEL_M_S2)
    if sysid == plan.leader:
        return plan.leader_params.max_speed_m_s, plan.leader_params.max_vz_m_s, accel
    return plan.law.max_speed_m_s, plan.law.max_vz_m_s, accel


def safe(plan: MissionPlan, obs: FleetObs, setpoints: Sequence[Setpoint], log: SafetyLog,
         now_s: float) -> list[Setpoint]:
    """``setpoints`` as the filter lets them go out (see the module); ``log`` counts what it did."""
    if not plan.safety_filter or not setpoints:
        return list(setpoints)
    result = _filtered(plan, obs, setpoints, log, now_s)
    log.sent = {sp.sysid: _ned(sp) for sp in result}
    return result


def _filtered(plan: MissionPlan, obs: FleetObs, setpoints: Sequence[Setpoint], log: SafetyLog,
              now_s: float) -> list[Setpoint]:
    commanded = {sp.sysid for sp in setpoints}
    rows: list[tuple[int, tuple[float, float, float], tuple[float, float, float]]] = []
    for v in obs:
        p = v.pose
        if p is None or (v.sysid not in commanded and v.is_down):
            continue  # unknown, or an uncommanded vehicle on the ground: nothing to avoid in the air
        q = predicted(p, horizon_s(plan, v.latency_s))
        rows.append((v.sysid, q.pos_ned_m, p.vel_ned_m_s))
    index = {s: k for k, (s, _, _) in enumerate(rows)}
    if not any(sp.sysid in index for sp in setpoints):
        return list(setpoints)
    n = len(rows)
    desired = np.zeros((n, 3))
    is_cmd = np.zeros(n, dtype=bool)
    lim = np.array([limits(plan, s) for s, _, _ in rows]).reshape(n, 3)
    for sp in setpoints:
        k = index.get(sp.sysid)
        if k is not None and not log.unresponsive(sp.sysid, rows[k][2], now_s, float(lim[k, 2])):
            desired[k] = _ned(sp)
            is_cmd[k] = True
    state = FleetState(np.array([r[1] for r in rows]).reshape(n, 3), np.array([r[2] for r in rows]).reshape(n, 3),
                       desired, is_cmd, lim[:, 0], lim[:, 1], lim[:, 2])
    warm = np.array([log.last.get(s, (math.nan,) * 3) for s, _, _ in rows]).reshape(n, 3)
    out = filter_velocities(state, SafetyParams(radius_m=plan.safety_radius_m), warm, log.solvers)
    if not out.solved:
        log.last.clear()
        return list(setpoints)  # (the very objects: a setpoint nobody had to change is passed on as made)
    log.last = {s: tuple(out.velocity_m_s[k]) for s, k in index.items() if is_cmd[k]}
    result = []
    for sp in setpoints:
        k = index.get(sp.sysid)
        if k is None or not out.changed[k]:  # (an unresponsive vehicle's too: the others avoid it)
            result.append(sp)
            continue
        log.interventions[sp.sysid] = log.interventions.get(sp.sysid, 0) + 1
        if out.braked[k]:
            log.braked[sp.sysid] = log.braked.get(sp.sysid, 0) + 1
        vn, ve, vd = (float(x) for x in out.velocity_m_s[k])
        result.append(Setpoint(sp.sysid, SetpointFrame.NED, vn, ve, vd, sp.yaw_rate_rad_s, sp.yaw_rad))
    return result
