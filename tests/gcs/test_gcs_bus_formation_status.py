"""The bus FormationStatus agrees with the report: RMS as metrics.json computes it (after
settle_s), RMS since formation start, and a formation timer that stops when the flight ends."""

from __future__ import annotations

import math

import pytest

from formation.metrics import RunningRms
from formation.mission import Phase
from formation.shapes import ShapeConfig
from gcs.bus.bridge import StationBridge
from gcs.bus.schema import FormationStatus


def bridge_for(w) -> StationBridge:
    return StationBridge(w.core, lambda: w.net.now_s, request=w.ask, shape=ShapeConfig(kind="v", spacing_m=4.0))


def test_settled_rms_is_the_metrics_rms_and_the_timer_stops_after_the_flight(make_world):
    w = make_world(duration_s=12.0)
    b = bridge_for(w)
    w.run(60.0, stop_at=Phase.FORM_UP)
    early = b.formation_status()
    assert early.rms_settled_m is None and all(f.rms_settled_m is None for f in early.followers)
    w.run(60.0, stop_at=Phase.FLY)
    while w.mission.phase is Phase.FLY:
        w.step()
        status = b.formation_status()  # polled at the station's rate, as the bus does
    assert w.mission.phase is Phase.LAND
    metrics = w.mission.metrics()
    final = b.formation_status()
    assert FormationStatus.from_json(final.to_json()) == final
    assert final.settle_s == w.mission.plan.settle_s
    for f in final.followers:
        assert f.rms_settled_m == pytest.approx(metrics[f.sysid].rms_m, rel=1e-9)
        assert f.rms_m >= f.rms_settled_m  # since start includes the form-up transient
    fleet = math.sqrt(sum(metrics[s].rms_m ** 2 for s in metrics) / len(metrics))
    assert final.rms_settled_m == pytest.approx(fleet, rel=1e-9)
    # The formation timer counted the fly phase (the 12 s from formation start less the form-up)
    # and stays there through the landing.
    m = w.mission
    assert m.fly_start_s is not None and m.formation_start_s is not None
    assert final.elapsed_s == pytest.approx(m.formation_start_s + 12.0 - m.fly_start_s, abs=0.1)
    assert status.elapsed_s <= final.elapsed_s + 1e-9
    w.run(w.net.now_s + 10.0)
    later = b.formation_status()
    assert later.elapsed_s == final.elapsed_s and later.phase in ("land", "done")


def test_running_rms_settle_threshold(make_world):
    w = make_world(duration_s=12.0)
    w.run(60.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 4.0)
    rec = w.mission.record
    whole, never = RunningRms(), RunningRms()
    assert whole.update(rec, rec.t_s, rec.errors, 0.0) == pytest.approx(whole.settled)  # settle 0: the same figure
    never.update(rec, rec.t_s, rec.errors, 1e9)
    assert never.settled == {}


def test_set_shape_takes_the_same_names_as_the_config():
    from formation.shapes import SHAPE_ALIASES, Offset, offsets_for
    from gcs.bus.bridge import BridgeError, shape_offsets
    from gcs.bus.schema import CommandRequest

    base = ShapeConfig(kind="v", spacing_m=4.0)
    current = [Offset(-4, 4), Offset(-4, -4)]
    for name, kind in [*SHAPE_ALIASES.items(), ("line_abreast", "line_abreast"), ("Diamond", "diamond")]:
        label, offs = shape_offsets(CommandRequest("set_shape", shape=name), base, 2, current)
        assert label == kind and offs == offsets_for(ShapeConfig(kind=kind, spacing_m=4.0), 2)
    with pytest.raises(BridgeError) as err:
        shape_offsets(CommandRequest("set_shape", shape="blob"), base, 2, current)
    assert str(err.value) == ("set_shape: unknown shape 'blob'; one of paper, v (vee, wedge), line_abreast "
                              "(line, abreast, line-abreast), column (file, single_file), diamond "
                              "(or offsets x,y per follower)")


def test_the_closest_pair_is_on_the_bus_live_and_the_tui_header_shows_it(make_world):
    from gcs.tui.render import formation_header

    w = make_world(duration_s=12.0)
    b = bridge_for(w)
    on_ground = b.formation_status()
    assert on_ground.closest is None and on_ground.closest_run is None  # nobody airborne yet
    w.run(60.0, stop_at=Phase.FLY)
    w.run(w.net.now_s + 2.0)
    status = b.formation_status()
    assert FormationStatus.from_json(status.to_json()) == status
    assert status.safety_radius_m == w.mission.plan.safety_radius_m and status.interventions == {}
    c, run_min = status.closest, status.closest_run
    assert c is not None and run_min is not None and run_min.distance_m <= c.distance_m
    # The closest pair now is what the station observes.
    obs = w.mission.obs
    poses = {s: obs[s].pose for s in (c.a, c.b)}
    assert c.distance_m == pytest.approx(math.dist(poses[c.a][:3], poses[c.b][:3]), abs=0.5)
    header = formation_header(status, 200).plain
    assert f"closest {c.a}–{c.b} {c.distance_m:.1f} m" in header and "run min " in header
    inside = FormationStatus.from_dict({**status.to_dict(), "safety_radius_m": 50.0, "interventions": {"3": 7}})
    text = formation_header(inside, 200)
    assert "filter 3:7" in text.plain
    assert any("red" in str(span.style) for span in text.spans)  # inside the radius: drawn red
