"""Telemetry rate scheduling per peer, as ArduPilot's stream groups and message intervals.

Pure: no IO, no clock; ``now_s`` is sim time, so ``--speedup`` scales every rate.

Two ways set a rate, exactly as on ArduPilot:
- stream groups (REQUEST_DATA_STREAM, and the SRn_* parameters as the channel's defaults),
  rate in Hz for every message of the group;
- per message (MAV_CMD_SET_MESSAGE_INTERVAL), interval in µs; an override wins over the
  group, 0 restores the default, −1 stops the message.

HEARTBEAT is not in a group; it goes out at 1 Hz unless its interval is set.

Timing: a newly enabled message goes out at once; after that, a message of interval T is due at
the multiples of T in sim time (k·T), so messages of the same rate leave together and slower
rates coincide with faster ones (20, 4, 2 and 1 Hz share the 1 Hz instants) — one wake-up of
the process for all of them, like ArduPilot's deferred-message buckets. A message is never sent
twice for one instant, and never in a burst after a gap.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2

# SRn_<suffix> parameter → MAV_DATA_STREAM group.
GROUP_OF_PARAM: dict[str, int] = {
    "RAW_SENS": M.MAV_DATA_STREAM_RAW_SENSORS,
    "EXT_STAT": M.MAV_DATA_STREAM_EXTENDED_STATUS,
    "RC_CHAN": M.MAV_DATA_STREAM_RC_CHANNELS,
    "POSITION": M.MAV_DATA_STREAM_POSITION,
    "EXTRA1": M.MAV_DATA_STREAM_EXTRA1,
    "EXTRA2": M.MAV_DATA_STREAM_EXTRA2,
    "EXTRA3": M.MAV_DATA_STREAM_EXTRA3,
}

# Messages of each group that this vehicle sends (ArduCopter's lists, restricted to what we
# simulate). EXTENDED_SYS_STATE rides in EXTENDED_STATUS so that plain clients see the landed
# state without asking; QGC sets its interval explicitly anyway.
GROUP_MESSAGES: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, M.MAVLINK_MSG_ID_MISSION_CURRENT,
                                        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED),
    M.MAV_DATA_STREAM_RC_CHANNELS: (),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_SIMSTATE),  # SITL: the truth
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                               M.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
}
ALL_GROUPS = tuple(GROUP_MESSAGES)

# Messages with a rate of their own, outside every group (interval in s).
FIXED_DEFAULTS_S: dict[int, float] = {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0}

MAX_GROUP_HZ = 50.0
MIN_INTERVAL_US = 1_000      # ArduPilot: faster requests become 1 ms
MAX_INTERVAL_US = 60_000_000  # and slower ones 60 s
STOPPED = math.inf
EPS_S = 1e-9                 # a deadline within 1 ns of ``now_s`` is due (k·T vs. steps of dt)


def next_slot(now_s: float, interval_s: float) -> float:
    """The first multiple of ``interval_s`` after ``now_s`` (that rate's instants in sim time)."""
    return (math.floor((now_s + EPS_S) / interval_s) + 1) * interval_s


class ParamLookup(Protocol):
    """Parameter values by name: a ParamStore or a plain mapping."""

    def __getitem__(self, name: str, /) -> float: ...


def group_rates_from_params(params: ParamLookup, channel: int) -> dict[int, float]:
    """The SRn_* parameters of ``channel`` as {group: Hz}."""
    return {group: float(params[f"SR{channel}_{suffix}"]) for suffix, group in GROUP_OF_PARAM.items()}


def interval_from_request_us(interval_us: float) -> float | None:
    """SET_MESSAGE_INTERVAL param2 → interval in s; None = back to the default; STOPPED for −1."""
    if interval_us == 0:
        return None
    if interval_us < 0:
        return STOPPED
    return min(max(interval_us, MIN_INTERVAL_US), MAX_INTERVAL_US) / 1e6


class StreamSchedule:
    """Which messages are due for one peer, and when.

    ``defaults`` are the channel's group rates (Hz, normally from SRn_*); ``set_group`` and
    ``set_interval`` record this peer's own requests, which take precedence.
    """

    def __init__(self, defaults_hz: Mapping[int, float] | None = None,
                 fixed_defaults_s: Mapping[int, float] | None = None) -> None:
        self._defaults_hz: dict[int, float] = dict(defaults_hz or {})
        # Per-message default intervals outside the groups (HEARTBEAT; every stream of a PX4).
        self._fixed_s: dict[int, float] = dict(FIXED_DEFAULTS_S if fixed_defaults_s is None else fixed_defaults_s)
        self._group_hz: dict[int, float] = {}
        self._overrides_s: dict[int, float] = {}
        self._intervals_s: dict[int, float] = {}
        self._next_s: dict[int, float] = {}
        self._now_s = 0.0
        self._recompute()

    # --- requests -------------------------------------------------------------------------
    def set_defaults(self, defaults_hz: Mapping[int, float], now_s: float) -> None:
        self._now_s = now_s
        if dict(defaults_hz) != self._defaults_hz:
            self._defaults_hz = dict(defaults_hz)
            self._recompute()

    def set_group(self, group: int, rate_hz: float, now_s: float) -> None:
        """REQUEST_DATA_STREAM for one group (or MAV_DATA_STREAM_ALL); 0 stops the group."""
        self._now_s = now_s
        rate = min(max(float(rate_hz), 0.0), MAX_GROUP_HZ)
        groups = ALL_GROUPS if group == M.MAV_DATA_STREAM_ALL else (group,)
        for g in groups:
            if g in GROUP_MESSAGES:
                self._group_hz[g] = rate
        self._recompute()

    def set_interval(self, msg_id: int, interval_s: float | None, now_s: float) -> None:
        """Per-message interval in s (None = default, STOPPED = never)."""
        self._now_s = now_s
        if interval_s is None:
            self._overrides_s.pop(msg_id, None)
        else:
            self._overrides_s[msg_id] = interval_s
        self._recompute()

    # --- queries --------------------------------------------------------------------------
    def interval_s(self, msg_id: int) -> float:
        """Current interval of a message in s (STOPPED if not sent)."""
        return self._intervals_s.get(msg_id, STOPPED)

    def next_due_s(self) -> float:
        return self._min_next_s

    def due(self, now_s: float) -> list[int]:
        """Message ids due at ``now_s``; advances their deadlines (no bursts after a gap)."""
        self._now_s = now_s
        out = []
        reached = now_s + EPS_S
        nxt = self._next_s
        for msg_id, t in nxt.items():
            if reached >= t:
                out.append(msg_id)
                nxt[msg_id] = next_slot(now_s, self._intervals_s[msg_id])
        if out:
            self._min_next_s = min(self._next_s.values(), default=STOPPED)
        return out

    # --- internals ------------------------------------------------------------------------
    def _recompute(self) -> None:
        intervals: dict[int, float] = dict(self._fixed_s)
        for group, ids in GROUP_MESSAGES.items():
            hz = self._group_hz.get(group, self._defaults_hz.get(group, 0.0))
            if hz > 0:
                for msg_id in ids:
                    intervals[msg_id] = 1.0 / hz
        intervals.update(self._overrides_s)
        self._intervals_s = {k: v for k, v in intervals.items() if v != STOPPED}
        nxt = {}
        for msg_id, interval in self._intervals_s.items():
            old = self._next_s.get(msg_id)
            # Newly enabled: send now. Changed: never later than the new rate's next instant.
            nxt[msg_id] = self._now_s if old is None else min(old, next_slot(self._now_s, interval))
        self._next_s = nxt
        self._min_next_s = min(nxt.values(), default=STOPPED)
