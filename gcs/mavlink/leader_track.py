"""The state of a leader the ground station does not command (``[trajectory] kind = "external"``),
tracked from its telemetry on its own clock.

Each GLOBAL_POSITION_INT (already in the formation frame: ``FormationState``) is folded into
``formation.leader_estimate``'s filter at its ``time_boot_ms``, with the yaw of the latest ATTITUDE
carried to that instant by its yaw rate. The estimate is then read at the tick's instant on the
vehicle's clock (``now − clock offset``, the offset the fleet keeps from the fastest transit seen),
as the other vehicles' samples are carried forward, so that the law sees every vehicle at the same
instant; never more than ``MAX_AHEAD_S`` past the last sample. Units: m, m/s, m/s², rad, s.
"""

from __future__ import annotations

from formation.leader_estimate import EstimatorParams, EstimatorState, LeaderEstimate, Sample, at, update
from gcs.mavlink.frames import FormationState

MS_PER_S = 1000.0
MAX_AHEAD_S = 0.5  # as gcs.mavlink.fleet.MAX_EXTRAPOLATION_S: a silent leader is not flown on for ever


class LeaderTrack:
    """The filter over one vehicle's samples (``fold``) and its estimate at a vehicle time (``at``)."""

    def __init__(self, params: EstimatorParams | None = None) -> None:
        self.params = params or EstimatorParams()
        self.state: EstimatorState | None = None
        self._last_ms: int | None = None

    def fold(self, st: FormationState, yaw_rad: float, yaw_rate_rad_s: float, att_time_boot_ms: int) -> None:
        """One position sample (``st``, formation frame) with the latest ATTITUDE's yaw and rate
        (stamped ``att_time_boot_ms``); a sample already folded in (the same ``time_boot_ms``) is not
        folded twice."""
        if st.time_boot_ms == self._last_ms:
            return
        self._last_ms = st.time_boot_ms
        t_s = st.time_boot_ms / MS_PER_S
        yaw = yaw_rad + yaw_rate_rad_s * (t_s - att_time_boot_ms / MS_PER_S)
        sample = Sample(t_s, (st.north_m, st.east_m, st.down_m), (st.vn_m_s, st.ve_m_s, st.vd_m_s), yaw,
                        yaw_rate_rad_s)
        self.state = update(self.state, sample, self.params)

    def at(self, vehicle_time_s: float | None) -> LeaderEstimate | None:
        """The estimate at ``vehicle_time_s`` (the vehicle's clock; None: the last sample's), carried at
        most ``MAX_AHEAD_S`` past the last sample; None before the first."""
        st = self.state
        if st is None:
            return None
        t = st.t_s if vehicle_time_s is None else min(vehicle_time_s, st.t_s + MAX_AHEAD_S)
        return at(st, t)
