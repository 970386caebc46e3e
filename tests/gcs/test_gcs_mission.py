"""The mission state machine against kinematic scripted ArduCopters on a fake clock."""

from __future__ import annotations

from dataclasses import replace

import pytest
from conftest import Net
from mission_peer import KinematicCopter
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.config import load_config
from gcs.mavlink.fleet import Fleet
from gcs.mavlink.link import LinkConfig, LinkManager
from gcs.mission import Mission, MissionPlan, Phase, formed_up, is_down, is_up, preflight_problems

CONTROL_DT_S = 0.05


class World:
    def __init__(self, *, duration_s: float = 12.0, peer_kw: dict[int, dict] | None = None,
                 peer_cls: dict[int, type[KinematicCopter]] | None = None, **plan_changes) -> None:  # fmt: skip
        cfg = load_config(None)
        self.link = LinkManager(LinkConfig())
        self.net = Net(self.link)
        self.peers = {
            v.sysid: self.net.attach(("veh", v.sysid), (peer_cls or {}).get(v.sysid, KinematicCopter)(
                v.sysid, home_ne_m=v.home_ne_m, **(peer_kw or {}).get(v.sysid, {})))
            for v in cfg.fleet.vehicles
        }  # fmt: skip
        self.fleet = Fleet(self.link, [v.sysid for v in cfg.fleet.vehicles], cfg.fleet.leader.sysid)
        receive = self.link.receive

        def receive_and_update(peer_id, data, now_s):
            msgs = receive(peer_id, data, now_s)
            for m in msgs:
                self.fleet.on_message(m, now_s)
            return msgs

        self.link.receive = receive_and_update  # type: ignore[method-assign]
        plan = replace(MissionPlan.from_config(cfg), duration_s=duration_s, **plan_changes)
        self.mission = Mission(plan, self.fleet, lambda s, spec, now: self.link.submit_command(s, spec, now))
        self.phases: list[Phase] = []

    def run(self, until_s: float, *, stop_at: Phase | None = None) -> None:
        while self.net.now_s < until_s and not self.mission.finished:
            self.net.run(self.net.now_s + CONTROL_DT_S, dt_s=CONTROL_DT_S / 2)
            out = [self.link.send_to(s, m) for s, m in self.mission.step(self.net.now_s)]
            self.net.deliver(out + self.link.data_to_send())
            if not self.phases or self.phases[-1] is not self.mission.phase:
                self.phases.append(self.mission.phase)
            if stop_at is not None and self.mission.phase is stop_at:
                return


def test_mission_flies_every_phase_in_order_and_lands():
    w = World()
    w.run(120.0)
    r = w.mission.result
    assert r is not None and r.ok, w.mission.events
    phases = [Phase(text.split()[1]) for _, text in w.mission.events if text.startswith("phase ")]
    assert phases == [Phase.CONNECT, Phase.PREFLIGHT, Phase.ARM, Phase.TAKEOFF, Phase.FORM_UP, Phase.FLY,
                        Phase.LAND, Phase.DONE]  # fmt: skip
    assert all(p.setpoints_during_takeoff == 0 for p in w.peers.values())  # waited for IN_AIR
    assert all(not p.armed and p.d >= 0.0 for p in w.peers.values())
    metrics = w.mission.metrics()
    assert set(metrics) == {2, 3}
    for m in metrics.values():
        assert m.convergence_s is not None and m.convergence_s < 6.0
        assert m.rms_m is not None and m.rms_m < 0.05
    # The followers hold their slots behind the leader, which flew north.
    leader = w.peers[1]
    assert leader.n > 3.0
    assert w.peers[2].n == pytest.approx(leader.n - 4.0, abs=0.1)
    assert w.peers[2].e == pytest.approx(leader.e + 4.0, abs=0.1)


def test_setpoints_use_type_mask_1479_in_local_ned():
    w = World()
    w.run(60.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 1.0)
    sp = w.peers[2].setpoints[-1]
    assert sp.type_mask == 1479 and sp.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED
    assert sp.target_system == 2


def test_refused_takeoff_fails_the_mission_and_every_vehicle_brakes():
    class NoTakeoff(KinematicCopter):
        def command(self, msg, now_s):
            if msg.command == mavlink2.MAV_CMD_NAV_TAKEOFF:
                return mavlink2.MAV_RESULT_FAILED
            return super().command(msg, now_s)

    w = World()
    w.peers[3].__class__ = NoTakeoff
    w.run(60.0)
    r = w.mission.result
    assert r is not None and not r.ok
    assert "vehicle 3" in r.reason and "MAV_CMD_NAV_TAKEOFF" in r.reason and "FAILED" in r.reason
    assert w.mission.phase is Phase.FAILED
    for p in w.peers.values():
        assert p.mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE  # everyone armed holds


def test_link_loss_in_flight_holds_the_others():
    w = World(duration_s=60.0)
    w.run(60.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 2.0)
    del w.net.peers[("veh", 2)]  # vehicle 2 goes silent
    w.run(w.net.now_s + 10.0)
    r = w.mission.result
    # Silence is noticed by the position check (1 s), before the HEARTBEAT timeout (3.5 s).
    assert r is not None and not r.ok and r.reason.startswith("follower 2 position telemetry stale"), r
    assert w.peers[1].mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE
    assert w.peers[3].mode_changes[-1] == mavlink2.COPTER_MODE_BRAKE


def test_failing_prearm_stops_in_preflight_naming_the_vehicle():
    w = World(peer_kw={2: {"prearm_ok": False}}, connect_timeout_s=5.0)
    w.run(20.0)
    r = w.mission.result
    assert r is not None and not r.ok
    assert "preflight" in r.reason and "vehicle 2: pre-arm checks failing" in r.reason
    assert not any(p.armed for p in w.peers.values())


def test_interrupt_lands_the_fleet():
    w = World(duration_s=60.0)
    w.run(60.0, stop_at=Phase.FLY)
    w.mission.request_land("interrupted (SIGINT)", w.net.now_s)
    w.run(w.net.now_s + 60.0)
    r = w.mission.result
    assert r is not None and not r.ok and r.interrupted and "SIGINT" in r.reason
    assert w.mission.phase is Phase.DONE
    assert all(p.mode_changes[-1] == mavlink2.COPTER_MODE_LAND and not p.armed for p in w.peers.values())


def test_interrupt_before_arming_just_stops():
    w = World()
    w.run(5.0, stop_at=Phase.PREFLIGHT)
    w.mission.request_land("interrupted (SIGINT)", w.net.now_s)
    assert w.mission.finished and w.mission.result.interrupted


def test_pure_predicates():
    assert formed_up({2: 0.1, 3: 0.2}, 0.3) and not formed_up({2: 0.1, 3: 0.4}, 0.3) and not formed_up({}, 1.0)
    w = World()
    assert preflight_problems(w.fleet)[1] == ["not heard", "formation frame unknown (leader home)"]
    w.run(1.5)
    assert preflight_problems(w.fleet) == {}
    leader = w.fleet.leader
    assert not is_up(leader, 5.0)  # on the ground
    w.run(60.0, stop_at=Phase.FORM_UP)
    assert is_up(leader, 5.0) and not is_down(leader)
    leader.landed_state = mavlink2.MAV_LANDED_STATE_TAKEOFF  # still climbing: not up whatever the altitude
    assert not is_up(leader, 5.0)


def test_status_line_shows_each_vehicles_altitude_during_takeoff_and_land():
    import re

    w = World()
    w.run(60.0, stop_at=Phase.TAKEOFF)
    w.run(w.net.now_s + 2.0)  # climbing (2 m/s; vehicle 1 starts first)
    line = w.mission.status_line(w.net.now_s)
    m = re.search(r"takeoff\s+v1 (\d+\.\d)m v2 (\d+\.\d)m v3 (\d+\.\d)m$", line)
    assert m, line
    alts = [float(a) for a in m.groups()]
    assert all(0.5 < a < 5.0 for a in alts), line  # on the way up
    assert max(abs(a + w.peers[s].d) for a, s in zip(alts, (1, 2, 3), strict=True)) < 0.6  # telemetry lags
    w.run(60.0, stop_at=Phase.LAND)
    w.run(w.net.now_s + 2.0)
    line = w.mission.status_line(w.net.now_s)
    assert re.search(r"land\s+v1 \d+\.\dm v2 \d+\.\dm v3 \d+\.\dm$", line), line
    w.run(w.net.now_s + 60.0)
    assert w.mission.phase is Phase.DONE


def test_altitudes_text_unknown_and_no_negative_zero():
    from gcs.mission import altitudes_text

    w = World()
    assert altitudes_text(w.fleet, (1, 2, 3)) == "v1 - v2 - v3 -"  # nothing heard yet
    w.net.run(1.5)  # telemetry only, no mission: on the ground
    w.peers[2].d = 0.03  # a little below home (baro noise): shown as 0.0, not -0.0
    w.net.run(2.5)
    assert altitudes_text(w.fleet, (1, 2, 3)) == "v1 0.0m v2 0.0m v3 0.0m"
