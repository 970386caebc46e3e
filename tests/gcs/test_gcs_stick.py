"""The virtual stick (formation.mission.stick) through the station's core, over MAVLink to scripted
copters on a fake clock: the operator flies the leader by hand, the formation follows, and the
trajectory resumes from where the leader is."""

from __future__ import annotations

from formation.mission import NoticeKind, Nudge, Phase
from formation.mission.effects import ReplyKind


def _leader(w):
    p = w.mission.obs[w.mission.roster.leader].pose
    assert p is not None
    return p


def _nudges(w, seconds: float, **stick: float) -> list:
    """Nudges every 0.2 s for ``seconds`` (a held key); their replies."""
    out = []
    end = w.net.now_s + seconds
    while w.net.now_s < end:
        out.append(w.request(lambda rid: Nudge(request_id=rid, **stick)))
        w.run(w.net.now_s + 0.2)
    return out


def test_the_stick_flies_the_leader_and_the_trajectory_resumes_from_where_it_is(make_world) -> None:
    w = make_world(duration_s=40.0)   # the default config: a line north at 1 m/s
    w.run(80.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 4.0)
    before, t_traj = _leader(w), w.mission.flight.traj_time_s(w.net.now_s)
    replies = _nudges(w, 4.0, right_m_s=2.0)   # right (east) at 2 m/s, for 4 s
    assert {r.kind for r in replies if r is not None} == {ReplyKind.NUDGED}
    during = _leader(w)
    assert during.e_m - before.e_m > 5.0 and abs(during.vn_m_s) < 0.3   # east, and no longer north
    assert w.mission.flight.stick is not None and w.mission.flight.stick.traj_t_s == t_traj   # the clock stood still
    w.run(w.net.now_s + 0.6)   # the last nudge lapses: let go
    released = _leader(w)
    assert w.mission.flight.stick is None
    w.run(w.net.now_s + 6.0)   # the line again, from where the leader was let go
    after = _leader(w)
    assert abs(after.e_m - released.e_m) < 0.3, (released, after)   # nobody flies back west
    assert after.vn_m_s > 0.8 and after.n_m - released.n_m > 4.0
    stick = [n.data["taken"] for n in w.notices if n.kind is NoticeKind.STICK]
    assert stick == [True, False], stick
    errors = w.mission.record.latest_error_m(w.mission.roster.followers)
    assert errors and max(errors.values()) < 0.3, errors   # the followers came along
    assert w.mission.phase is Phase.FLY


def test_the_stick_is_refused_outside_the_formation(make_world) -> None:
    w = make_world(duration_s=10.0)
    w.run(5.0)
    r = w.request(lambda rid: Nudge(forward_m_s=1.0, request_id=rid))
    assert r is not None and not r.ok and r.kind is ReplyKind.WRONG_PHASE
