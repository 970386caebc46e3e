"""One datum for the fleet (formation.mission.datum): the pure alignment, and offline flights with
per-vehicle GPS biases measured against the vehicles' TRUE states (ardupilot#7871)."""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from formation.config import load_toml
from formation.mission import failures as fd
from formation.mission.datum import Datum, DatumPlan, corrected, corrections, disagreements, refusal
from formation.mission.effects import FailureKind
from formation.mission.observation import FleetObs, LandedState, Pose, VehicleObs
from formation.offline import OfflineError, OfflineResult, simulate
from formation.scenario import Scenario, scenario_from_mapping

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper.toml"
HOMES = {1: (0.0, 0.0), 2: (0.0, 4.0), 3: (0.0, -4.0)}
DEG_PER_M = 1.0 / 110_946.0   # latitude degrees per metre at CMAC (SIM_GPS1_GLTCH_X is in degrees)
DEG_PER_M_LON = DEG_PER_M / np.cos(np.radians(-35.363262))


def _row(**poses: tuple[float, float, float]) -> dict[int, tuple[float, float, float]]:
    return {int(k[1:]): v for k, v in poses.items()}


def test_disagreement_is_the_mean_position_against_the_leader_minus_the_homes() -> None:
    samples = [_row(v1=(0.5, 0.0, 0.0), v2=(1.5, 4.0, -2.0), v3=(0.5, -5.0, 0.0)),
               _row(v1=(0.7, 0.0, 0.2), v2=(1.7, 4.2, -1.8), v3=(0.7, -5.0, 0.2))]
    got = disagreements(samples, HOMES, leader=1)
    assert got[1] == (0.0, 0.0, 0.0)
    assert got[2] == pytest.approx((1.0, 0.1, -2.0)) and got[3] == pytest.approx((0.0, -1.0, 0.0))
    assert disagreements([], HOMES, 1) == {}


def test_limits_refuse_the_vehicle_and_small_disagreements_are_left_alone() -> None:
    plan = DatumPlan(HOMES, max_altitude_m=3.0, max_home_m=3.0)
    f = refusal({1: (0.0, 0.0, 0.0), 2: (0.0, 0.0, 0.5), 3: (0.0, 0.0, 3.5)}, plan)
    assert f is not None and f.kind is FailureKind.FRAME_DISAGREES and f.sysid == 3
    assert f.data == fd.FrameDisagrees(True, -3.5, 3.0)   # 3.5 m below the leader
    far = {1: (0.0, 0.0, 0.0), 2: (3.0, 2.0, 0.0)}
    assert refusal(far, plan) == refusal(far, plan) is not None and refusal(far, plan).data.vertical is False
    assert refusal(far, DatumPlan(HOMES, align=False)) is None   # not aligning: the homes are not used
    assert corrections({1: (0.0, 0.0, 0.0), 2: (0.05, 0.05, 0.0), 3: (0.0, 0.0, 2.0)}) == {3: (0.0, 0.0, 2.0)}


def _obs(down: bool = True, **poses: tuple[float, float, float]) -> FleetObs:
    def v(s: int, p: tuple[float, float, float]) -> VehicleObs:
        state = LandedState.ON_GROUND if down else LandedState.IN_AIR
        return VehicleObs(s, heard=True, armed=not down, landed_state=state,
                          pose=Pose(*p, 0.1, 0.2, 0.3, 0.4, 0.05))
    return FleetObs({int(k[1:]): v(int(k[1:]), p) for k, p in poses.items()})


def test_the_window_fills_on_the_ground_and_the_correction_moves_positions_only() -> None:
    d = Datum(DatumPlan(HOMES, window_s=1.0))
    ground = _obs(v1=(0.0, 0.0, 0.0), v2=(1.0, 4.0, -2.0), v3=(0.0, -4.0, 0.0))
    for k in range(5):
        d.sample(ground, (1, 2, 3), 0.1 * k)
    assert d.settle(1, 0.4) is False   # half a window
    d.sample(_obs(False, v1=(0.0, 0.0, 0.0), v2=(1.0, 4.0, -2.0), v3=(0.0, -4.0, 0.0)), (1, 2, 3), 1.0)
    assert not d.samples   # one airborne: the window starts again
    for k in range(20):
        d.sample(ground, (1, 2, 3), 2.0 + 0.1 * k)
    assert len(d.samples) == 11 and d.settle(1, 3.9) is True   # the last 1 s
    assert d.applied == {2: pytest.approx((1.0, 0.0, -2.0))}
    out = corrected(ground, d.applied)[2]
    assert out.pose == pytest.approx(Pose(0.0, 4.0, 0.0, 0.1, 0.2, 0.3, 0.4, 0.05))
    assert out._replace(pose=None) == ground[2]._replace(pose=None)
    assert d.summary()["corrections_m"] == {"2": [1.0, 0.0, -2.0]}


# -- offline flights with GPS biases --------------------------------------------------------------

BIASES: dict[int, dict[str, float]] = {   # per vehicle: 2 m vertical, 1 m horizontal against the leader
    2: {"SIM_GPS1_GLTCH_X": DEG_PER_M, "SIM_GPS1_ALT_OFS": 2.0},
    3: {"SIM_GPS1_GLTCH_Y": -DEG_PER_M_LON, "SIM_GPS1_ALT_OFS": -2.0},
}
WANDER = {"SIM_GPS_BIAS_H": 0.1, "SIM_GPS_BIAS_V": 0.1, "SIM_GPS_BIAS_T": 600.0}   # seeded, every vehicle


def biased(biases: dict[int, dict[str, float]] = BIASES, **fleet: Any) -> Scenario:
    data = load_toml(PAPER)
    data["sim"]["start"] = "homes"
    data["sim"]["seed"] = 3
    data["fleet"].update(fleet)
    data["fleet"]["params"].update(WANDER)
    for v in data["fleet"]["vehicles"]:
        v["params"] = biases.get(v["sysid"], {})
    return scenario_from_mapping(data, str(PAPER))


def true_errors(r: OfflineResult, settle_s: float = 10.0) -> tuple[float, float]:
    """Horizontal formation RMS (the law's frame, true states) and vertical RMS against the leader."""
    start = r.formation_start_s + settle_s
    h = [m.rms_m for m in r.metrics(settle_s=settle_s).values()]
    lead = r.vehicles[1]
    keep = (lead.t_s >= start) & (lead.t_s <= r.end_s)
    v = [np.sqrt(np.mean((r.vehicles[s].d_m[keep] - lead.d_m[keep]) ** 2)) for s in r.followers]
    return max(h), max(v)


@pytest.fixture(scope="module")
def flights() -> dict[str, OfflineResult]:
    return {"aligned": simulate(biased(), duration_s=40.0),
            "not_aligned": simulate(biased(align_frames=False), duration_s=40.0)}


def test_aligned_the_true_formation_error_is_small(flights: dict[str, OfflineResult]) -> None:
    r = flights["aligned"]
    h, v = true_errors(r)
    assert h <= 0.2 and v <= 0.2, (h, v)
    events = [e.notice for e in r.events if e.notice.kind.value == "frames_aligned"]
    assert len(events) == 1
    corr = events[0].data["corrections"]
    assert corr[2] == pytest.approx((1.0, 0.0, -2.0), abs=0.3) and corr[3] == pytest.approx((0.0, -1.0, 2.0), abs=0.3)


def test_not_aligned_the_followers_fly_metres_off(flights: dict[str, OfflineResult]) -> None:
    h, v = true_errors(flights["not_aligned"])
    print(f"not aligned: true horizontal RMS {h:.2f} m, vertical {v:.2f} m")
    assert h > 0.7 and v > 1.7, (h, v)   # the 1 m and 2 m biases, flown
    assert any(e.notice.kind.value == "frames_not_aligned" for e in flights["not_aligned"].events)


def test_a_vehicle_whose_altitude_disagrees_beyond_the_limit_is_not_taken_off() -> None:
    sc = biased({3: {"SIM_GPS1_ALT_OFS": -5.0}})
    with pytest.raises(OfflineError, match=r"vehicle 3 not taken off: .* 5\.\d\d m below the leader's \(limit 3 m"):
        simulate(sc, duration_s=10.0)


def test_the_correction_is_in_the_report(flights: dict[str, OfflineResult]) -> None:
    from formation.offline import offline_report
    extras = offline_report(flights["aligned"]).extras["frame_alignment"]
    assert extras["aligned"] is True and set(extras["corrections_m"]) == {"2", "3"}
    assert deque(extras["corrections_m"]["2"])[2] == pytest.approx(-2.0, abs=0.3)


def test_bad_alignment_keys_name_the_key_and_the_file() -> None:
    from formation.scenario import ConfigError

    for key, value in (("align_window_s", 0.0), ("max_altitude_disagreement_m", -1.0), ("align_frames", "yes")):
        with pytest.raises(ConfigError, match=rf"paper.toml: fleet.*{key}"):
            biased(**{key: value})
