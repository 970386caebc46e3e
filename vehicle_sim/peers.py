"""Who a vehicle's endpoint talks to: its peers, one MAVLink channel each (as ArduPilot's) — without IO.

The configured outputs are channel 0 (stream rates SR0_*). An address becomes a learned peer with
its first valid packet, on channels 1, 2, 3 in order of arrival (every later one on 3: SR3_*); at
most MAX_LEARNED_PEERS are kept, a new one replacing the one heard least recently. Each peer has
its own parser (robust parsing), sequence counter and stream schedule. An address that is not a
peer yet (a stranger) has a parser too, for at most MAX_STRANGER_PARSERS addresses (the oldest
dropped), so junk from many addresses costs a bounded amount.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.streams import StreamSchedule

Addr = Hashable
Datagrams = list[tuple[bytes, Addr]]
"""What an endpoint sends: each datagram with the address it goes to."""
MAX_LEARNED_PEERS = 16
MAX_STRANGER_PARSERS = 64
MAX_CHANNEL = 3


def new_parser() -> mavlink2.MAVLink:
    p = mavlink2.MAVLink(None)
    p.robust_parsing = True
    return p


@dataclass(slots=True)
class Peer:
    addr: Addr
    channel: int
    configured: bool
    schedule: StreamSchedule
    parser: mavlink2.MAVLink = field(default_factory=new_parser)
    seq: int = 0
    last_rx_s: float = -math.inf   # sim s of its last valid packet


class Peers(dict[Addr, Peer]):
    """The peers by address (configured first, then in order of arrival). ``new_schedule(channel)``
    makes a new peer's stream schedule; ``forget(addr)`` is told of a learned peer replaced."""

    def __init__(self, new_schedule: Callable[[int], StreamSchedule], forget: Callable[[Addr], None]) -> None:
        super().__init__()
        self._new_schedule = new_schedule
        self._forget = forget
        self._strangers: OrderedDict[Addr, mavlink2.MAVLink] = OrderedDict()
        self._learned = 0

    def add(self, addr: Addr, channel: int, configured: bool, parser: mavlink2.MAVLink | None = None) -> Peer:
        peer = Peer(addr, channel, configured, self._new_schedule(channel), parser or new_parser())
        self[addr] = peer
        return peer

    def learn(self, addr: Addr, parser: mavlink2.MAVLink) -> Peer:
        """``addr`` (a stranger, parsed by ``parser``) sent a valid packet: a peer from now on."""
        self._strangers.pop(addr, None)
        learned = [p for p in self.values() if not p.configured]
        if len(learned) >= MAX_LEARNED_PEERS:
            oldest = min(learned, key=lambda p: p.last_rx_s)
            del self[oldest.addr]
            self._forget(oldest.addr)
        self._learned += 1
        return self.add(addr, min(self._learned, MAX_CHANNEL), configured=False, parser=parser)

    def stranger_parser(self, addr: Addr) -> mavlink2.MAVLink:
        """The parser for datagrams from ``addr``, not a peer (yet)."""
        parser = self._strangers.get(addr)
        if parser is None:
            parser = self._strangers[addr] = new_parser()
            if len(self._strangers) > MAX_STRANGER_PARSERS:
                self._strangers.popitem(last=False)
        return parser
