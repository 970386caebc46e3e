"""The recorded formation flight: what the law saw and commanded at every control tick."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from formation.metrics import FollowerMetrics, follower_metrics
from formation.mission.effects import Setpoint
from formation.sliding_mode import LawState

Pose4 = tuple[float, float, float, float]  # (n, e, d, yaw): m, m, m, rad; formation frame


@dataclass
class ControlOutput:
    """One control tick: setpoints, the law's new states and what it measured."""

    setpoints: list[Setpoint]
    law_states: dict[int, LawState]
    errors: dict[int, tuple[float, float, float]]  # follower → (ex, ey, eψ) m, m, rad
    cmd_body: dict[int, tuple[float, float]]  # follower → commanded (forward, right) m/s
    positions: dict[int, Pose4]  # sysid → measured pose
    reference: tuple[float, float, float]  # the trajectory's position, NED m


@dataclass
class FlightRecord:
    """Formation time series from the law's own measurements, one row per control tick
    after formation start (``t_s``: seconds since formation start). Each vehicle's series has its
    own times (``t_of``): after a leader failover or a dropped follower the set of vehicles changes."""

    followers: tuple[int, ...]
    t_s: list[float] = field(default_factory=list)
    t_of: dict[int, list[float]] = field(default_factory=dict)  # sysid -> its rows' times
    errors: dict[int, list[tuple[float, float, float]]] = field(default_factory=dict)
    cmd_body: dict[int, list[tuple[float, float]]] = field(default_factory=dict)
    positions: dict[int, list[Pose4]] = field(default_factory=dict)
    reference: list[tuple[float, float, float]] = field(default_factory=list)

    def add(self, t_s: float, out: ControlOutput) -> bool:
        """Append one tick (not if ``t_s`` is not after the last); True if appended."""
        if self.t_s and t_s <= self.t_s[-1]:
            return False
        self.t_s.append(t_s)
        for s, e in out.errors.items():
            self.errors.setdefault(s, []).append(e)
            self.cmd_body.setdefault(s, []).append(out.cmd_body[s])
        for s, p in out.positions.items():
            self.positions.setdefault(s, []).append(p)
            self.t_of.setdefault(s, []).append(t_s)
        known = set(self.followers)  # (a tuple's `in` for each of 100 followers was ~N²/2 compares a tick)
        new = [s for s in out.errors if s not in known]
        if new:
            self.followers = (*self.followers, *new)
        self.reference.append(out.reference)
        return True

    def metrics(self, *, threshold_m: float = 0.1, settle_s: float = 5.0) -> dict[int, FollowerMetrics]:
        out = {}
        for s in self.followers:
            e = self.errors.get(s, [])
            if not e:
                continue
            t = self.t_of[s][-len(e):] if len(self.t_of.get(s, ())) >= len(e) else self.t_s[:len(e)]
            out[s] = follower_metrics(
                t, [x[0] for x in e], [x[1] for x in e], [x[2] for x in e],
                start_s=0.0, threshold_m=threshold_m, settle_s=settle_s, cmd_vel_body_m_s=self.cmd_body[s],
            )
        return out

    def latest_error_m(self, followers: tuple[int, ...] | None = None) -> dict[int, float]:
        """Each follower's last |(ex, ey)| (only ``followers``: those still in the formation)."""
        return {s: math.hypot(e[-1][0], e[-1][1]) for s, e in self.errors.items()
                if e and (followers is None or s in followers)}
