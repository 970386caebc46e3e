"""One datum for the fleet: each vehicle's GPS bias against the leader's, measured on the ground
and removed from what the mission sees of it (ardupilot#7871: followers' altitude references differ
by metres, and a follower that trusts its own flies that far off the leader's height).

Before take-off, with every vehicle on the ground at its configured home (``[[fleet.vehicles]]
home_ne_m``, all at the leader's ground height), the position each reports relative to the leader's
should be its home relative to the leader's home. The mean difference over ``window_s``
(``disagreements``, pure) is that vehicle's bias against the leader (the leader's own bias shifts
the whole frame, which is about the leader's reported home, and moves nobody relative to anybody).
It is subtracted from the vehicle's observed position for the rest of the run (``corrected``):
formation frame, NED metres. What the gcs commands in position terms, a setpoint's reference point
(PX4), goes out moved back by the correction (``control.in_vehicle_frames``); a vehicle's take-off,
RTL and land use its own frame, which its own bias does not disturb.

Checked before anything flies: a vertical disagreement beyond ``max_altitude_m`` (aligned or not:
far off, the vehicle is not where it is thought to be, or its sensors are wrong), or, when aligning,
a vehicle farther than ``max_home_m`` from its home (the alignment would move it there), is refused
(``FailureKind.FRAME_DISAGREES``). Disagreements below ``MIN_CORRECTION_M`` are what GPS noise
makes of a one-second average: not corrected. What it cannot correct: a bias that changes after
the measurement (GPS biases wander over minutes; what has moved by the end of a flight stays).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from formation.mission import failures as fd
from formation.mission.effects import Failure, FailureKind
from formation.mission.observation import FleetObs, Pose

MIN_CORRECTION_M = 0.1
Ned = tuple[float, float, float]
_tuple_new = tuple.__new__


@dataclass(frozen=True)
class DatumPlan:
    """``[fleet]``'s alignment keys and the configured homes (formation frame about the fleet
    origin, north/east m; the same ground height for all)."""

    homes_ne_m: Mapping[int, tuple[float, float]]
    align: bool = True
    window_s: float = 1.0
    max_altitude_m: float = 3.0
    max_home_m: float = 3.0


def disagreements(samples: Sequence[Mapping[int, Ned]], homes_ne_m: Mapping[int, tuple[float, float]],
                  leader: int) -> dict[int, Ned]:
    """Per vehicle, the mean over ``samples`` (each: every vehicle's observed position, NED m) of its
    position relative to the leader's, minus its home relative to the leader's home (the leader: 0)."""
    out: dict[int, Ned] = {}
    if not samples:
        return out
    ln, le = homes_ne_m[leader]
    n = len(samples)
    for s in samples[0]:
        hn, he = homes_ne_m[s]
        sn = se = sd = 0.0
        for row in samples:
            p, lp = row[s], row[leader]
            sn += p[0] - lp[0]
            se += p[1] - lp[1]
            sd += p[2] - lp[2]
        out[s] = (sn / n - (hn - ln), se / n - (he - le), sd / n)
    return out


def refusal(measured: Mapping[int, Ned], plan: DatumPlan) -> Failure | None:
    """The first vehicle (by sysid) whose disagreement is beyond the plan's limits, as a failure."""
    for s, (n, e, d) in sorted(measured.items()):
        if abs(d) > plan.max_altitude_m:
            return Failure(FailureKind.FRAME_DISAGREES, s, fd.FrameDisagrees(True, -d, plan.max_altitude_m))
        if plan.align and math.hypot(n, e) > plan.max_home_m:
            return Failure(FailureKind.FRAME_DISAGREES, s, fd.FrameDisagrees(False, math.hypot(n, e), plan.max_home_m))
    return None


def corrections(measured: Mapping[int, Ned]) -> dict[int, Ned]:
    """What is removed from each vehicle's position: its disagreement, if above MIN_CORRECTION_M."""
    return {s: c for s, c in measured.items() if math.sqrt(c[0] ** 2 + c[1] ** 2 + c[2] ** 2) > MIN_CORRECTION_M}


def corrected(obs: FleetObs, corr: Mapping[int, Ned]) -> FleetObs:
    """``obs`` with each corrected vehicle's position moved by minus its correction (velocity, yaw kept)."""
    vehicles = dict(obs.vehicles)
    for s, (cn, ce, cd) in corr.items():
        v = vehicles.get(s)
        p = None if v is None else v.pose
        if v is None or p is None:
            continue
        moved = _tuple_new(Pose, (p.n_m - cn, p.e_m - ce, p.d_m - cd, *p[3:]))
        vehicles[s] = v._replace(pose=moved)
    return FleetObs(vehicles, obs.frame_known, obs.heartbeat_timeout_s)


@dataclass
class Datum:
    """The measurement while the fleet stands on the ground, and its outcome (the mission's)."""

    plan: DatumPlan | None
    samples: deque[tuple[float, dict[int, Ned]]] = field(default_factory=deque)
    measured: dict[int, Ned] | None = None  # the disagreements, once measured
    applied: dict[int, Ned] = field(default_factory=dict)  # what is removed from each position
    settled: bool = False  # measured (or not to be measured): nothing more to do

    def sample(self, obs: FleetObs, sysids: Sequence[int], now_s: float) -> None:
        """One observation of the fleet: kept while every vehicle is down with a position (the last
        ``window_s``); anything else starts the window again."""
        if self.settled or self.plan is None:
            return
        row = {}
        for s in sysids:
            v = obs[s]
            if v.pose is None or not v.heard or not v.is_down:
                self.samples.clear()
                return
            row[s] = (v.pose.n_m, v.pose.e_m, v.pose.d_m)
        self.samples.append((now_s, row))
        while self.samples and self.samples[0][0] < now_s - self.plan.window_s - 1e-9:
            self.samples.popleft()

    def covered_s(self, now_s: float) -> float:
        return now_s - self.samples[0][0] if self.samples else 0.0

    def settle(self, leader: int, now_s: float) -> Failure | bool:
        """Measure now if the window is full (the samples cover ``window_s``, each counting for its
        sampling period): False while it fills; a Failure if a vehicle is refused; True when done."""
        plan = self.plan
        if plan is None:
            self.settled = True
            return True
        n = len(self.samples)
        covered = self.covered_s(now_s)
        if n < 2 or covered * n / (n - 1) < plan.window_s - 1e-9:
            return False
        self.measured = disagreements([row for _, row in self.samples], plan.homes_ne_m, leader)
        self.settled = True
        failure = refusal(self.measured, plan)
        if failure is not None:
            return failure
        self.applied = corrections(self.measured) if plan.align else {}
        return True

    def summary(self) -> dict[str, Any]:
        """For run.json: whether the frames were aligned, what was measured and removed (NED m)."""
        def rows(m: Mapping[int, Ned] | None) -> dict[str, list[float]]:
            return {str(s): [round(x, 4) for x in c] for s, c in sorted((m or {}).items())}
        return {"aligned": bool(self.plan is not None and self.plan.align and self.measured is not None),
                "measured_m": rows(self.measured), "corrections_m": rows(self.applied),
                "window_s": None if self.plan is None else self.plan.window_s}
