"""Sim-time pacing: when may the next fixed step run?

Sim time advances in integer steps of ``dt_s``; step k is due at wall time
``anchor_wall_s + (k − anchor_step) · dt_s / speedup`` (``speedup`` = inf: as fast as
possible). ``steps_due`` is the pure rule; :class:`Pacer` keeps the anchor.

Catch-up: after a stall (a slow host, a debugger, a suspended process) at most
``max_burst`` steps run per call, and a backlog larger than ``max_lag_s`` of wall time is
forgiven by moving the anchor: sim time then runs late rather than racing to catch up,
which is what ArduPilot SITL does too. Steps are never skipped or shortened.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def steps_due(steps_done: int, anchor_step: int, anchor_wall_s: float, wall_now_s: float,
              dt_s: float, speedup: float, max_burst: int) -> int:
    """Number of steps to run now (0..max_burst) so that sim time tracks wall time × speedup."""
    if math.isinf(speedup):
        return max_burst
    target = anchor_step + math.floor((wall_now_s - anchor_wall_s) * speedup / dt_s + 1e-9)
    return max(0, min(max_burst, target - steps_done))


@dataclass(slots=True)
class Pacer:
    dt_s: float
    speedup: float
    anchor_wall_s: float
    max_burst: int = 200
    max_lag_s: float = 0.2
    steps_done: int = 0
    anchor_step: int = 0
    slips: int = 0          # how often the backlog was forgiven

    def due(self, wall_now_s: float) -> int:
        """Steps to run now; call ``done(n)`` after running them."""
        if not math.isinf(self.speedup):
            lag_s = wall_now_s - self.wall_time_of(self.steps_done)
            if lag_s > self.max_lag_s:
                self.anchor_step, self.anchor_wall_s = self.steps_done, wall_now_s
                self.slips += 1
        return steps_due(self.steps_done, self.anchor_step, self.anchor_wall_s, wall_now_s, self.dt_s,
                         self.speedup, self.max_burst)

    def done(self, n: int) -> None:
        self.steps_done += n

    def wall_time_of(self, step: int) -> float:
        """Wall time at which ``step`` is due."""
        return self.anchor_wall_s + (step - self.anchor_step) * self.dt_s / self.speedup

    def seconds_until_next(self, wall_now_s: float) -> float:
        """Wall seconds until the next step is due (0 if it already is)."""
        if math.isinf(self.speedup):
            return 0.0
        return max(0.0, self.wall_time_of(self.steps_done + 1) - wall_now_s)
