"""Commands the mission sends, and their answers: chains of actions per vehicle.

A ``Chain`` is one vehicle's commands, one after another; the first refusal stops it (unless the
phase retries it). ``Commands`` numbers every command, remembers which chain it belongs to,
holds the current phase's chains (one per vehicle) apart from the operator's own per-vehicle
requests, and turns a ``CommandResult`` into the chain's next step. Which refusals are retried is
the phase's rule (``Retry``): the book only applies it.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

from formation.mission import failures as fd
from formation.mission.actions import ARM, Action, ActionKind
from formation.mission.effects import Command, Effect, Failure, FailureKind
from formation.mission.events import CommandResult
from formation.mission.observation import FleetObs

RETRY_FIRST_S = 1.0  # a start-up refusal is retried after this, doubling up to RETRY_MAX_S
RETRY_MAX_S = 4.0


@dataclass
class Chain:
    """Commands to one vehicle, one after another; the first refusal stops the chain."""

    sysid: int
    pending: list[Action]
    not_before_s: float = -math.inf
    current: int | None = None  # cmd id in flight
    error: CommandResult | None = None
    done_at_s: float | None = None  # when the last command was seen accepted
    refusal: CommandResult | None = None  # the latest refusal being retried
    retries: int = 0
    rearmed_at_retry: int = 0  # the retry for which an ARM was put before a take-off (once each)

    @property
    def done(self) -> bool:
        return self.error is None and not self.pending and self.current is None

    @property
    def failed(self) -> bool:
        return self.error is not None


class Retry(enum.Enum):
    """What a phase does with a refused or unanswered command of its own chains."""

    NEVER = "never"
    UNANSWERED = "unanswered"  # a command nobody answered (a lossy link) is sent again
    STARTING_UP = "starting_up"  # and a retryable refusal (FAILED / TEMPORARILY_REJECTED: still initialising)
    UNTIL_DOWN = "until_down"  # any failure, while the vehicle is not down (a landing fleet never hovers)


@dataclass(frozen=True)
class Retried:
    """A refusal that will be asked again in ``delay_s``."""

    refusal: CommandResult
    delay_s: float


def command_failure(r: CommandResult) -> Failure:
    return Failure(FailureKind.COMMAND_FAILED, r.sysid, fd.CommandFailed(r.command or str(r.action), r.detail,
                                                                          r.action.kind.value, r.result, r.said))


class Commands:
    def __init__(self, emit: Callable[[Effect], None]) -> None:
        self._emit = emit
        self._next_id = 1
        self._owner: dict[int, Chain] = {}
        self.phase: dict[int, Chain] = {}  # the current phase's commands, per vehicle
        self._requests: list[Chain] = []  # the operator's per-vehicle commands

    # -- sending ------------------------------------------------------------------------------
    def _send(self, c: Chain, action: Action) -> None:
        cmd_id, self._next_id = self._next_id, self._next_id + 1
        c.current = cmd_id
        self._owner[cmd_id] = c
        self._emit(Command(cmd_id, c.sysid, action))

    def advance(self, chains: Iterable[Chain], obs: FleetObs, now_s: float) -> None:
        for c in chains:
            if c.error is None and c.current is None and c.pending and now_s >= c.not_before_s:
                retrying_takeoff = c.retries > c.rearmed_at_retry and c.pending[0].kind is ActionKind.TAKEOFF
                if retrying_takeoff and not obs[c.sysid].armed:
                    # A take-off being retried to a vehicle that is no longer armed (the autopilot
                    # disarms on the ground after DISARM_DELAY / COM_DISARM_PRFLT when the first
                    # take-off was lost): arm it again first, the take-off stays next.
                    c.rearmed_at_retry = c.retries
                    self._send(c, ARM)
                else:
                    self._send(c, c.pending.pop(0))

    def set_phase(self, chains: Mapping[int, Sequence[Action]], obs: FleetObs, now_s: float,
                  not_before_s: Mapping[int, float] | None = None) -> None:
        """The phase's commands are these (the previous phase's answers are ignored from now on)."""
        self.phase = {s: Chain(s, list(a), (not_before_s or {}).get(s, -math.inf)) for s, a in chains.items()}
        self.advance(self.phase.values(), obs, now_s)

    def add_phase(self, sysid: int, actions: Sequence[Action], obs: FleetObs, now_s: float,
                  not_before_s: float = -math.inf) -> None:
        """One more chain of the phase's (replacing that vehicle's)."""
        self.phase[sysid] = c = Chain(sysid, list(actions), not_before_s)
        self.advance([c], obs, now_s)

    def request(self, sysids: Sequence[int], steps: Callable[[int], Sequence[Action]], obs: FleetObs,
                now_s: float) -> list[Chain]:
        """The operator's own commands to ``sysids``: never retried, never replaced by a phase."""
        chains = [Chain(s, list(steps(s))) for s in sysids]
        self._requests += chains
        self.advance(chains, obs, now_s)
        return chains

    def tick(self, obs: FleetObs, now_s: float) -> None:
        self._requests = [c for c in self._requests if not (c.done or c.failed)]
        self.advance(self.phase.values(), obs, now_s)
        self.advance(self._requests, obs, now_s)

    # -- answers ------------------------------------------------------------------------------
    def result(self, ev: CommandResult, retry: Retry, down: bool, now_s: float) -> Retried | None:
        """Apply an answer; a phase chain's failure is retried as ``retry`` says (``down``: the
        vehicle is on the ground). Returns the retry, if there is one, for the phase to say."""
        chain = self._owner.pop(ev.cmd_id, None)
        if chain is None or chain.current != ev.cmd_id:
            return None  # a chain the mission has since replaced
        chain.current = None
        if ev.accepted:
            if not chain.pending:
                chain.done_at_s = now_s
            return None
        if self.phase.get(chain.sysid) is chain and _retried(ev, retry, down):
            # Starting up (EKF still converging, GPS not yet good): ask again, with backoff, until
            # the phase's own timeout; the vehicle's reason is reported each time. A LAND/RTL that
            # failed (or whose ACK was lost) is sent again until the vehicle is down. A command nobody
            # answered is sent again too (a lossy link), in start-up and in the formation's mode switches.
            delay = min(RETRY_MAX_S, RETRY_FIRST_S * 2 ** chain.retries)
            chain.retries += 1
            chain.refusal = ev
            chain.pending.insert(0, ev.action)
            chain.not_before_s = now_s + delay
            return Retried(ev, delay)
        chain.error = ev
        chain.pending.clear()
        return None

    # -- the phase's chains, as its ticks ask -------------------------------------------------
    def all_done(self) -> bool:
        return all(c.done for c in self.phase.values())

    def settled(self) -> bool:
        """Every phase chain done or failed (a failed mission's holds answered)."""
        return all(c.done or c.failed for c in self.phase.values())

    def first_failed(self) -> Failure | None:
        c = next((c for c in self.phase.values() if c.failed), None)
        return None if c is None or c.error is None else command_failure(c.error)

    def refusals(self) -> list[Failure]:
        """The refusals still being retried, for a timeout's reason."""
        return [command_failure(c.refusal) for c in self.phase.values() if c.refusal is not None and not c.done]


def _retried(ev: CommandResult, retry: Retry, down: bool) -> bool:
    unanswered = ev.result is None  # lost on a bad link (the shell already retried and checked telemetry)
    if retry is Retry.UNTIL_DOWN:
        return not down
    if retry is Retry.STARTING_UP:
        return ev.retryable or unanswered
    return retry is Retry.UNANSWERED and unanswered
