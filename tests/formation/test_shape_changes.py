"""The plan's schedule of shape changes (``[[formation.changes]]``): loaded strictly (the key and
the file named, exit 2), flown through the same path as the operator's set_shape, at the flight's
own clock (the trajectory's time), offline and by the gcs's mission alike."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from formation.config import ConfigError
from formation.mission.effects import NoticeKind
from formation.offline import simulate
from formation.scenario import load_scenario, scenario_from_mapping
from formation.shapes import Offset, ShapeConfig, offsets_for
from gcs.cli import main
from gcs.config import load_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

BASE = """
[gcs]
duration_s = 30.0
[[fleet.vehicles]]
sysid = 1
role = "leader"
[[fleet.vehicles]]
sysid = 2
role = "follower"
home_ne_m = [0.0, 4.0]
[[fleet.vehicles]]
sysid = 3
role = "follower"
home_ne_m = [0.0, -4.0]
[formation.shape]
kind = "line_abreast"
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "changes.toml"
    p.write_text(BASE + text)
    return p


def test_the_example_config_loads_both_ways_with_its_three_changes():
    sc = load_scenario(CONFIGS / "shapes7.toml")
    cfg = load_config(CONFIGS / "shapes7.toml")
    assert [c.at_s for c in sc.formation.changes] == [20.0, 45.0, 70.0]
    assert [c.shape.kind for c in cfg.formation.changes] == ["v", "column", "explicit"]
    assert cfg.mission_plan().changes == sc.formation.changes
    assert cfg.formation.changes[2].shape.offsets[0] == (-5.0, 5.0, 0.0)


@pytest.mark.parametrize(("text", "key", "why"), [
    ("[[formation.changes]]\nat_s = 10.0\nshape = { kind = 'vee' }\n[[formation.changes]]\nat_s = 5.0\n"
     "shape = { kind = 'column' }\n", "changes[1].at_s", "not after"),
    ("[[formation.changes]]\nat_s = 10.0\nshape = { kind = 'star' }\n", "formation.changes[0].shape", "unknown shape"),
    ("[[formation.changes]]\nat_s = 10.0\nshape = { kind = 'explicit', offsets = [[-5.0, 5.0, 0.0]] }\n",
     "formation.changes[0].shape", "only 1 explicit"),
    ("[[formation.changes]]\nat_s = 10.0\nshape = { kind = 'v', spacing_m = 0.5 }\n",
     "formation.changes[0].shape", "min_separation_m"),
    ("[[formation.changes]]\nat_s = 30.0\nshape = { kind = 'v' }\n", "formation.changes[0].at_s", "within the flight"),
    ("[[formation.changes]]\nat_s = -1.0\nshape = { kind = 'v' }\n", "formation.changes[0]", "at_s must be >= 0"),
    ("[[formation.changes]]\nshape = { kind = 'v' }\n", "formation.changes[0]", "missing key 'at_s'"),
    ("[[formation.changes]]\nat_s = 5.0\nshap = { kind = 'v' }\n", "formation.changes[0]", "unknown key 'shap'"),
])
def test_a_bad_schedule_names_the_key_and_the_file_for_both_loaders(tmp_path, capsys, text, key, why):
    p = _write(tmp_path, text)
    for load in (load_scenario, load_config):
        with pytest.raises(ConfigError) as exc:
            load(p)
        msg = str(exc.value)
        assert str(p) in msg and key in msg and why in msg, msg
    assert main(["--headless", "--config", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and key in err and str(p) in err and "Traceback" not in err


def _fly(changes: list[dict], duration_s: float = 24.0):
    import tomllib

    data = tomllib.loads(BASE)
    data["gcs"]["duration_s"] = duration_s
    data["formation"].update({"changes": changes, "form_up_tolerance_m": 0.3, "settle_s": 0.0})
    data["formation"]["law"] = {"switching": "sat", "kf": [1.0, 1.0, 1.0], "gain_L": [1.0, 1.0, 0.5],
                                "max_speed_m_s": 3.0}  # configs/line7.toml's
    data["trajectory"] = {"kind": "line", "start_ned_m": [0.0, 0.0, -5.0], "speed_m_s": 0.5}
    return simulate(scenario_from_mapping(data, "<test>"), land=False)


def test_changes_are_flown_at_their_time_of_the_flight_through_the_operators_path():
    r = _fly([{"at_s": 4.0, "shape": {"kind": "v", "spacing_m": 5.0}},
              {"at_s": 10.0, "shape": {"kind": "explicit", "offsets": [[-4.0, 6.0, 1.0], [-4.0, -6.0, 0.0]]}}])
    assert r.mission is not None
    fly_s = r.mission.fly_start_s
    started = r.mission.started_s or 0.0
    assert fly_s is not None
    changed = [e for e in r.events if e.notice.kind is NoticeKind.SHAPE_CHANGED]
    assert [(e.notice.data["index"], e.notice.data["shape"]) for e in changed] == [(1, "v"), (2, "explicit")]
    for e, at in zip(changed, (4.0, 10.0), strict=True):
        assert at <= e.t_s - fly_s < at + 0.1  # the first control tick at or after at_s of the flight
    # Each change says its new slots the way an operator's set_shape does (one OFFSETS notice).
    offsets = [e for e in r.events if e.notice.kind is NoticeKind.OFFSETS]
    assert [e.t_s for e in offsets] == [e.t_s for e in changed]
    assert offsets[1].notice.data["offsets"] == {2: (-4.0, 6.0), 3: (-4.0, -6.0)}
    # ... and the followers fly there: the last slots, 3-D (dalt included), reached by the end.
    roster = r.mission.roster
    assert roster.offsets == {2: Offset(-4.0, 6.0, 1.0), 3: Offset(-4.0, -6.0, 0.0)}
    assert roster.shape is not None and roster.shape.kind == "explicit"
    for s, series in r.followers.items():
        assert math.hypot(series.ex_m[-1], series.ey_m[-1]) < 0.3, (s, series.ex_m[-1], series.ey_m[-1])
    lead, up = r.vehicles[1], r.vehicles[2]
    assert (-lead.d_m[-1]) + 1.0 == pytest.approx(-up.d_m[-1], abs=0.3)
    assert started <= fly_s


def test_a_failover_after_a_scheduled_change_recomputes_the_changed_shape():
    from formation.mission.roster import Roster

    column = ShapeConfig("column", 5.0)
    r = Roster(1, (2, 3, 4), dict(zip((2, 3, 4), offsets_for(ShapeConfig("v"), 3), strict=True)), (2,))
    r = r.with_offsets(dict(zip((2, 3, 4), offsets_for(column, 3), strict=True)), column)
    after = r.led_by(2, r.shape or ShapeConfig())
    assert after.offsets == {3: Offset(-5.0, 0.0), 4: Offset(-10.0, 0.0)} and after.shape == column
    assert dataclasses.replace(after, shape=None).shape is None
