"""Sim-time pacing: when may the next fixed step run, and when must the process wake?

Sim time advances in integer steps of ``dt_s``; step k is due at wall time
``anchor_wall_s + (k − anchor_step) · dt_s / speedup`` (``speedup`` = inf: as fast as
possible). ``steps_due`` is the pure rule; :class:`Pacer` keeps the anchor.

Catch-up: after a stall (a slow host, a debugger, a suspended process) at most
``max_burst`` steps run per call, and a backlog larger than ``max_lag_s`` of wall time (the
first step not yet run is that late) is forgiven by moving the anchor: sim time then runs late
rather than racing to catch up, which is what ArduPilot SITL does too. Steps are never
skipped or shortened.

:class:`Runner` is the process loop's decisions without IO (the shell is
:mod:`vehicle_sim.udp`). Nothing outside can change the vehicle between two network events,
so the loop does not wake per step: it sleeps until the next event that matters — the step
at which the endpoint has telemetry (or a parameter burst) due, or a datagram — and then runs
every step due by then in one batched ``advance(n)``, split only at the endpoint's deadlines
so that every message is built at exactly the sim time it is due. A datagram is handled after
the steps due at its arrival, so a setpoint takes effect at the first step after it arrived;
COMMAND_ACKs go out at once. Datagrams that need no answer (setpoints, heartbeats, other
vehicles' positions) are noted with their arrival step and handled at the next wake-up, at
that step: nothing is sent in between, so no one can tell, and the flight is the same. Where the
kernel steers those to a socket the loop does not wait on (:mod:`vehicle_sim.steer`), they do not
even wake it: ``note`` takes them at the next wake-up with their kernel receive times. Commands
still wake the loop at once; a noted datagram waits at most until the next deadline (or the
loop's MAX_SELECT_S), as before.

At high speedups the endpoint is ticked at most once per ``MIN_TICK_WALL_S`` of wall time,
counted in sim time (``MIN_TICK_WALL_S · speedup``) so that it stays deterministic: requested
rates hold up to ``1 / (MIN_TICK_WALL_S · speedup)`` Hz (50 Hz at --speedup 10, 20 Hz at 25);
beyond that each message goes out once per tick, with the newest state — as a real autopilot
whose link cannot carry the rates drops stream messages rather than queueing them.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Protocol

from vehicle_sim.peers import Datagrams

EPS_S = 1e-9               # sim-time tolerance: a deadline within 1 ns of a step counts as reached
NEVER = 1 << 62            # "no step count": nothing scheduled
MIN_TICK_WALL_S = 0.002    # at most 500 endpoint ticks per wall second, whatever the speedup



def steps_due(steps_done: int, anchor_step: int, anchor_wall_s: float, wall_now_s: float,
              dt_s: float, speedup: float, max_burst: int) -> int:
    """Number of steps to run now (0..max_burst) so that sim time tracks wall time × speedup."""
    if math.isinf(speedup):
        return max_burst
    target = anchor_step + math.floor((wall_now_s - anchor_wall_s) * speedup / dt_s + 1e-9)
    return max(0, min(max_burst, target - steps_done))


def steps_to(time_s: float, target_s: float, dt_s: float) -> int:
    """Fixed steps from sim time ``time_s`` until sim time reaches ``target_s`` (within EPS_S):
    0 if it already has, NEVER if ``target_s`` is infinite."""
    if target_s <= time_s + EPS_S:
        return 0
    if math.isinf(target_s):
        return NEVER
    return max(1, math.ceil((target_s - time_s - EPS_S) / dt_s - 1e-6))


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
            lag_s = wall_now_s - self.wall_time_of(self.steps_done + 1)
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

    def steps_by(self, wall_s: float) -> int:
        """How many steps are due by wall time ``wall_s`` (not capped; the current count at an
        infinite speedup, where wall time does not say)."""
        if math.isinf(self.speedup):
            return self.steps_done
        return self.anchor_step + math.floor((wall_s - self.anchor_wall_s) * self.speedup / self.dt_s + 1e-9)

    def seconds_until_next(self, wall_now_s: float) -> float:
        """Wall seconds until the next step is due (0 if it already is)."""
        if math.isinf(self.speedup):
            return 0.0
        return max(0.0, self.wall_time_of(self.steps_done + 1) - wall_now_s)


class Steppable(Protocol):
    """What the loop needs of the vehicle: its sim time and the batched step."""

    @property
    def time_s(self) -> float: ...

    def advance(self, n: int) -> None: ...


class Tickable(Protocol):
    """What the loop needs of the endpoint (:class:`~vehicle_sim.endpoint.Endpoint` is one)."""

    def tick(self, now_s: float) -> Datagrams: ...

    def receive(self, data: bytes, addr: Hashable, now_s: float) -> Datagrams: ...

    def next_due_s(self) -> float: ...

    def deferrable(self, data: bytes) -> bool: ...


class Runner:
    """Which steps to run and when to tick the endpoint; when to wake next. Pure: wall time is
    an argument. The vehicle must be at step ``pacer.steps_done`` (both start at 0). The caller
    wakes at ``wake_at()``, on datagrams, and at least every ``pacer.max_lag_s`` (a longer
    silence is taken for a stall and forgiven)."""

    def __init__(self, vehicle: Steppable, endpoint: Tickable, pacer: Pacer,
                 min_tick_wall_s: float = MIN_TICK_WALL_S, defer: bool = True) -> None:
        self.vehicle = vehicle
        self.endpoint = endpoint
        self.pacer = pacer
        self.dt_s = pacer.dt_s
        speedup = pacer.speedup
        # In whole steps: at real time the spacing is below one step, i.e. none at all.
        spacing_steps = 0 if math.isinf(speedup) else math.floor(min_tick_wall_s * speedup / self.dt_s + 1e-9)
        self.min_tick_sim_s = spacing_steps * self.dt_s
        self._last_tick_s = -math.inf
        self.defer = defer
        self._deferred: list[tuple[int, bytes, Hashable]] = []   # (arrival step, datagram, sender)
        self.ticks = 0          # endpoint ticks
        self.advances = 0       # advance(n) calls
        self.steps = 0
        self.deferred = 0       # datagrams handled at the next wake-up
        self.wakeups = 0        # counted by the shell

    def _next_tick_s(self) -> float:
        """Sim time of the next tick that has work: the endpoint's deadline, spaced by min_tick_sim_s."""
        return max(self.endpoint.next_due_s(), self._last_tick_s + self.min_tick_sim_s)

    def _tick(self, out: Datagrams) -> None:
        now_s = self.vehicle.time_s
        sent = self.endpoint.tick(now_s)
        if sent:   # a tick that sent nothing does not hold the next one back
            out += sent
            self._last_tick_s = now_s
        self.ticks += 1

    def catch_up(self, wall_now_s: float) -> Datagrams:
        """Run the steps due by ``wall_now_s``, ticking the endpoint at the step of each deadline;
        deferred datagrams are handled on the way, each at the step it arrived at."""
        out: Datagrams = []
        pacer = self.pacer
        target = pacer.steps_done + pacer.due(wall_now_s)
        if self._deferred:
            pending, self._deferred = self._deferred, []
            for step, data, addr in pending:
                self._run(step - pacer.steps_done, out)
                out += self.endpoint.receive(data, addr, self.vehicle.time_s)
        self._run(target - pacer.steps_done, out)
        return out

    def _run(self, n: int, out: Datagrams) -> None:
        """``n`` steps (none if n <= 0), split at the endpoint's deadlines, ticking at each."""
        vehicle, dt = self.vehicle, self.dt_s
        ticked = False
        while True:
            k = steps_to(vehicle.time_s, self._next_tick_s(), dt)
            if k == 0 and not ticked:
                self._tick(out)
                ticked = True   # at least one step before the next tick: never spins on a deadline
                continue
            if n <= 0:
                return
            k = min(n, max(k, 1))
            vehicle.advance(k)
            self.pacer.done(k)
            self.advances += 1
            self.steps += k
            n -= k
            ticked = False

    def on_datagrams(self, datagrams: Sequence[tuple[bytes, Hashable]], wall_now_s: float) -> Datagrams:
        """Datagrams that arrived by ``wall_now_s``. If every one is deferrable (the endpoint would
        send nothing back: setpoints, heartbeats, other vehicles' positions) they are only noted
        with the step they arrived at and handled at the next wake-up, at that step — the same
        flight, without running the physics and the endpoint on a wake-up of their own.
        Otherwise (a command, a request): the steps due first, then each datagram at the new sim
        time (deferred ones before, in order), then one tick (replies' STATUSTEXTs, newly enabled
        streams)."""
        if self.defer and all(self.endpoint.deferrable(data) for data, _ in datagrams):
            step = self.pacer.steps_done + self.pacer.due(wall_now_s)
            self._deferred += [(step, data, addr) for data, addr in datagrams]
            self.deferred += len(datagrams)
            return []
        out = self.catch_up(wall_now_s)
        now_s = self.vehicle.time_s
        for data, addr in datagrams:
            out += self.endpoint.receive(data, addr, now_s)
        if now_s + EPS_S >= self._last_tick_s + self.min_tick_sim_s:
            self._tick(out)
        return out

    def note(self, datagrams: Sequence[tuple[bytes, Hashable, float]], wall_now_s: float) -> Datagrams:
        """Deferrable datagrams read late, each with the wall time it arrived (the kernel's receive
        time, on the caller's clock; :mod:`vehicle_sim.steer`): noted with the step due at its
        arrival — not before a step already run, not after the steps due now — and handled at the
        next wake-up, as ``on_datagrams`` would have had each woken the loop. Returns what to send
        (nothing, unless deferring is off or a datagram is not deferrable after all: then at once)."""
        if not datagrams:
            return []
        if not (self.defer and all(self.endpoint.deferrable(data) for data, _, _ in datagrams)):
            return self.on_datagrams([(data, addr) for data, addr, _ in datagrams], wall_now_s)
        pacer = self.pacer
        first = pacer.steps_done
        last = first + pacer.due(wall_now_s)
        self._deferred += [(min(last, max(first, pacer.steps_by(arrived))), data, addr)
                           for data, addr, arrived in datagrams]
        self.deferred += len(datagrams)
        return []

    def wake_at(self) -> float:
        """Wall time at which the next step with endpoint work is due (inf: nothing scheduled);
        in the past when steps are still due (a burst was cut at max_burst)."""
        k = steps_to(self.vehicle.time_s, self._next_tick_s(), self.dt_s)
        if k >= NEVER:
            return math.inf
        return self.pacer.wall_time_of(self.pacer.steps_done + max(k, 1))
