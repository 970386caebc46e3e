"""The MAVLink parameter protocol with ArduPilot's quirks (``AP: GCS_Param.cpp``).

Pure: fed decoded messages and sim time, returns ``(message, destination)`` pairs where the
destination is a peer address or :data:`ALL_PEERS`.

- PARAM_REQUEST_LIST: the banner (STATUSTEXT lines) to the asker, then every PARAM_VALUE
  (index 0..N−1, ``param_count`` N) to the asker, paced over ticks like ArduPilot's
  bandwidth-limited queue — never all in one burst.
- PARAM_REQUEST_READ: by index, or by name when ``param_index`` is −1; the reply echoes the
  request's index (−1 → 65535 on the wire). Unknown names or indices: no reply at all.
- PARAM_SET: unknown names and NaN/Inf values are silently ignored; a read-only parameter
  gives STATUSTEXT "Param write denied (NAME)" and its old value, both to the asker; otherwise
  the value is set and one PARAM_VALUE (index 65535) goes to every peer.
- Values are C-cast floats (an integer parameter is sent as its float value), with the
  parameter's declared MAV_PARAM_TYPE.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Hashable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.messages import BANNER, Message, statustext
from vehicle_sim.params import ParamStore

ALL_PEERS = None          # destination: every peer
INDEX_NONE = 0xFFFF       # PARAM_VALUE.param_index for "not a list reply" (−1 as uint16)
PARAMS_PER_BURST = 10     # PARAM_VALUEs per burst of a list download
BURST_INTERVAL_S = 0.01   # sim seconds between bursts (≈ 1000 params/s)

Replies = list[tuple[Message, Hashable | None]]
"""Parameter-protocol answers: each message with the peer it goes to (None: every peer)."""


class ParamProtocol:
    def __init__(self, store: ParamStore) -> None:
        self.store = store
        self._queues: dict[Hashable, deque[int]] = {}
        self._next_burst_s: dict[Hashable, float] = {}

    def value_message(self, name: str, index: int, reply_name: str | None = None) -> Message:
        d = self.store.definition(name)
        param_id = (reply_name or d.name).encode("ascii")[:16]
        return mavlink2.MAVLink_param_value_message(param_id, float(self.store[d.name]), d.ptype,
                                                    len(self.store), index)

    # --- handlers -------------------------------------------------------------------------
    def on_request_list(self, asker: Hashable, now_s: float) -> Replies:
        self._queues[asker] = deque(range(len(self.store)))
        self._next_burst_s[asker] = now_s
        return [(statustext(mavlink2.MAV_SEVERITY_INFO, line), asker) for line in BANNER]

    def on_request_read(self, msg: Message, asker: Hashable) -> Replies:
        index = msg.param_index
        if index == -1:
            name = msg.param_id
            if name not in self.store:
                return []
            return [(self.value_message(name, INDEX_NONE, reply_name=name), asker)]
        name = self.store.name_at(index) if index >= 0 else None
        if name is None:
            return []
        return [(self.value_message(name, index), asker)]

    def on_set(self, msg: Message, asker: Hashable) -> Replies:
        name, value = msg.param_id, msg.param_value
        if name not in self.store or not math.isfinite(value):
            return []
        d = self.store.definition(name)
        if d.readonly:
            return [(statustext(mavlink2.MAV_SEVERITY_WARNING, f"Param write denied ({name})"), asker),
                    (self.value_message(name, INDEX_NONE, reply_name=name), asker)]
        if not self.store.set(name, value):
            return []
        return [(self.value_message(name, INDEX_NONE, reply_name=name), ALL_PEERS)]

    def forget(self, peer: Hashable) -> None:
        self._queues.pop(peer, None)
        self._next_burst_s.pop(peer, None)

    # --- pacing ---------------------------------------------------------------------------
    def next_due_s(self) -> float:
        return min(self._next_burst_s.values()) if self._next_burst_s else math.inf

    def tick(self, now_s: float) -> Replies:
        out: Replies = []
        for peer, queue in list(self._queues.items()):
            if now_s < self._next_burst_s[peer]:
                continue
            for _ in range(min(PARAMS_PER_BURST, len(queue))):
                index = queue.popleft()
                name = self.store.name_at(index)
                if name is not None:
                    out.append((self.value_message(name, index), peer))
            if queue:
                self._next_burst_s[peer] = now_s + BURST_INTERVAL_S
            else:
                self.forget(peer)
        return out
