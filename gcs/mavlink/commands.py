"""Command transactions (COMMAND_LONG / COMMAND_INT → COMMAND_ACK), sans-IO.

A transaction is a small state machine fed ``now``: ``start`` gives the first message,
``on_message`` matches the ACK, ``poll`` gives a resend when one is due or finishes it with
a timeout. Like MAVSDK it resends every 0.5 s, three attempts in all, with ``confirmation``
incremented on each resend. Transactions produce *messages*, not bytes: packing belongs to
the per-peer codec, which owns the sequence number (see ``gcs.mavlink.link.LinkManager``).

The ACK does not carry the command's parameters, so only one transaction per
(target sysid, command) may be in flight; ``CommandQueue`` queues the others.
"""

from __future__ import annotations

import enum
import logging
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.mavlink.codec import GCS_SYSTEM_ID, Message

logger = logging.getLogger(__name__)

PARAM_COUNT = 7
DEFAULT_RETRY_INTERVAL_S = 0.5
DEFAULT_MAX_ATTEMPTS = 3
DEFAULT_IN_PROGRESS_TIMEOUT_S = 5.0

ToVehicle = tuple[int, Message]
"""A message for one vehicle: (target sysid, message); the link frames it for that vehicle."""


Params = tuple[float, float, float, float, float, float, float]


def command_name(command: int) -> str:
    entry = mavlink2.enums["MAV_CMD"].get(command)
    return str(entry.name) if entry is not None else f"MAV_CMD({command})"


def result_name(result: int) -> str:
    entry = mavlink2.enums["MAV_RESULT"].get(result)
    return str(entry.name) if entry is not None else f"MAV_RESULT({result})"


@dataclass(frozen=True)
class CommandSpec:
    """What to send, independent of the target: a command id and its seven params.

    ``use_int`` sends COMMAND_INT in ``frame``; params 5 and 6 then become the integer
    ``x``/``y`` (degE7 for global frames) and param 7 the float ``z``.
    """

    command: int
    params: Params = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    use_int: bool = False
    frame: int = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT

    def __post_init__(self) -> None:
        if len(self.params) != PARAM_COUNT:
            raise ValueError(f"{self.name}: expected {PARAM_COUNT} params, got {len(self.params)}")

    @property
    def name(self) -> str:
        return command_name(self.command)

    @classmethod
    def make(cls, command: int, *params: float, fill: float = 0.0, use_int: bool = False,
             frame: int = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT) -> CommandSpec:
        """Build a spec from leading params; the rest are ``fill`` (0 for ArduPilot, NaN for PX4)."""
        if len(params) > PARAM_COUNT:
            raise ValueError(f"{command_name(command)}: at most {PARAM_COUNT} params")
        p = [float(x) for x in params] + [fill] * (PARAM_COUNT - len(params))
        return cls(command, (p[0], p[1], p[2], p[3], p[4], p[5], p[6]), use_int=use_int, frame=frame)


class CommandError(Exception):
    """A command was refused or never acknowledged: the vehicle, the command and how, as typed
    parts (``result``: the refusal's MAV_RESULT, None when never acknowledged; ``reason``: why it
    finished without an ACK, e.g. the link was lost; ``attempts``: how often it was sent)."""

    def __init__(self, sysid: int, command: int, result: int | None, attempts: int, reason: str = "") -> None:
        self.sysid = sysid
        self.command = command
        self.result = result
        self.attempts = attempts
        self.reason = reason
        self.timed_out = result is None
        super().__init__(f"vehicle {sysid}: {command_name(command)} failed: {self.detail}")

    @property
    def detail(self) -> str:
        """How it failed, without the vehicle and the command: the reason, the result's name, or
        the unanswered attempts."""
        if self.reason:
            return self.reason
        if self.result is None:
            return f"no COMMAND_ACK after {self.attempts} attempt(s)"
        return result_name(self.result)

    @property
    def result_name(self) -> str | None:
        return None if self.result is None else result_name(self.result)


class CommandState(enum.Enum):
    NEW = "new"
    SENT = "sent"
    IN_PROGRESS = "in_progress"
    DONE = "done"


class CommandTransaction:
    """One command to one vehicle, with retries; a pure function of the messages and ``now``."""

    def __init__(
        self,
        target_system: int,
        spec: CommandSpec,
        *,
        target_component: int = mavlink2.MAV_COMP_ID_AUTOPILOT1,
        own_system: int = GCS_SYSTEM_ID,
        retry_interval_s: float = DEFAULT_RETRY_INTERVAL_S,
        max_attempts: int = DEFAULT_MAX_ATTEMPTS,
        in_progress_timeout_s: float = DEFAULT_IN_PROGRESS_TIMEOUT_S,
    ) -> None:
        if max_attempts < 1:
            raise ValueError("max_attempts must be >= 1")
        self.target_system = target_system
        self.target_component = target_component
        self.spec = spec
        self.own_system = own_system
        self.retry_interval_s = retry_interval_s
        self.max_attempts = max_attempts
        self.in_progress_timeout_s = in_progress_timeout_s
        self.state = CommandState.NEW
        self.attempts = 0
        self.result: int | None = None
        self.error: CommandError | None = None
        self.progress: int | None = None
        self._deadline_s = math.inf
        self._callbacks: list[Callable[[CommandTransaction], None]] = []

    # -- identity ---------------------------------------------------------------------------
    @property
    def command(self) -> int:
        return self.spec.command

    @property
    def key(self) -> tuple[int, int]:
        return (self.target_system, self.spec.command)

    @property
    def done(self) -> bool:
        return self.state is CommandState.DONE

    @property
    def accepted(self) -> bool:
        return self.done and self.error is None

    def __repr__(self) -> str:
        return f"<CommandTransaction {self.spec.name} -> {self.target_system} {self.state.value}>"

    # -- state machine ----------------------------------------------------------------------
    def start(self, now_s: float) -> Message:
        if self.state is not CommandState.NEW:
            raise RuntimeError(f"{self!r} already started")
        return self._send(now_s)

    def on_message(self, msg: Message, now_s: float) -> bool:
        """Offer a received message; return True if it was this transaction's ACK."""
        if self.state not in (CommandState.SENT, CommandState.IN_PROGRESS) or not self._is_my_ack(msg):
            return False
        result = msg.result
        if result == mavlink2.MAV_RESULT_IN_PROGRESS:
            # Long-running command: stop resending, wait for the final ACK.
            self.state = CommandState.IN_PROGRESS
            self.progress = msg.progress
            self._deadline_s = now_s + self.in_progress_timeout_s
            return True
        self._finish(result)
        return True

    def poll(self, now_s: float) -> Message | None:
        """Return a resend if one is due; finish with a timeout after the last attempt."""
        if self.state in (CommandState.NEW, CommandState.DONE) or now_s < self._deadline_s:
            return None
        if self.state is CommandState.SENT and self.attempts < self.max_attempts:
            return self._send(now_s)
        self._finish(None)
        return None

    def result_or_raise(self) -> None:
        if not self.done:
            raise RuntimeError(f"{self!r} has not finished")
        if self.error is not None:
            raise self.error

    def add_done_callback(self, fn: Callable[[CommandTransaction], None]) -> None:
        if self.done:
            fn(self)
        else:
            self._callbacks.append(fn)

    def fail(self, reason: str) -> None:
        """Finish without an ACK (e.g. the vehicle went away)."""
        if not self.done:
            self._finish(None, reason)

    # -- internals --------------------------------------------------------------------------
    def _is_my_ack(self, msg: Message) -> bool:
        if msg.get_type() != "COMMAND_ACK" or msg.command != self.spec.command:
            return False
        if msg.get_srcSystem() != self.target_system:
            return False
        if self.target_component and msg.get_srcComponent() != self.target_component:
            return False
        # MAVLink 2 ACKs name the commander; an ACK for another GCS is not ours.
        return getattr(msg, "target_system", 0) in (0, self.own_system)

    def _send(self, now_s: float) -> Message:
        confirmation = self.attempts
        self.attempts += 1
        self.state = CommandState.SENT
        self._deadline_s = now_s + self.retry_interval_s
        return self._encode(confirmation)

    def _encode(self, confirmation: int) -> Message:
        p = self.spec.params
        if self.spec.use_int:
            return mavlink2.MAVLink_command_int_message(
                self.target_system, self.target_component, self.spec.frame, self.spec.command,
                0, 0, p[0], p[1], p[2], p[3], _int_coord(p[4]), _int_coord(p[5]), p[6],
            )
        return mavlink2.MAVLink_command_long_message(
            self.target_system, self.target_component, self.spec.command, confirmation, *p
        )

    def _finish(self, result: int | None, reason: str = "") -> None:
        self.state = CommandState.DONE
        self.result = result
        self._deadline_s = math.inf
        if result != mavlink2.MAV_RESULT_ACCEPTED:
            self.error = CommandError(self.target_system, self.spec.command, result, self.attempts, reason)
        callbacks, self._callbacks = self._callbacks, []
        for fn in callbacks:
            # One failing callback must not stop the others nor the queue that called _finish.
            try:
                fn(self)
            except Exception as exc:
                logger.error("%r: a done callback raised %s: %s", self, type(exc).__name__, exc,
                             exc_info=exc if logger.isEnabledFor(logging.DEBUG) else None)


def _int_coord(value: float) -> int:
    return 0 if math.isnan(value) else int(value)


class CommandQueue:
    """All command transactions of a ground station; one in flight per (sysid, command)."""

    def __init__(self) -> None:
        self._active: dict[tuple[int, int], CommandTransaction] = {}
        self._waiting: dict[tuple[int, int], deque[CommandTransaction]] = {}

    def submit(self, txn: CommandTransaction, now_s: float) -> list[ToVehicle]:
        if txn.key in self._active:
            self._waiting.setdefault(txn.key, deque()).append(txn)
            return []
        self._active[txn.key] = txn
        return [(txn.target_system, txn.start(now_s))]

    def on_message(self, msg: Message, now_s: float) -> list[ToVehicle]:
        if msg.get_type() != "COMMAND_ACK":
            return []
        txn = self._active.get((msg.get_srcSystem(), msg.command))
        if txn is None or not txn.on_message(msg, now_s) or not txn.done:
            return []
        return self._advance(txn.key, now_s)

    def poll(self, now_s: float) -> list[ToVehicle]:
        out: list[ToVehicle] = []
        for key, txn in list(self._active.items()):
            resend = txn.poll(now_s)
            if resend is not None:
                out.append((txn.target_system, resend))
            elif txn.done:
                out.extend(self._advance(key, now_s))
        return out

    def cancel_vehicle(self, sysid: int, reason: str) -> None:
        """Fail every transaction to ``sysid`` (e.g. after link loss)."""
        for key in [k for k in self._active if k[0] == sysid]:
            for txn in (self._active.pop(key), *self._waiting.pop(key, ())):
                txn.fail(reason)

    def in_flight(self, sysid: int | None = None) -> list[CommandTransaction]:
        return [t for k, t in self._active.items() if sysid is None or k[0] == sysid]

    def _advance(self, key: tuple[int, int], now_s: float) -> list[ToVehicle]:
        del self._active[key]
        waiting = self._waiting.get(key)
        if not waiting:
            self._waiting.pop(key, None)
            return []
        nxt = waiting.popleft()
        return self.submit(nxt, now_s)
