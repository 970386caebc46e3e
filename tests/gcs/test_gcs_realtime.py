"""The station's real-time watch (gcs.core.realtime): one overload notice once spawned vehicles
have been behind the requested speedup for a few (wall) seconds, with the remedy; the estimate
only, without the remedy, for real vehicles; said again only after the fleet kept time a while."""

from __future__ import annotations

import pytest

from formation.mission.effects import NoticeKind, Severity
from formation.mission.text import describe
from gcs.bus.bridge import vehicle_state
from gcs.core.realtime import BEHIND_FOR_WALL_S, REARM_WALL_S, RealTimeWatch
from tests.gcs.mission_world import World
from tests.support.mission_peer import KinematicCopter


def run(watch: RealTimeWatch, rates: dict[int, float | None], t0: float, wall_s: float):
    """check() once a wall second for ``wall_s``; the notices it gave."""
    out = []
    t = t0
    while t < t0 + wall_s * watch.speedup:
        n = watch.check(rates, t)
        if n is not None:
            out.append((t, n))
        t += watch.speedup
    return out


@pytest.mark.parametrize("speedup", [1.0, 0.5, 5.0])
def test_said_once_after_the_hold_with_the_remedy(speedup: float) -> None:
    w = RealTimeWatch(speedup, spawned=True)
    assert run(w, {1: 1.0, 2: 1.0, 3: None}, 0.0, 20.0) == []
    said = run(w, {1: 1.0, 2: 0.95, 3: 0.93}, 20.0 * speedup, 30.0)
    assert len(said) == 1
    t, n = said[0]
    assert t - 20.0 * speedup == pytest.approx(BEHIND_FOR_WALL_S * speedup)
    assert n.kind is NoticeKind.BEHIND_REAL_TIME and n.severity is Severity.WARNING
    assert n.data["sysids"] == [2, 3] and n.data["slowest"] == pytest.approx(0.93 * speedup)
    text = describe(n)
    assert "2 of 3 vehicles (2, 3)" in text and "fewer vehicles" in text
    assert f"--speedup {speedup / 2:g}" in text and "spawn_nice" in text and "\n" not in text
    assert w.worst[3] == pytest.approx(0.93 * speedup) and w.rtf(1) == pytest.approx(speedup)


def test_a_short_dip_is_not_said() -> None:
    w = RealTimeWatch(1.0, spawned=True)
    assert run(w, {1: 0.9}, 0.0, BEHIND_FOR_WALL_S - 1.0) == []
    assert run(w, {1: 1.0}, 10.0, 5.0) == []
    assert run(w, {1: 0.9}, 20.0, BEHIND_FOR_WALL_S - 1.0) == []


def test_within_the_threshold_is_not_behind() -> None:
    w = RealTimeWatch(2.0, spawned=True)
    assert run(w, {1: 0.985, 2: 1.0}, 0.0, 60.0) == []  # 1.97x of 2x: within 0.98


def test_real_vehicles_get_the_estimate_without_a_remedy() -> None:
    w = RealTimeWatch(1.0, spawned=False)
    (_, n), = run(w, {7: 0.9}, 0.0, 10.0)
    text = describe(n)
    assert "vehicle 7" in text and "0.90x" in text
    assert "spawn_nice" not in text and "--speedup" not in text and "fewer" not in text


def test_said_again_only_after_the_fleet_kept_time() -> None:
    w = RealTimeWatch(1.0, spawned=True)
    assert len(run(w, {1: 0.9}, 0.0, 10.0)) == 1
    assert run(w, {1: 1.0}, 10.0, REARM_WALL_S - 5.0) == []
    assert run(w, {1: 0.9}, 40.0, 10.0) == []  # not re-armed yet: kept time too briefly
    assert run(w, {1: 1.0}, 50.0, REARM_WALL_S + 2.0) == []
    assert len(run(w, {1: 0.9}, 100.0, 10.0)) == 1
    assert w.report()["behind_said"] == 2


class SlowClockCopter(KinematicCopter):
    """A copter whose telemetry clock (time_boot_ms) runs at 0.9 of the station's: a simulator
    that cannot keep up."""

    def telemetry(self, msg_id, now_s):
        return super().telemetry(msg_id, now_s * 0.9)


def test_the_station_core_estimates_every_vehicle_and_says_when_one_falls_behind() -> None:
    world = World(duration_s=30.0, peer_cls={3: SlowClockCopter})
    world.run(20.0)
    behind = [e for e in world.core.events if e.notice.kind is NoticeKind.BEHIND_REAL_TIME]
    assert len(behind) == 1 and behind[0].notice.data["sysids"] == [3], world.log()
    # Half a window to estimate, then behind for BEHIND_FOR_WALL_S: said within ~7 s of its first telemetry.
    assert BEHIND_FOR_WALL_S + 3.0 <= behind[0].t_s <= BEHIND_FOR_WALL_S + 5.0, behind
    rtf = world.core.realtime
    assert rtf.rtf(3) == pytest.approx(0.9, abs=0.01)
    assert rtf.rtf(1) == pytest.approx(1.0, abs=0.01) and rtf.rtf(2) == pytest.approx(1.0, abs=0.01)
    state = vehicle_state(world.fleet, 3, world.net.now_s)
    assert state.link.rtf == pytest.approx(0.9, abs=0.01)
    assert "spawn_nice" not in describe(behind[0].notice)  # not spawned by this station
    assert world.core.realtime.report()["lowest"]["3"] == pytest.approx(0.9, abs=0.02)
