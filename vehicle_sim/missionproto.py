"""The MAVLink mission protocol as ArduPilot's MissionItemProtocol answers it — without IO.

:class:`MissionProtocol` answers upload, download and clear of the flight plan kept in a
:class:`~vehicle_sim.mission_store.MissionStore` (a vehicle that flies no missions, the PX4
personality, has none: an empty mission without a home item, uploads of items UNSUPPORTED).
Fence and rally (mission types 1 and 2) are not simulated: empty; an upload of zero items (a
clear) is ACCEPTED, any other UNSUPPORTED.

Upload (MISSION_COUNT): the vehicle asks for item 0, 1, … with MISSION_REQUEST (not _INT: real
ArduCopter 4.7-dev SITL, measured 2026-12-21), the next as each item arrives; an item with another seq than asked for is
answered INVALID_SEQUENCE (the upload goes on), one from another system DENIED; an item the
store refuses (mission_store.check) ends the upload with that result. After the last item:
MISSION_ACK ACCEPTED and "Flight plan received". A request is sent again after 1 s without the
item; 8 s without an item cancels the upload (OPERATION_CANCELLED). While an upload runs, another
sender's MISSION_COUNT and every download request are DENIED, CLEAR_ALL is ERROR; the same
sender's MISSION_COUNT starts it again. A count above MAX_ITEMS is NO_SPACE. Count 0 clears.
Download: MISSION_REQUEST_LIST → MISSION_COUNT (home counted); MISSION_REQUEST_INT → the item as
MISSION_ITEM_INT (MISSION_REQUEST → MISSION_ITEM), in the frames ArduPilot reports (measured):
a location above home GLOBAL_RELATIVE_ALT (3, also when uploaded as _INT), anything else — home,
DO commands — GLOBAL (0); a seq past the end → INVALID_SEQUENCE.
Every answer goes to the asker; ``now_s`` is sim time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim import messages
from vehicle_sim.messages import Message
from vehicle_sim.mission_store import MAX_ITEMS, RELATIVE_FRAMES, MissionItem, MissionStore, check
from vehicle_sim.telemetry import Home

M = mavlink2
P = TypeVar("P")

RESEND_S = 1.0       # ArduPilot: wp_recv_timeout_ms (1 s plus the link's stream slowdown)
TIMEOUT_S = 8.0      # ArduPilot: upload_timeout_ms

# The messages MissionProtocol.handle answers.
MESSAGES = frozenset({M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
                      M.MAVLINK_MSG_ID_MISSION_REQUEST, M.MAVLINK_MSG_ID_MISSION_COUNT,
                      M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL, M.MAVLINK_MSG_ID_MISSION_ITEM_INT,
                      M.MAVLINK_MSG_ID_MISSION_ITEM})
ITEMS = frozenset({M.MAVLINK_MSG_ID_MISSION_ITEM_INT, M.MAVLINK_MSG_ID_MISSION_ITEM})

@dataclass(slots=True)
class Upload(Generic[P]):
    """An upload in progress: who sends it, where requests go, what has arrived."""

    sender: tuple[int, int]      # (sysid, compid) of the uploader
    peer: P
    count: int
    items: list[MissionItem] = field(default_factory=list)
    last_rx_s: float = 0.0
    last_request_s: float = 0.0

    def request(self) -> Message:
        return M.MAVLink_mission_request_message(self.sender[0], self.sender[1], len(self.items),
                                                 M.MAV_MISSION_TYPE_MISSION)


class MissionProtocol(Generic[P]):
    """The mission protocol of one vehicle (see module docstring). ``home()``: where home is
    now (item 0 read back)."""

    def __init__(self, store: MissionStore | None, home: Callable[[], Home]) -> None:
        self.store = store
        self._home = home
        self._upload: Upload[P] | None = None
        self.dropped = 0   # items that arrived with no upload running

    def handle(self, msg: Message, peer: P, now_s: float) -> list[tuple[Message, P | None]]:
        """The answers to one message of MESSAGES from ``peer``."""
        kind = msg.mission_type
        msg_id = msg.get_msgId()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.store is None or kind != M.MAV_MISSION_TYPE_MISSION:
            return self._empty(msg, peer, kind)
        if msg_id == M.MAVLINK_MSG_ID_MISSION_COUNT:
            return self._count(msg, peer, src, now_s)
        if msg_id in ITEMS:
            return self._item(msg, peer, src, now_s)
        if self._upload is not None:   # an upload runs: no downloads, no clear
            busy = M.MAV_MISSION_ERROR if msg_id == M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL else M.MAV_MISSION_DENIED
            return [(_ack(src, busy), peer)]
        if msg_id == M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL:
            self.store.clear()
            return [(_ack(src, M.MAV_MISSION_ACCEPTED), peer)]
        if msg_id == M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
            return [(M.MAVLink_mission_count_message(*src, self.store.count(), kind), peer)]
        item = self.store.item(msg.seq, self._home())
        if item is None:
            return [(_ack(src, M.MAV_MISSION_INVALID_SEQUENCE), peer)]
        return [(_item_message(item, msg.seq, src, msg_id == M.MAVLINK_MSG_ID_MISSION_REQUEST_INT), peer)]

    def tick(self, now_s: float) -> list[tuple[Message, P | None]]:
        """An upload's resent request or its timeout, when due."""
        up = self._upload
        if up is None:
            return []
        if now_s - up.last_rx_s > TIMEOUT_S:
            self._upload = None
            return [(_ack(up.sender, M.MAV_MISSION_OPERATION_CANCELLED), up.peer)]
        if now_s - up.last_request_s > RESEND_S:
            up.last_request_s = now_s
            return [(up.request(), up.peer)]
        return []

    def next_due_s(self) -> float:
        up = self._upload
        if up is None:
            return float("inf")
        return min(up.last_rx_s + TIMEOUT_S, up.last_request_s + RESEND_S)

    # ------------------------------------------------------------------ upload
    def _count(self, msg: Message, peer: P, src: tuple[int, int], now_s: float) -> list[tuple[Message, P | None]]:
        up = self._upload
        if up is not None and up.sender != src:
            return [(_ack(src, M.MAV_MISSION_DENIED), peer)]
        self._upload = None
        if msg.count > MAX_ITEMS:
            return [(_ack(src, M.MAV_MISSION_NO_SPACE), peer),
                    (messages.statustext(M.MAV_SEVERITY_WARNING, f"Only {MAX_ITEMS} items are supported"), None)]
        if msg.count == 0:
            assert self.store is not None
            self.store.clear()
            return [(_ack(src, M.MAV_MISSION_ACCEPTED), peer)]
        up = Upload(src, peer, msg.count, last_rx_s=now_s, last_request_s=now_s)
        self._upload = up
        return [(up.request(), peer)]

    def _item(self, msg: Message, peer: P, src: tuple[int, int], now_s: float) -> list[tuple[Message, P | None]]:
        up = self._upload
        if up is None:
            self.dropped += 1   # ArduPilot: no upload running, no answer
            return []
        if msg.seq != len(up.items):
            return [(_ack(src, M.MAV_MISSION_INVALID_SEQUENCE), peer)]
        if src != up.sender:
            return [(_ack(src, M.MAV_MISSION_DENIED), peer)]
        item = MissionItem.from_message(msg)
        result = M.MAV_MISSION_ACCEPTED if msg.seq == 0 else check(item)   # item 0 (home) is not kept
        if result != M.MAV_MISSION_ACCEPTED:
            self._upload = None
            return [(_ack(src, result), peer)]
        up.items.append(item)
        up.last_rx_s = up.last_request_s = now_s
        if len(up.items) < up.count:
            return [(up.request(), peer)]
        self._upload = None
        assert self.store is not None
        self.store.replace(up.items)
        return [(_ack(src, M.MAV_MISSION_ACCEPTED), peer),
                (messages.statustext(M.MAV_SEVERITY_INFO, "Flight plan received"), None)]

    # ------------------------------------------------------------------ no store / fence / rally
    def _empty(self, msg: Message, peer: P, kind: int) -> list[tuple[Message, P | None]]:
        """A mission type this vehicle keeps nothing of: empty (ArduCopter's mission without a
        store still has home as item 0)."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        msg_id = msg.get_msgId()
        if msg_id == M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
            return [(M.MAVLink_mission_count_message(*src, 0, kind), peer)]
        if msg_id == M.MAVLINK_MSG_ID_MISSION_COUNT:
            result = M.MAV_MISSION_ACCEPTED if msg.count == 0 else M.MAV_MISSION_UNSUPPORTED
            return [(_ack(src, result, kind), peer)]
        if msg_id == M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL:
            return [(_ack(src, M.MAV_MISSION_ACCEPTED, kind), peer)]
        if msg_id in ITEMS:
            self.dropped += 1
            return []
        return [(_ack(src, M.MAV_MISSION_INVALID_SEQUENCE, kind), peer)]


def _ack(dest: tuple[int, int], result: int, kind: int = M.MAV_MISSION_TYPE_MISSION) -> Message:
    return M.MAVLink_mission_ack_message(dest[0], dest[1], result, kind)


def _item_message(item: MissionItem, seq: int, dest: tuple[int, int], as_int: bool) -> Message:
    current = 0
    frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT if item.frame in RELATIVE_FRAMES else M.MAV_FRAME_GLOBAL
    args = (dest[0], dest[1], seq, frame, item.command, current, item.autocontinue, item.param1, item.param2,
            item.param3, item.param4)
    if as_int:
        return M.MAVLink_mission_item_int_message(*args, item.x, item.y, item.z, M.MAV_MISSION_TYPE_MISSION)
    return M.MAVLink_mission_item_message(*args, item.lat_deg, item.lon_deg, item.z, M.MAV_MISSION_TYPE_MISSION)

