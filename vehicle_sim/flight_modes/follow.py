"""FOLLOW (AP_Follow + mode_follow.cpp, reference §4.3): fly relative to another system.

The leader is FOLL_SYSID (0: the first sysid heard, forgotten after 10 s of silence), fed by
position reports (:func:`latch_leader`, :func:`on_report`); its estimate is extrapolated by
velocity and times out after 3 s. The velocity request is the leader's velocity plus FOLL_POS_P
times the error to leader + offset (FOLL_OFS_*, NED or rotated by the leader's heading; all zero
at entry: the offset at the first valid estimate is captured and kept until the mode is left).
No valid estimate, or a leader beyond FOLL_DIST_MAX: hold position.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

from vehicle_sim.autopilot import Request
from vehicle_sim.flight_modes.common import Inputs, Vec3, hold

FOLLOW_TIMEOUT_S = 3.0          # AP_FOLLOW_TIMEOUT_MS: the leader's estimate is stale after this
FOLLOW_SYSID_TIMEOUT_S = 10.0   # AP_FOLLOW_SYSID_TIMEOUT_MS: forget an automatically chosen leader
FOLLOW_YAW_MIN_DIST_M = 1.0     # FOLL_YAW_BEHAVE 1: face the leader only when farther than this
FOLLOW_YAW_MIN_SPEED_M_S = 1.0  # FOLL_YAW_BEHAVE 3: nose along the velocity only above this
OFFSET_PARAMS = ("FOLL_OFS_X", "FOLL_OFS_Y", "FOLL_OFS_Z")

LeaderEstimate = tuple[float, float, float, float, float, float]   # n, e, d m; vn, ve, vd m/s


class Leader(NamedTuple):
    """The last position report of the leader, in our local NED, and when it arrived."""

    sysid: int
    n_m: float
    e_m: float
    d_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    t_s: float


class FollowState(NamedTuple):
    leader: Leader | None = None
    leader_hdg: tuple[float, float] | None = None   # (heading rad, arrival time s)
    auto_sysid: int = 0                  # FOLL_SYSID = 0: the sysid latched on first hearing
    offsets_ned_m: Vec3 | None = None    # offsets captured at entry
    capture: bool = False                # capture the offsets at the next valid estimate


def leader_sysid(s: FollowState, p: Mapping[str, float]) -> int:
    return int(p["FOLL_SYSID"]) or s.auto_sysid


def latch_leader(s: FollowState, p: Mapping[str, float], sysid: int, now_s: float) -> FollowState:
    """FOLL_SYSID = 0: latch the first sysid heard; forget it after FOLLOW_SYSID_TIMEOUT_S of silence."""
    if int(p["FOLL_SYSID"]):
        return s
    auto = s.auto_sysid
    last = s.leader
    if auto and (last is None or now_s - last.t_s > FOLLOW_SYSID_TIMEOUT_S):
        auto = 0
    if not auto:
        auto = sysid
    return s if auto == s.auto_sysid else s._replace(auto_sysid=auto)


def on_report(s: FollowState, sysid: int, ned_m: Vec3, vel_ned_m_s: Vec3, hdg_rad: float | None,
              now_s: float) -> FollowState:
    """A position report of the leader ``sysid`` (already in our local NED); non-finite: ignored."""
    if not all(math.isfinite(x) for x in (*ned_m, *vel_ned_m_s)):
        return s
    hdg = s.leader_hdg
    if s.leader is not None and s.leader.sysid != sysid:
        hdg = None
    leader = Leader(sysid, *ned_m, *vel_ned_m_s, now_s)
    if hdg_rad is not None and math.isfinite(hdg_rad):
        hdg = (hdg_rad, now_s)
    return s._replace(leader=leader, leader_hdg=hdg)


def on_mode_change(s: FollowState, entering_follow: bool, p: Mapping[str, float]) -> FollowState:
    """Offsets captured in FOLLOW are reset when it is left (AP_Follow::clear_offsets_if_required);
    entering it with all offsets zero captures them at the first valid estimate."""
    return s._replace(offsets_ned_m=None,
                      capture=entering_follow and not any(p[k] for k in OFFSET_PARAMS))


def leader_estimate(s: FollowState, p: Mapping[str, float], now_s: float) -> LeaderEstimate | None:
    """The leader's position (local NED, extrapolated to now) and velocity, or None when never
    heard, from another sysid than FOLL_SYSID, or older than 3 s."""
    lead = s.leader
    if lead is None or lead.sysid != leader_sysid(s, p):
        return None
    dt = now_s - lead.t_s
    if dt > FOLLOW_TIMEOUT_S:
        return None
    dt = max(dt, 0.0)
    return (lead.n_m + lead.vn_m_s * dt, lead.e_m + lead.ve_m_s * dt, lead.d_m + lead.vd_m_s * dt,
            lead.vn_m_s, lead.ve_m_s, lead.vd_m_s)


def leader_heading(s: FollowState, now_s: float) -> float | None:
    h = s.leader_hdg
    if h is None or now_s - h[1] > FOLLOW_TIMEOUT_S:
        return None
    return h[0]


def request(s: FollowState, inp: Inputs) -> tuple[FollowState, Request]:
    """ModeFollow::run: guided velocity = leader velocity + FOLL_POS_P × (leader + offset − us)."""
    p = inp.p
    lead = leader_estimate(s, p, inp.now_s)
    if lead is None:
        return s, hold()
    est = inp.est
    ln, le, ld, lvn, lve, lvd = lead
    dn, de, dd = ln - est.n_m, le - est.e_m, ld - est.d_m     # us → leader
    dist_max = p["FOLL_DIST_MAX"]
    if dist_max > 0.0 and math.sqrt(dn * dn + de * de + dd * dd) > dist_max:
        return s, hold()
    hdg = leader_heading(s, inp.now_s)
    relative = int(p["FOLL_OFS_TYPE"]) == 1
    if s.capture:   # AP_Follow::init_offsets_if_required
        on, oe = -dn, -de
        if relative:
            if hdg is None:
                return s, hold()
            on, oe = rotate(on, oe, -hdg)
        s = s._replace(offsets_ned_m=(on, oe, -dd), capture=False)
    ox, oy, oz = s.offsets_ned_m if s.offsets_ned_m is not None else (
        p["FOLL_OFS_X"], p["FOLL_OFS_Y"], p["FOLL_OFS_Z"])
    if relative and (ox or oy or oz):   # AP_Follow::get_offsets_ned: needs the leader's heading
        if hdg is None:
            return s, hold()
        ox, oy = rotate(ox, oy, hdg)
    en, ee, ed = dn + ox, de + oy, dd + oz   # us → target
    kp = p["FOLL_POS_P"]
    vn, ve, vd = lvn + kp * en, lve + kp * ee, lvd + kp * ed
    speed, speed_max = math.hypot(vn, ve), p["WPNAV_SPEED"] / 100.0
    if speed > speed_max:
        vn, ve = vn * speed_max / speed, ve * speed_max / speed
    vd = min(max(vd, -p["WPNAV_SPEED_UP"] / 100.0), p["WPNAV_SPEED_DN"] / 100.0)
    behave = int(p["FOLL_YAW_BEHAVE"])
    yaw_rad = None
    if behave == 1 and math.hypot(dn, de) > FOLLOW_YAW_MIN_DIST_M:
        yaw_rad = math.atan2(de, dn)
    elif behave == 2:
        yaw_rad = hdg
    elif behave == 3 and math.hypot(vn, ve) > FOLLOW_YAW_MIN_SPEED_M_S:
        yaw_rad = math.atan2(ve, vn)
    return s, Request(vel_ne_m_s=(vn, ve), vel_d_m_s=vd, yaw_rad=yaw_rad)


def rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    """(forward, right) of a body at heading ``yaw`` → (north, east)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return x * c - y * s, x * s + y * c
