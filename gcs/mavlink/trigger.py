"""When the ground station's control tick runs: on the leader's fresh telemetry, bounded by the
configured rate, with a timer as the fallback. Sans-IO: times are the station's clock (sim s).

The formation law's input that matters most is the leader's position: a tick that runs as soon
as a new leader GLOBAL_POSITION_INT has been decoded sends every setpoint a fraction of a
millisecond after it (a timer tick waits up to a whole period for its turn: ~U(0, 50 ms) at
20 Hz). The followers' own samples arrive at other phases and are carried forward to the tick
by their velocity (``Fleet.state``), as before.

``ControlTrigger(period_s)`` keeps a grid of due times one period apart:

- ``fresh(t_s, time_boot_ms)``: the leader's new sample was decoded at ``t_s``; True when the
  tick should run now: it is not a duplicate or an older sample (``time_boot_ms`` must grow;
  after ``REBOOT_GAP_S`` without samples a smaller stamp is a restart) and ``t_s >= due - early``.
  ``early`` (a quarter period) absorbs the stream's jitter, so a sample a little ahead of its
  slot still triggers;
- ``deadline_s()``: when the timer runs the tick if no sample has triggered it: a ``late``
  margin (a quarter period) after both the due time and the leader's next expected sample, so
  the timer never pre-empts a sample that is merely on time, and takes over when it is late or
  missing (before the streams are set up, after a link loss);
- ``ran(t_s)``: a tick ran at ``t_s`` (whatever triggered it): the next due time is a period
  later on the grid, or, after a late tick, a period after ``t_s - early``.

Rate: every tick moves the due time one period on, so over any stretch the ticks run at most
at the configured rate (plus one); two ticks are never closer than ``period - 2·early`` (half a
period). With the leader streaming at the control rate (the gcs asks for 20 Hz) each of its
samples triggers one tick; faster streams are thinned to the control rate; without samples the
timer ticks on the grid at the control rate.
"""

from __future__ import annotations

import math

EARLY_FRACTION = 0.25  # of a period: how far ahead of its slot a sample may come and still trigger
LATE_FRACTION = 0.25  # of a period: how long the timer waits past the due time for a late sample
REBOOT_GAP_S = 1.0  # an older time_boot_ms after this long without a sample: the vehicle restarted


class ControlTrigger:
    def __init__(self, period_s: float, *, early_fraction: float = EARLY_FRACTION,
                 late_fraction: float = LATE_FRACTION) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        if not 0.0 <= early_fraction < 0.5:
            raise ValueError(f"early_fraction must be in [0, 0.5), got {early_fraction}")
        if not 0.0 <= late_fraction < 1.0:
            raise ValueError(f"late_fraction must be in [0, 1), got {late_fraction}")
        self.period_s = period_s
        self.early_s = early_fraction * period_s
        self.late_s = late_fraction * period_s
        self.due_s = -math.inf  # the first tick may run at once
        self.last_sample_s = -math.inf  # when the leader's newest sample was decoded
        self.last_time_boot_ms: int | None = None
        self.by_telemetry = 0  # ticks that samples triggered (counted by ran(..., by_telemetry=True))
        self.by_timer = 0

    def fresh(self, t_s: float, time_boot_ms: int) -> bool:
        """The leader's sample stamped ``time_boot_ms`` was decoded at ``t_s``: tick now?"""
        last = self.last_time_boot_ms
        if last is not None and time_boot_ms <= last and t_s - self.last_sample_s < REBOOT_GAP_S:
            return False  # a duplicate or a reordered older sample (after a long silence: a reboot)
        self.last_time_boot_ms = time_boot_ms
        self.last_sample_s = t_s
        return t_s >= self.due_s - self.early_s

    def deadline_s(self) -> float:
        """When the timer should run the tick if no sample triggers it first."""
        return max(self.due_s, self.last_sample_s + self.period_s) + self.late_s

    def ran(self, t_s: float, *, by_telemetry: bool = False) -> None:
        """A tick ran at ``t_s``."""
        self.due_s = max(self.due_s + self.period_s, t_s - self.early_s + self.period_s)
        if by_telemetry:
            self.by_telemetry += 1
        else:
            self.by_timer += 1


__all__ = ["EARLY_FRACTION", "LATE_FRACTION", "REBOOT_GAP_S", "ControlTrigger"]
