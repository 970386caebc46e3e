"""The ground station's mission driven over MAVLink against kinematic scripted copters, on a
fake clock: ``World`` wires LinkManager + Fleet + MissionDriver as the station does."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from typing import Any

from formation.mission import AUTOMATIC, OPERATOR, Mission, NoticeKind, Phase, Reply
from formation.mission import events as ev
from formation.mission.effects import Notice
from formation.mission.text import describe
from gcs.config import load_config
from gcs.mavlink.driver import MissionDriver
from gcs.mavlink.fleet import Fleet
from gcs.mavlink.link import LinkConfig, LinkManager
from tests.support.fake_net import Net
from tests.support.mission_peer import KinematicCopter

CONTROL_DT_S = 0.05


class World:
    def __init__(self, *, duration_s: float = 12.0, operator: bool = False, peer_kw: dict[int, dict] | None = None,
                 peer_cls: dict[int, type[KinematicCopter]] | None = None, config: str | None = None,
                 **plan_changes: Any) -> None:
        cfg = load_config(config)
        self.cfg = cfg
        self.link = LinkManager(LinkConfig())
        self.fleet = Fleet(self.link, [v.sysid for v in cfg.fleet.vehicles], cfg.fleet.leader.sysid)
        self.net = Net(self.link, on_message=self.fleet.on_message)
        self.peers = {
            v.sysid: self.net.attach(("veh", v.sysid), (peer_cls or {}).get(v.sysid, KinematicCopter)(
                v.sysid, home_ne_m=v.home_ne_m, **(peer_kw or {}).get(v.sysid, {})))
            for v in cfg.fleet.vehicles
        }
        plan = replace(cfg.mission_plan(), duration_s=duration_s, **plan_changes)
        self.mission = Mission(plan, OPERATOR if operator else AUTOMATIC)
        self.driver = MissionDriver(self.mission, self.fleet, after_effects=self._flush)
        self.phases: list[Phase] = []
        self.replies: dict[int, Reply] = {}

    def _flush(self) -> None:
        out = [self.link.send_to(s, m) for s, m in self.driver.pop_setpoints()]
        self.net.deliver(out + self.link.data_to_send())

    def step(self) -> None:
        """One control period: the vehicles, then the station's tick."""
        self.net.run(self.net.now_s + CONTROL_DT_S, dt_s=CONTROL_DT_S / 2)
        out = [self.link.send_to(s, m) for s, m in self.driver.tick(self.net.now_s)]
        self.net.deliver(out + self.link.data_to_send())

    def run(self, until_s: float, *, stop_at: Phase | None = None) -> None:
        while self.net.now_s < until_s and not self.mission.finished:
            self.step()
            if not self.phases or self.phases[-1] is not self.mission.phase:
                self.phases.append(self.mission.phase)
            if stop_at is not None and self.mission.phase is stop_at:
                return

    def request(self, make: Any) -> Reply | None:
        """An operator request (``lambda rid: Arm(request_id=rid)``, or the event class itself);
        returns its reply if it came at once (else it lands in ``replies`` later)."""
        factory = make if not isinstance(make, type) else (lambda rid: make(request_id=rid))
        rid = self.driver.request(factory, self.net.now_s, lambda r: self.replies.__setitem__(r.request_id, r))
        return self.replies.get(rid)

    async def pump(self) -> None:
        """Keep the world running (as the station's control loop does) while a test awaits."""
        while True:
            self.step()
            await asyncio.sleep(0)

    def send(self, event: ev.Event) -> None:
        self.driver.send(event, self.net.now_s)

    @property
    def notices(self) -> list[Notice]:
        return [e.notice for e in self.driver.events]

    def entered(self) -> list[Phase]:
        """The phases the mission entered, in order (from its typed PHASE notices)."""
        return [Phase(n.data["phase"]) for n in self.notices if n.kind is NoticeKind.PHASE]

    def log(self) -> list[str]:
        return [describe(n) for n in self.notices]

    def failed_at(self) -> float:
        return next(e.t_s for e in self.driver.events if e.notice.kind is NoticeKind.FAILED)
