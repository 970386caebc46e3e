"""The source addresses the link knows: one codec each, bounded against a flood. Sans-IO.

A *peer* is one transport endpoint (a UDP address, a TCP connection, a serial port); its
``PeerCodec`` keeps its parser state and our sequence number towards it. Endpoints the shell
registers (``add``) are kept for good; the others (any source that sent us a packet) are
forgotten least recently heard first once ``max_peers`` are known, except a vehicle's owner.
With signing, each peer gets the next link id (as MAVLink signing wants one per link).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator

from gcs.mavlink.codec import Message, PeerCodec
from gcs.mavlink.drops import PeerId
from mavwire import Signing
from mavwire.framing import Framer

MAX_FORWARDED_SOURCES = 16  # stations whose packets signed_copy re-signs: a handful; never unbounded


class PeerTable:
    """Peer id → codec. ``owners()`` names the peers that own a vehicle (never evicted)."""

    def __init__(self, *, own_system: int, own_component: int, signing: Signing | None, max_peers: int,
                 owners: Callable[[], set[PeerId]]) -> None:
        self.own_system = own_system
        self.own_component = own_component
        self.signing = signing
        self.max_peers = max_peers
        self._owners = owners
        self.codecs: dict[PeerId, PeerCodec] = {}
        self.pinned: set[PeerId] = set()  # endpoints registered by the shell: never evicted
        self._unsigned_ok: set[PeerId] = set()  # trusted peers whose packets skip the signing check
        # (sysid, compid) -> framer and sequence numbers for signed_copy
        self._forward: dict[tuple[int, int], tuple[Framer, Iterator[int]]] = {}
        self._seen_s: dict[PeerId, float] = {}
        self._next_link_id = 0
        self.evicted = 0

    def add(self, peer_id: PeerId, now_s: float) -> PeerCodec:
        """Register an endpoint before hearing from it (kept for good)."""
        self.pinned.add(peer_id)
        return self.get(peer_id, now_s)

    def get(self, peer_id: PeerId, now_s: float) -> PeerCodec:
        """``peer_id``'s codec, made on first use (evicting another source if the table is full)."""
        codec = self.codecs.get(peer_id)
        if codec is None:
            if len(self.codecs) >= self.max_peers:
                self._evict_one()
            signing = None if peer_id in self._unsigned_ok else self.signing
            codec = PeerCodec(src_system=self.own_system, src_component=self.own_component,
                              signing=signing, link_id=self._next_link_id & 0xFF)
            self._next_link_id += 1
            self.codecs[peer_id] = codec
        self._seen_s[peer_id] = now_s
        return codec

    def _evict_one(self) -> None:
        """Forget the least recently heard source that is neither an endpoint nor a vehicle's."""
        keep = self.pinned | self._owners()
        candidates = [p for p in self.codecs if p not in keep]
        if not candidates:
            return
        victim = min(candidates, key=lambda p: self._seen_s.get(p, -math.inf))
        del self.codecs[victim]
        self._seen_s.pop(victim, None)
        self.evicted += 1

    def accept_unsigned_from(self, peer_id: PeerId) -> None:
        """Skip the signing check for ``peer_id`` (a trusted station that cannot sign)."""
        self._unsigned_ok.add(peer_id)
        codec = self.codecs.get(peer_id)
        if codec is not None:
            codec.signing = None

    def signed_copy(self, msg: Message, via: PeerId, now_s: float) -> bytes:
        """``msg`` packed again and signed with our key on ``via``'s link id, keeping its source
        sysid/compid. Without signing: ``msg``'s own bytes."""
        if self.signing is None:
            return bytes(msg.get_msgbuf())
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        fwd = self._forward.get(src)
        if fwd is None:
            if len(self._forward) >= MAX_FORWARDED_SOURCES:
                self._forward.clear()
            fwd = self._forward[src] = (Framer(*src), itertools.count())
        framer, seq = fwd
        return framer.frame(msg, next(seq), self.signing, self.get(via, now_s).link_id)
