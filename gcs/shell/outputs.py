"""``--out``: other ground stations (QGC, MAVProxy) served both ways, as MAVProxy's outputs are.

Every packet a configured vehicle sends goes to each output unchanged; what an output sends to a
vehicle (parameters, commands, missions) goes to that vehicle's link, unmodified, and broadcast
(target 0 or none) to every vehicle. The formation goes on; a vehicle the other station takes
over leaves its mode, and the mission holds the others as for any such change. With signing on
only what that station signed with the key gets here (the link drops the rest, with a warning),
so an output cannot command the fleet without the key. ``commands`` (``link.out_commands``):
``"signed"`` (the default), ``"none"`` (watch only: nothing is forwarded, said once per output)
or ``"any"`` (trusted though it cannot sign: its packets are taken unsigned and signed on their
way to the vehicles).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

from gcs.mavlink.codec import Message
from gcs.mavlink.fleet import Fleet
from gcs.mavlink.link import LinkManager, Outgoing
from gcs.shell.udp import UdpLink


class OutStations:
    def __init__(self, addrs: list[tuple[str, int]], commands: str, link: LinkManager, fleet: Fleet, udp: UdpLink,
                 say: Callable[[str], None]) -> None:
        self.addrs = addrs
        self.commands = commands
        self.link = link
        self.fleet = fleet
        self.udp = udp
        self.say = say
        self._ignored: set[Hashable] = set()  # outputs told once that nothing they send is forwarded
        if commands == "any":
            for addr in addrs:
                link.accept_unsigned_from(addr)

    def forward(self, msg: Message) -> None:
        """A vehicle's message, to every output."""
        transport = self.udp.transport
        if msg.get_srcSystem() in self.fleet.proxies and transport is not None:
            buf = bytes(msg.get_msgbuf())
            for addr in self.addrs:
                transport.sendto(buf, addr)

    def route(self, peer_id: Hashable, msg: Message) -> None:
        """A message from ``peer_id``: if an output sent it, to the vehicles it is for."""
        if peer_id not in self.addrs or msg.get_srcSystem() in self.fleet.proxies:
            return
        if self.commands == "none":
            if peer_id not in self._ignored:
                self._ignored.add(peer_id)
                self.say(f"[gcs] warning: --out {peer_id!r} sends {msg.get_type()}: not forwarded "
                         f"(link.out_commands = none)")
            return
        target = getattr(msg, "target_system", 0)
        sysids = [target] if target else self.fleet.sysids
        buf = self.link.signed_copy(msg, peer_id) if self.commands == "any" else bytes(msg.get_msgbuf())
        for s in sysids:
            vehicle = self.link.vehicles.get(s)
            if vehicle is not None:
                self.udp.flush([Outgoing(vehicle.peer_id, buf)])


__all__ = ["OutStations"]
