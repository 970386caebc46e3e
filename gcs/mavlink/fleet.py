"""Per-vehicle proxies: telemetry state from the link's messages, and command helpers. No IO.

``VehicleProxy.update(msg, now_s)`` keeps what the mission and the UI need (one explicit
dispatch table): mode name and armed flag (HEARTBEAT, decoded by the autopilot adapter that
HEARTBEAT.autopilot selects), landed state (EXTENDED_SYS_STATE), GPS fix (GPS_RAW_INT),
battery and pre-arm health (SYS_STATUS PREARM_CHECK bit), home (HOME_POSITION, else the
first GLOBAL_POSITION_INT), attitude (ATTITUDE) and position (GLOBAL_POSITION_INT).

``Fleet`` owns one proxy per sysid and the common formation frame: NED metres about the
leader's home (``frames.LocalTangentPlane``), so vehicles with different EKF origins fly one
formation. ``Fleet.state(sysid, now_s)`` gives a vehicle's formation-frame state extrapolated
to ``now_s`` by its velocity (the telemetry's age is estimated from ``time_boot_ms``), so the
leader's and a follower's samples refer to the same instant.

Commands do not go through the proxies: every command (the mission's, the operator's, the
bus's) is an action of the mission (``formation.mission``), translated by ``gcs.mavlink.actions``
and run as a transaction of the link by ``gcs.mavlink.driver``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from formation.geodesy import LocalTangentPlane
from formation.leader_estimate import LeaderEstimate
from formation.mission.observation import NotReady
from gcs.mavlink.adapters import (
    AutopilotAdapter,
    MavFrame,
    UnsupportedAutopilotError,
    adapter_for,
    is_armed,
)
from gcs.mavlink.clockrate import ClockRate
from gcs.mavlink.codec import Message
from gcs.mavlink.frames import (
    CM_PER_M,
    DEG_E7,
    MM_PER_M,
    FormationState,
    formation_state,
)
from gcs.mavlink.leader_track import LeaderTrack
from gcs.mavlink.link import LinkManager, LinkStats

MS_PER_S = 1000.0
PREARM_BIT = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
MAX_EXTRAPOLATION_S = 0.5  # never push a sample further than this (the law's latency_max_s)
OFFSET_RELAX = 0.02  # how fast the telemetry clock offset may grow (drift, pacer slips)
STATUS_TEXTS_KEPT = 50
CLOCK_WINDOW_S = 6.0  # the clock-rate estimate's window, our seconds

LANDED_STATE_NAMES = {
    mavlink2.MAV_LANDED_STATE_UNDEFINED: "UNDEFINED",
    mavlink2.MAV_LANDED_STATE_ON_GROUND: "ON_GROUND",
    mavlink2.MAV_LANDED_STATE_IN_AIR: "IN_AIR",
    mavlink2.MAV_LANDED_STATE_TAKEOFF: "TAKEOFF",
    mavlink2.MAV_LANDED_STATE_LANDING: "LANDING",
}


@dataclass(frozen=True)
class Attitude:
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    roll_rate_rad_s: float
    pitch_rate_rad_s: float
    yaw_rate_rad_s: float


@dataclass(frozen=True)
class Geodetic:
    lat_deg: float
    lon_deg: float
    alt_m: float  # MSL


def has_position(msg: Message) -> bool:
    """A GLOBAL_POSITION_INT that holds a place: not 0, 0, which ArduCopter reports until its EKF
    origin is set (read as a place, it put a vehicle thousands of km from the fleet)."""
    return bool(msg.lat or msg.lon)


class VehicleProxy:
    """What the ground station knows about one vehicle, and what it can ask of it."""

    def __init__(self, sysid: int, setpoint_frame: MavFrame = MavFrame.LOCAL_NED, *,
                 clock_window_s: float = CLOCK_WINDOW_S) -> None:
        self.sysid = sysid
        self.setpoint_frame = setpoint_frame
        self.adapter: AutopilotAdapter | None = None
        self.adapter_error: str | None = None
        self.heartbeat: Message | None = None
        self.last_heartbeat_s = -math.inf
        self.landed_state: int | None = None
        self.gps_fix_type: int | None = None
        self.satellites: int | None = None
        self.prearm_ok: bool | None = None
        self.ekf_flags: int | None = None  # EKF_STATUS_REPORT.flags (ArduPilot)
        self.sensors_healthy: bool | None = None
        self.battery_voltage_v: float | None = None
        self.battery_remaining_pct: int | None = None
        self.home_position: Geodetic | None = None
        self.first_position: Geodetic | None = None
        self.global_position: Message | None = None
        self.global_position_rx_s = -math.inf
        self.attitude: Attitude | None = None
        self.attitude_time_boot_ms: int | None = None
        self.status_texts: deque[tuple[float, int, str]] = deque(maxlen=STATUS_TEXTS_KEPT)
        self.status_text_count = 0  # ever received (status_texts keeps the newest)
        self._status_text_id: int | None = None  # the last text's id (PX4 sends long texts in chunks of one id)
        # Every COMMAND_ACK heard, numbered: PX4 answers DO_SET_MODE twice (ACCEPTED at once, then its result).
        self.command_acks: deque[tuple[int, int, int]] = deque(maxlen=STATUS_TEXTS_KEPT)  # (n, command, result)
        self.ack_count = 0
        self.clock_offset_s: float | None = None  # our clock − time_boot_ms, minimum seen
        # d(time_boot_ms)/d(our clock): its real-time factor over our speedup (gcs.core.realtime)
        self.clock_rate = ClockRate(clock_window_s, bucket_s=clock_window_s / 24, min_span_s=clock_window_s / 2)
        self.state_cache: tuple[Message, LocalTangentPlane, FormationState] | None = None  # Fleet.state's
        self._hb_cache: tuple[Message | None, AutopilotAdapter | None, tuple[str, bool, bool]] | None = None
        self._dispatch: dict[str, Callable[[Message, float], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "GLOBAL_POSITION_INT": self._on_global_position_int,
            "ATTITUDE": self._on_attitude,
            "SYS_STATUS": self._on_sys_status,
            "GPS_RAW_INT": self._on_gps_raw_int,
            "EXTENDED_SYS_STATE": self._on_extended_sys_state,
            "HOME_POSITION": self._on_home_position,
            "BATTERY_STATUS": self._on_battery_status,
            "STATUSTEXT": self._on_statustext,
            "EKF_STATUS_REPORT": self._on_ekf_status_report,
            "COMMAND_ACK": self._on_command_ack,
        }

    # -- telemetry --------------------------------------------------------------------------
    def update(self, msg: Message, now_s: float) -> None:
        handler = self._dispatch.get(msg.get_type())
        if handler is not None:
            handler(msg, now_s)

    def _on_heartbeat(self, msg: Message, now_s: float) -> None:
        if msg.get_srcComponent() != mavlink2.MAV_COMP_ID_AUTOPILOT1:
            return
        if self.adapter is None or self.adapter.autopilot != msg.autopilot:
            try:
                self.adapter = adapter_for(msg.autopilot, self.setpoint_frame)
                self.adapter_error = None
            except UnsupportedAutopilotError as exc:
                self.adapter, self.adapter_error = None, str(exc)
        self.heartbeat = msg
        self.last_heartbeat_s = now_s

    def _on_global_position_int(self, msg: Message, now_s: float) -> None:
        self.global_position = msg
        self.global_position_rx_s = now_s
        if self.first_position is None and has_position(msg):
            self.first_position = Geodetic(msg.lat / DEG_E7, msg.lon / DEG_E7, msg.alt / MM_PER_M)
        self._observe_clock(msg.time_boot_ms, now_s)

    def _on_attitude(self, msg: Message, now_s: float) -> None:
        self.attitude = Attitude(msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        self.attitude_time_boot_ms = msg.time_boot_ms

    def _on_sys_status(self, msg: Message, now_s: float) -> None:
        if self.adapter is not None:
            reported = self.adapter.prearm_ok(msg)  # each autopilot reports the bit its own way
            if reported is not None:
                self.prearm_ok = reported
        enabled_mask = msg.onboard_control_sensors_enabled & ~PREARM_BIT
        self.sensors_healthy = (enabled_mask & msg.onboard_control_sensors_health) == enabled_mask
        if msg.voltage_battery != 65535:
            self.battery_voltage_v = msg.voltage_battery / MM_PER_M
        if msg.battery_remaining >= 0:
            self.battery_remaining_pct = msg.battery_remaining

    def _on_ekf_status_report(self, msg: Message, now_s: float) -> None:
        self.ekf_flags = int(msg.flags)

    def _on_gps_raw_int(self, msg: Message, now_s: float) -> None:
        self.gps_fix_type = msg.fix_type
        self.satellites = msg.satellites_visible

    def _on_extended_sys_state(self, msg: Message, now_s: float) -> None:
        self.landed_state = msg.landed_state

    def _on_home_position(self, msg: Message, now_s: float) -> None:
        self.home_position = Geodetic(msg.latitude / DEG_E7, msg.longitude / DEG_E7, msg.altitude / MM_PER_M)

    def _on_battery_status(self, msg: Message, now_s: float) -> None:
        if msg.battery_remaining >= 0:
            self.battery_remaining_pct = msg.battery_remaining

    def _on_statustext(self, msg: Message, now_s: float) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        text = text.rstrip("\x00")
        text_id = getattr(msg, "id", 0)
        if text_id and getattr(msg, "chunk_seq", 0) > 0 and text_id == self._status_text_id and self.status_texts:
            t, severity, head = self.status_texts.pop()   # the next chunk of the same text
            self.status_texts.append((t, severity, (head + text).rstrip()))
            return
        self._status_text_id = text_id
        # PX4's texts end in a tab (mavlink_log strings): not part of what the vehicle says.
        self.status_texts.append((now_s, msg.severity, text.rstrip()))
        self.status_text_count += 1

    def _on_command_ack(self, msg: Message, now_s: float) -> None:
        self.ack_count += 1
        self.command_acks.append((self.ack_count, int(msg.command), int(msg.result)))

    def acks_after(self, count: int, command: int) -> list[int]:
        """Results of the COMMAND_ACKs for ``command`` heard after the ``count``-th ACK."""
        return [r for n, c, r in self.command_acks if n > count and c == command]

    def _observe_clock(self, time_boot_ms: int, now_s: float) -> None:
        boot_s = time_boot_ms / MS_PER_S
        self.clock_rate.add(boot_s, now_s)
        offset = now_s - boot_s
        prev = self.clock_offset_s
        if prev is None or offset < prev or offset - prev > 1.0:
            self.clock_offset_s = offset  # smallest delay seen (or the vehicle rebooted)
        else:
            self.clock_offset_s = prev + OFFSET_RELAX * (offset - prev)

    # -- derived state ------------------------------------------------------------------------
    @property
    def heard(self) -> bool:
        return self.heartbeat is not None

    @property
    def armed(self) -> bool:
        return self.heartbeat is not None and is_armed(self.heartbeat)

    @property
    def mode_name(self) -> str:
        return self._heartbeat_decoded()[0]

    def _heartbeat_decoded(self) -> tuple[str, bool, bool]:
        """(mode name, in velocity control, in a landing mode) of the last HEARTBEAT, decoded once
        per HEARTBEAT (the control tick asks for them for every vehicle 20 times a second)."""
        hb, adapter = self.heartbeat, self.adapter
        cached = self._hb_cache
        if cached is not None and cached[0] is hb and cached[1] is adapter:
            return cached[2]
        if hb is None:
            out = ("-", False, False)
        elif adapter is None:
            out = (f"MODE_{hb.custom_mode}", False, False)
        else:
            out = (adapter.heartbeat_mode_name(hb), bool(adapter.in_velocity_control(hb)),
                   bool(adapter.in_landing_mode(hb)))
        self._hb_cache = (hb, adapter, out)
        return out

    @property
    def landed_state_name(self) -> str:
        if self.landed_state is None:
            return "-"
        return LANDED_STATE_NAMES.get(self.landed_state, str(self.landed_state))

    @property
    def in_velocity_control(self) -> bool:
        return self._heartbeat_decoded()[1]

    @property
    def home(self) -> Geodetic | None:
        """HOME_POSITION if the vehicle sent one, else where it was first heard."""
        return self.home_position or self.first_position

    @property
    def gps_3d_fix(self) -> bool:
        return self.gps_fix_type is not None and self.gps_fix_type >= mavlink2.GPS_FIX_TYPE_3D_FIX

    @property
    def relative_alt_m(self) -> float | None:
        return None if self.global_position is None else self.global_position.relative_alt / MM_PER_M

    @property
    def time_boot_ms(self) -> int:
        return 0 if self.global_position is None else self.global_position.time_boot_ms

    @property
    def yaw_rad(self) -> float | None:
        return None if self.attitude is None else self.attitude.yaw_rad

    def not_ready(self) -> tuple[NotReady, ...]:
        """Why this vehicle is not ready to arm (empty: ready)."""
        if not self.heard:
            return (NotReady.NOT_HEARD,)
        out = []
        adapter = self.adapter
        if adapter is None:
            out.append(NotReady.UNKNOWN_AUTOPILOT)
        elif self.heartbeat is not None and not adapter.system_ready(self.heartbeat):
            out.append(NotReady.BOOTING)
        if not self.gps_3d_fix:
            out.append(NotReady.NO_GPS_FIX)
        if self.prearm_ok is not True:
            out.append(NotReady.PREARM_FAILING if self.prearm_ok is False else NotReady.NO_SYS_STATUS)
        if self.home is None or self.global_position is None:
            out.append(NotReady.NO_POSITION)
        if adapter is not None and adapter.position_estimate_ok(self.ekf_flags) is False:
            out.append(NotReady.NO_POSITION_ESTIMATE)
        if self.attitude is None:
            out.append(NotReady.NO_ATTITUDE)
        return tuple(out)

    def sample_age_s(self, now_s: float) -> float:
        """Age of the latest GLOBAL_POSITION_INT at ``now_s`` (from time_boot_ms)."""
        if self.global_position is None:
            return math.inf
        if self.clock_offset_s is None:
            return max(0.0, now_s - self.global_position_rx_s)
        sent_s: float = self.global_position.time_boot_ms / MS_PER_S + self.clock_offset_s
        return max(0.0, now_s - sent_s)

class Fleet:
    """The configured vehicles' proxies and the common formation frame (about the leader's home)."""

    def __init__(
        self,
        link: LinkManager,
        sysids: list[int] | tuple[int, ...],
        leader_sysid: int,
        setpoint_frame: MavFrame = MavFrame.LOCAL_NED,
        *,
        clock_window_s: float = CLOCK_WINDOW_S,
        track_leader: bool = False,
    ) -> None:
        """``track_leader``: estimate the leader's state from its telemetry (``leader_track``: a
        leader the station does not command)."""
        if leader_sysid not in sysids:
            raise ValueError(f"leader {leader_sysid} is not one of the vehicles {list(sysids)}")
        self.link = link
        self.leader_sysid = leader_sysid
        self.proxies: dict[int, VehicleProxy] = {
            s: VehicleProxy(s, setpoint_frame, clock_window_s=clock_window_s) for s in sysids}
        self.plane: LocalTangentPlane | None = None
        self.reference_locked = False
        self._plane_from_home = False
        self.leader_track: LeaderTrack | None = LeaderTrack() if track_leader else None

    def __getitem__(self, sysid: int) -> VehicleProxy:
        return self.proxies[sysid]

    def __iter__(self) -> Iterator[VehicleProxy]:
        return iter(self.proxies.values())

    @property
    def sysids(self) -> list[int]:
        return list(self.proxies)

    @property
    def leader(self) -> VehicleProxy:
        return self.proxies[self.leader_sysid]

    def on_message(self, msg: Message, now_s: float) -> None:
        proxy = self.proxies.get(msg.get_srcSystem())
        if proxy is None:
            return
        proxy.update(msg, now_s)
        if proxy.sysid == self.leader_sysid and not self.reference_locked:
            self._update_reference(proxy)
        if msg is proxy.global_position and self.plane is not None:
            # Converted to the formation frame as it arrives, not in the control tick: the tick
            # (run the moment the leader's sample is in) then only reads it.
            st = self.state(proxy.sysid)
            track, att = self.leader_track, proxy.attitude
            if (track is not None and st is not None and proxy.sysid == self.leader_sysid and att is not None
                    and proxy.attitude_time_boot_ms is not None):
                track.fold(st, att.yaw_rad, att.yaw_rate_rad_s, proxy.attitude_time_boot_ms)

    def _update_reference(self, leader: VehicleProxy) -> None:
        # The leader's HOME_POSITION; until it comes, where the leader was first heard.
        if leader.home_position is not None and not self._plane_from_home:
            h = leader.home_position
            self.plane = LocalTangentPlane(h.lat_deg, h.lon_deg, h.alt_m)
            self._plane_from_home = True
        elif self.plane is None and leader.first_position is not None:
            p = leader.first_position
            self.plane = LocalTangentPlane(p.lat_deg, p.lon_deg, p.alt_m)

    def lock_reference(self) -> None:
        """Freeze the formation frame (before anything flies in it)."""
        self.reference_locked = True

    def state(self, sysid: int, now_s: float | None = None) -> FormationState | None:
        """Formation-frame state of ``sysid``; extrapolated to ``now_s`` by its velocity if given."""
        proxy = self.proxies[sysid]
        msg = proxy.global_position
        if msg is None or self.plane is None or not has_position(msg):
            return None
        cached = proxy.state_cache
        if cached is not None and cached[0] is msg and cached[1] is self.plane:
            st = cached[2]
        else:
            st = formation_state(msg, self.plane)
            proxy.state_cache = (msg, self.plane, st)  # one conversion per sample (the tick, the bus, the UI)
        if now_s is None:
            return st
        age = min(proxy.sample_age_s(now_s), MAX_EXTRAPOLATION_S)
        return FormationState(
            time_boot_ms=st.time_boot_ms,
            north_m=st.north_m + st.vn_m_s * age,
            east_m=st.east_m + st.ve_m_s * age,
            down_m=st.down_m + st.vd_m_s * age,
            vn_m_s=st.vn_m_s,
            ve_m_s=st.ve_m_s,
            vd_m_s=st.vd_m_s,
            heading_rad=st.heading_rad,
        )

    def leader_estimate(self, now_s: float) -> LeaderEstimate | None:
        """A tracked leader's estimated state at ``now_s`` (the station's clock, on the leader's:
        ``leader_track``), as the law sees it; None without tracking or before its first sample."""
        track, p = self.leader_track, self.leader
        if track is None:
            return None
        return track.at(None if p.clock_offset_s is None else now_s - p.clock_offset_s)

    def yaw(self, sysid: int, now_s: float | None = None) -> float | None:
        """Measured yaw (ATTITUDE), extrapolated to ``now_s`` by the yaw rate if given."""
        proxy = self.proxies[sysid]
        att = proxy.attitude
        if att is None:
            return None
        if now_s is None or proxy.clock_offset_s is None or proxy.attitude_time_boot_ms is None:
            return att.yaw_rad
        age = now_s - (proxy.attitude_time_boot_ms / MS_PER_S + proxy.clock_offset_s)
        return att.yaw_rad + att.yaw_rate_rad_s * max(0.0, min(age, MAX_EXTRAPOLATION_S))

    def velocity_ned(self, sysid: int) -> tuple[float, float, float] | None:
        msg = self.proxies[sysid].global_position
        if msg is None:
            return None
        return (msg.vx / CM_PER_M, msg.vy / CM_PER_M, msg.vz / CM_PER_M)

    def link_stats(self, sysid: int) -> LinkStats | None:
        vehicle = self.link.vehicles.get(sysid)
        return None if vehicle is None else vehicle.stats

    def is_connected(self, sysid: int, now_s: float) -> bool:
        return self.link.is_connected(sysid, now_s)
