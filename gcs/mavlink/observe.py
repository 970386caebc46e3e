"""The mission's view of the fleet from MAVLink telemetry: ``observe(fleet, now_s) -> FleetObs``.

Positions in the formation frame (NED about the leader's home), extrapolated to ``now_s`` by
each vehicle's velocity (``Fleet.state``); yaw from ATTITUDE; readiness as ``NotReady`` reasons.
"""

from __future__ import annotations

import math

from formation.mission.observation import STATUS_TEXT_RECENT_S, FleetObs, LandedState, Pose, VehicleObs, is_down
from gcs.mavlink.adapters import is_armed
from gcs.mavlink.fleet import MAX_EXTRAPOLATION_S, Fleet, VehicleProxy
from gcs.mavlink.frames import MM_PER_M

_LANDED = {int(s): s for s in LandedState}


def _pose(fleet: Fleet, p: VehicleProxy, now_s: float) -> Pose | None:
    att = p.attitude
    if p.adapter is None or att is None:
        return None
    st = fleet.state(p.sysid)  # converted once per sample; carried forward here, as Fleet.state(sysid, now_s)
    yaw = fleet.yaw(p.sysid, now_s)
    if st is None or yaw is None:
        return None
    age = min(p.sample_age_s(now_s), MAX_EXTRAPOLATION_S)
    return Pose(st.north_m + st.vn_m_s * age, st.east_m + st.ve_m_s * age, st.down_m + st.vd_m_s * age,
                st.vn_m_s, st.ve_m_s, st.vd_m_s, yaw, att.yaw_rate_rad_s)


def landed_state(p: VehicleProxy) -> LandedState | None:
    """EXTENDED_SYS_STATE's landed state (an unknown number: UNDEFINED); None before the first."""
    landed = p.landed_state
    return None if landed is None else _LANDED.get(landed, LandedState.UNDEFINED)


def is_airborne(p: VehicleProxy) -> bool:
    """Heard and not down, as the mission counts a vehicle airborne (``observation.is_down``, the one
    definition), on what the vehicle reports: its HEARTBEAT's armed flag and landed state."""
    hb = p.heartbeat
    return hb is not None and not is_down(is_armed(hb), landed_state(p))


def observe_vehicle(fleet: Fleet, p: VehicleProxy, now_s: float, timeout_s: float | None = None) -> VehicleObs:
    """``timeout_s``: the link's heartbeat timeout (looked up if not given; ``observe`` passes it once)."""
    link = fleet.link.vehicles.get(p.sysid)
    if timeout_s is None:
        timeout_s = fleet.link.config.heartbeat_timeout_s
    texts = p.status_texts  # oldest first: the newest recent one is the last, if it is recent
    recent = texts[-1][2] if texts and now_s - texts[-1][0] <= STATUS_TEXT_RECENT_S else None
    adapter = p.adapter
    hb = p.heartbeat
    heard = hb is not None
    mode_name, in_velocity_control, in_landing_mode = p._heartbeat_decoded()
    gpi = p.global_position
    # A tracked (external) leader: its pose and acceleration are the estimate's, read once.
    tracked = fleet.leader_track is not None and p.sysid == fleet.leader_sysid
    est = fleet.leader_estimate(now_s) if tracked else None
    if tracked:
        pose = None if est is None else Pose(*est.pos_ned_m, *est.vel_ned_m_s, est.yaw_rad, est.yaw_rate_rad_s)
    else:
        pose = _pose(fleet, p, now_s)
    return VehicleObs(
        sysid=p.sysid,
        heard=heard,
        connected=link is not None and link.is_connected(now_s, timeout_s),
        autopilot_error=None if adapter is not None or not heard else (p.adapter_error or "unknown autopilot"),
        armed=heard and is_armed(hb),
        mode_name=mode_name,
        in_velocity_control=in_velocity_control,
        velocity_mode_name=adapter.velocity_mode_name if adapter is not None else "velocity control",
        prestream_s=adapter.setpoint_prestream.duration_s if adapter is not None else 0.0,
        landed_state=landed_state(p),
        relative_alt_m=None if gpi is None else gpi.relative_alt / MM_PER_M,
        pose=pose,
        not_ready=p.not_ready(),
        last_heartbeat_s=link.last_heartbeat_s if link is not None else -math.inf,
        position_rx_s=p.global_position_rx_s,
        recent_status_text=recent,
        latency_s=None if link is None else link.stats.rtt_smoothed_s,  # TIMESYNC round trip, sim s
        in_landing_mode=in_landing_mode,
        accel_ned_m_s2=None if est is None else est.acc_ned_m_s2,
    )


def observe(fleet: Fleet, now_s: float) -> FleetObs:
    timeout_s = fleet.link.config.heartbeat_timeout_s
    return FleetObs({p.sysid: observe_vehicle(fleet, p, now_s, timeout_s) for p in fleet},
                    frame_known=fleet.plane is not None, heartbeat_timeout_s=timeout_s)
