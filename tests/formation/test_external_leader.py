"""A leader the mission does not command (``[trajectory] kind = "external"``), offline: the leader
flies its own AUTO mission (``formation.offline_leader``), the mission takes off the followers once
it flies, they follow it, and the plan says what they do when it lands."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import formation.offline as offline
from formation.mission.effects import Command, LandCause, NoticeKind, Setpoint
from formation.mission.observation import NotReady
from formation.offline import OfflineError, simulate
from formation.offline_leader import OfflineLeaderError, mission_items
from formation.route.files import read_mission_file
from formation.scenario import load_scenario
from formation.trajectory import TrajectoryConfig

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "external_square.toml"
LEADER = 1


@pytest.fixture
def sent(monkeypatch: pytest.MonkeyPatch) -> list:
    """Every effect the mission handed the offline shell."""
    out: list = []
    apply = offline.InProcessLink.apply

    def recording(self, effects):
        out.extend(effects)
        return apply(self, effects)
    monkeypatch.setattr(offline.InProcessLink, "apply", recording)
    return out


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(CONFIG)


def test_the_followers_follow_a_leader_flying_its_own_mission_and_land_when_it_lands(scenario, sent) -> None:
    r = simulate(scenario)
    # Nothing went to the leader: no mode, arm, take-off, land, no setpoint.
    assert not [e for e in sent if isinstance(e, Command | Setpoint) and e.sysid == LEADER]
    followers_cmds = {e.action.kind.value for e in sent if isinstance(e, Command)}
    assert {"arm", "takeoff", "land"} <= followers_cmds, followers_cmds
    notices = [e.notice for e in r.events]
    waited = [n for n in notices if n.kind is NoticeKind.WAITING]
    assert any(n.data["problems"].get(LEADER) == (NotReady.NOT_AIRBORNE,) for n in waited), waited
    assert any(n.kind is NoticeKind.LANDING and n.data["cause"] is LandCause.LEADER_LANDED for n in notices)
    finished = next(n for n in notices if n.kind is NoticeKind.FINISHED)
    assert finished.data["ok"] and finished.data["landed"] == 2, finished
    # The leader flew its square by itself (40 m legs), the followers around it.
    lead = r.vehicles[LEADER]
    assert 39.0 < lead.n_m.max() < 42.0 and 39.0 < lead.e_m.max() < 42.0
    departs = lead.t_s[np.argmax(np.hypot(lead.n_m - lead.n_m[0], lead.e_m - lead.e_m[0]) > 0.1)]
    for s, f in r.followers.items():
        err = np.hypot(f.ex_m, f.ey_m)
        hover = (f.t_s > departs - 3.0) & (f.t_s < departs - 0.5)   # formed up about the hovering leader
        assert hover.sum() >= 40 and err[hover].max() < 0.1, (s, err[hover].max())
        assert err.max() < 10.0, (s, err.max())   # through the corners too (outer follower ~8 m)
        assert np.abs(f.epsi_rad).max() < 0.1, s   # the followers' noses follow the leader's


def test_a_leader_landing_holds_the_followers_when_the_plan_says_so(scenario) -> None:
    sc = replace(scenario, formation=replace(scenario.formation, leader_landed="hold"))
    with pytest.raises(OfflineError, match="leader 1") as e:
        simulate(sc)
    assert "landing" in str(e.value) or "on the ground" in str(e.value), e.value


def test_the_offline_simulator_needs_the_leaders_own_mission(scenario) -> None:
    sc = replace(scenario, sim=replace(scenario.sim, leader_mission=None))
    with pytest.raises(OfflineError, match=r"\[sim\] leader_mission"):
        simulate(sc)


def test_a_mission_item_auto_does_not_fly_is_refused_by_name(tmp_path: Path) -> None:
    text = (CONFIG.parent / "missions" / "leader_square.waypoints").read_text().replace("\t0\t3\t21\t", "\t0\t3\t31\t")
    bad = tmp_path / "bad.waypoints"
    bad.write_text(text)
    with pytest.raises(OfflineLeaderError, match=r"item 8 \(line 10\)"):
        mission_items(read_mission_file(bad))


def test_kind_external_takes_no_trajectory_parameters() -> None:
    assert TrajectoryConfig(kind="external").kind == "external"
    with pytest.raises(ValueError, match="speed_m_s is not a parameter of kind 'external'"):
        TrajectoryConfig(kind="external", speed_m_s=2.0)


def test_a_leader_that_never_takes_off_times_the_preflight_out(scenario, monkeypatch) -> None:
    # Its flyer never starts the mission: nothing is armed, and the preflight says what it waited for.
    monkeypatch.setattr(offline.LeaderFlyer, "tick", lambda self, now_s: None)
    with pytest.raises(OfflineError, match="vehicle 1: not airborne yet"):
        simulate(replace(scenario, gcs={**scenario.gcs, "preflight_timeout_s": 20.0}))


def test_the_virtual_stick_does_not_fly_a_leader_that_flies_itself(scenario) -> None:
    from formation.mission import AUTOMATIC, Mission, Nudge, Phase
    from formation.mission.effects import Reply, ReplyKind
    from formation.mission.stick import on_nudge
    from formation.offline_setup import mission_plan

    m = Mission(mission_plan(scenario), AUTOMATIC)
    m.phase = Phase.FLY   # as if flying the formation: the leader is still its own pilot's
    on_nudge(m, [], Nudge(forward_m_s=1.0, request_id=7), 0.0)
    (reply,) = [e for e in m._out if isinstance(e, Reply)]
    assert not reply.ok and reply.kind is ReplyKind.LEADER_EXTERNAL and m.flight.stick is None


def test_feeding_the_leaders_velocity_alone_keeps_the_followers_closer_round_auto_corners(scenario) -> None:
    """The square's corners: the leader's nose swings at up to 60°/s; fed forward to the slots, that
    swing carries the outer follower metres outward (the config feeds the velocity alone)."""
    assert scenario.formation.external_turn_feedforward is False
    swung = replace(scenario, formation=replace(scenario.formation, external_turn_feedforward=True))
    worst = {}
    for label, sc in (("velocity", scenario), ("turn", swung)):
        r = simulate(sc)
        worst[label] = max(float(np.hypot(f.ex_m, f.ey_m).max()) for f in r.followers.values())
    assert worst["velocity"] < 0.6 * worst["turn"], worst


def test_the_turn_the_slots_swing_with_is_the_first_two_rows_only() -> None:
    from formation.kinematics import error_drift

    paper = error_drift((1.0, 2.0, 0.1), (-4.0, -4.0), (5.0, 0.0), 0.5)
    alone = error_drift((1.0, 2.0, 0.1), (-4.0, -4.0), (5.0, 0.0), 0.5, turn_rate_rad_s=0.0)
    assert paper == (2.0 * 0.5 + 5.0 - 0.5 * -4.0, -1.0 * 0.5 + 0.0 + 0.5 * -4.0, -0.5)
    assert alone == (5.0, 0.0, -0.5)   # no swing, no error-frame rotation; the yaw still follows


def test_a_leader_mission_that_is_not_there_is_a_config_error(tmp_path: Path) -> None:
    text = CONFIG.read_text().replace('"missions/leader_square.waypoints"', '"missions/nope.waypoints"')
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    from formation.config import ConfigError

    with pytest.raises(ConfigError, match=r"sim.*leader_mission: file .*nope.waypoints: not found"):
        load_scenario(bad)
