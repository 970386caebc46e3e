"""A fake network: a LinkManager wired to scripted vehicles, time moving only in ``run``."""

from __future__ import annotations

from collections.abc import Callable, Hashable

from gcs.mavlink.codec import Message
from gcs.mavlink.link import LinkManager, Outgoing
from tests.support.scripted_peer import ScriptedVehicle


class Net:
    """Connects a LinkManager to scripted vehicles by peer id; time only moves in ``run``."""

    def __init__(self, link: LinkManager, on_message: Callable[[Message, float], None] | None = None) -> None:
        self.link = link
        self.on_message = on_message  # sees every decoded message (e.g. Fleet.on_message)
        self.peers: dict[Hashable, list[ScriptedVehicle]] = {}
        self.sent: list[Outgoing] = []
        self.now_s = 0.0
        self.heartbeats = True
        self._last_heartbeat_s = -1e9

    def attach(self, peer_id: Hashable, vehicle: ScriptedVehicle) -> ScriptedVehicle:
        self.peers.setdefault(peer_id, []).append(vehicle)
        return vehicle

    def deliver(self, outgoing: list[Outgoing]) -> None:
        self.sent.extend(outgoing)
        for peer_id, data in outgoing:
            for vehicle in self.peers.get(peer_id, []):
                reply = vehicle.receive(data, self.now_s)
                if reply:
                    self._receive(peer_id, reply, self.now_s)

    def _receive(self, peer_id: Hashable, data: bytes, now_s: float) -> None:
        msgs = self.link.receive(peer_id, data, now_s)
        if self.on_message is not None:
            for m in msgs:
                self.on_message(m, now_s)

    def step(self, now_s: float, *, heartbeat: bool = False) -> None:
        self.now_s = now_s
        for peer_id, vehicles in self.peers.items():
            for vehicle in vehicles:
                data = (vehicle.heartbeat() if heartbeat and self.heartbeats else b"") + vehicle.tick(now_s)
                if data:
                    self._receive(peer_id, data, now_s)
        self.deliver(self.link.tick(now_s))
        self.deliver(self.link.data_to_send())

    def run(self, until_s: float, dt_s: float = 0.01) -> None:
        """Advance the fake clock by ``dt_s`` steps; vehicles send HEARTBEAT at 1 Hz."""
        while self.now_s + dt_s <= until_s + 1e-9:
            t = round(self.now_s + dt_s, 6)
            beat = t - self._last_heartbeat_s >= 1.0 - 1e-9
            if beat:
                self._last_heartbeat_s = t
            self.step(t, heartbeat=beat)

    def sent_to(self, peer_id: Hashable) -> list[Outgoing]:
        return [o for o in self.sent if o.peer_id == peer_id]
