"""The ground station's mission driven over MAVLink against kinematic scripted copters, on a
fake clock: ``World`` flies the station's own core (``gcs.core.station.StationCore``, built from
the config as the station builds it) and sends what it returns, in its order."""

from __future__ import annotations

import asyncio
from typing import Any

from formation.mission import NoticeKind, Phase, Reply
from formation.mission import events as ev
from formation.mission.effects import Notice
from formation.mission.text import describe
from gcs.config import load_config
from gcs.core.station import StationCore
from tests.support.fake_net import Net
from tests.support.mission_peer import KinematicCopter

CONTROL_DT_S = 0.05


class World:
    def __init__(self, *, duration_s: float = 12.0, operator: bool = False, peer_kw: dict[int, dict] | None = None,
                 peer_cls: dict[int, type[KinematicCopter]] | None = None, config: str | None = None,
                 **plan_changes: Any) -> None:
        cfg = load_config(config)
        self.cfg = cfg
        self.core = StationCore.build(cfg, operator=operator, duration_s=duration_s, plan_changes=plan_changes)
        self.link, self.fleet, self.mission = self.core.link, self.core.fleet, self.core.mission
        self.net = Net(self.link, on_message=self.core.heard)
        self.peers = {
            v.sysid: self.net.attach(("veh", v.sysid), (peer_cls or {}).get(v.sysid, KinematicCopter)(
                v.sysid, home_ne_m=v.home_ne_m, **(peer_kw or {}).get(v.sysid, {})))
            for v in cfg.fleet.vehicles
        }
        self.phases: list[Phase] = []
        self.replies: dict[int, Reply] = {}
        self.last_request_id = 0

    def step(self) -> None:
        """One control period: the vehicles, then the station's tick."""
        self.net.run(self.net.now_s + CONTROL_DT_S, dt_s=CONTROL_DT_S / 2)
        self.net.deliver(self.core.tick(self.net.now_s))

    def run(self, until_s: float, *, stop_at: Phase | None = None) -> None:
        while self.net.now_s < until_s and not self.mission.finished:
            self.step()
            if not self.phases or self.phases[-1] is not self.mission.phase:
                self.phases.append(self.mission.phase)
            if stop_at is not None and self.mission.phase is stop_at:
                return

    def request(self, make: Any) -> Reply | None:
        """An operator request (``lambda rid: Arm(request_id=rid)``, or the event class itself);
        returns its reply if it came at once (else it lands in ``replies[last_request_id]`` later)."""
        build = make if not isinstance(make, type) else (lambda rid: make(request_id=rid))

        def factory(rid: int) -> ev.Request:
            self.last_request_id = rid
            return build(rid)

        self.ask(factory, self.net.now_s, lambda r: self.replies.__setitem__(r.request_id, r))
        return self.replies.get(self.last_request_id)

    def ask(self, make: Any, now_s: float, on_reply: Any = None) -> None:
        """A request as the station makes it for the bus bridge: to the core, its output sent at once."""
        self.net.deliver(self.core.request(make, now_s, on_reply))

    async def pump(self) -> None:
        """Keep the world running (as the station's control loop does) while a test awaits."""
        while True:
            self.step()
            await asyncio.sleep(0)

    def send(self, event: ev.Event) -> None:
        self.net.deliver(self.core.send(event, self.net.now_s))

    @property
    def notices(self) -> list[Notice]:
        return [e.notice for e in self.core.events]

    def entered(self) -> list[Phase]:
        """The phases the mission entered, in order (from its typed PHASE notices)."""
        return [Phase(n.data["phase"]) for n in self.notices if n.kind is NoticeKind.PHASE]

    def log(self) -> list[str]:
        return [describe(n) for n in self.notices]

    def failed_at(self) -> float:
        return next(e.t_s for e in self.core.events if e.notice.kind is NoticeKind.FAILED)
