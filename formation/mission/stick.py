"""The virtual stick: the operator nudges a leader the mission commands while the formation follows.

A ``Nudge`` (the TUI sends one per key press, repeated while the key is held) asks for a velocity
in the leader's body frame (forward, right, up; m/s) and a yaw rate (rad/s) for ``NUDGE_HOLD_S``
from its arrival (sim s). While a nudge holds, the leader's setpoint is the stick's (rotated to
NED by the leader's yaw), the followers follow the leader as always, and the trajectory's clock
stands still. When the last nudge lapses the trajectory resumes from where the leader is: it is
re-anchored on the leader's position (``flying.Shifted``) at the trajectory time it paused at, so
nobody flies back to where the leader was; the stick's time does not count as formation flight.

A leader that flies itself (``[trajectory] kind = "external"``) is not the mission's to nudge: its
own pilot or mission flies it (a pilot over MAVLink: RC_CHANNELS_OVERRIDE or MANUAL_CONTROL, as
``vehicle_sim`` takes them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from formation.kinematics import body_to_ned
from formation.mission.context import Ctx
from formation.mission.effects import NoticeKind, PhaseRefusal, ReplyKind
from formation.mission.events import Nudge
from formation.mission.phases import ACTIVE_CONTROL, Phase

NUDGE_HOLD_S = 0.5  # a nudge holds this long (sim s): a held key repeats it faster than this


@dataclass(frozen=True)
class Stick:
    """The nudge in force: until when (sim s), what it asks, and where the trajectory paused."""

    until_s: float
    forward_m_s: float
    right_m_s: float
    up_m_s: float
    yaw_rate_rad_s: float
    since_s: float  # when the stick took the leader (the first nudge)
    traj_t_s: float  # the trajectory time it paused at


def on_nudge(m: Ctx, waiters: list[Any], ev: Nudge, now_s: float) -> None:
    """Take the leader for ``NUDGE_HOLD_S`` (see the module); refused outside the formation phases
    and for a leader that flies itself."""
    if m.phase not in ACTIVE_CONTROL:
        m.reply(ev.request_id, False, ReplyKind.WRONG_PHASE, request="nudge", phase=m.phase,
                why=PhaseRefusal.NOT_IN_FORMATION)
        return
    if m.roster.external_leader:
        m.reply(ev.request_id, False, ReplyKind.LEADER_EXTERNAL, request="nudge", sysid=m.roster.leader)
        return
    f = m.flight
    old = f.stick
    paused = old.traj_t_s if old is not None else (
        f.traj_time_s(now_s) if m.phase is Phase.FLY else f.trajectory.t0_s - 1.0)
    f.stick = Stick(now_s + NUDGE_HOLD_S, ev.forward_m_s, ev.right_m_s, ev.up_m_s, ev.yaw_rate_rad_s,
                    now_s if old is None else old.since_s, paused)
    if old is None:
        m.notice(NoticeKind.STICK, m.roster.leader, taken=True)
    m.reply(ev.request_id, True, ReplyKind.NUDGED, sysid=m.roster.leader)


def leader_velocity(stick: Stick, yaw_rad: float) -> tuple[float, float, float, float]:
    """The stick's setpoint for a leader at ``yaw_rad``: NED velocity (m/s) and yaw rate (rad/s)."""
    vn, ve = body_to_ned(stick.forward_m_s, stick.right_m_s, yaw_rad)
    return (vn, ve, -stick.up_m_s, stick.yaw_rate_rad_s)
