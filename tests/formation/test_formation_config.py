"""The strict TOML → frozen-dataclass loader: happy paths and every error path."""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from formation.config import ConfigError, from_mapping, load_toml
from formation.shapes import ShapeConfig
from formation.sliding_mode import SlidingModeParams
from formation.trajectory import TrajectoryConfig

SRC = "configs/paper.toml"


class Autopilot(enum.Enum):
    ARDUPILOT = "ardupilot"
    PX4 = "px4"


@dataclass(frozen=True)
class Follower:
    gain_kf: float = 1.0
    count: int = 2
    enabled: bool = True
    name: str = "f"
    mode: Literal["sign", "sat"] = "sat"
    gains: tuple[float, float, float] = (1.0, 2.0, 3.0)
    extra: tuple[float, ...] = ()
    ids: list[int] = field(default_factory=list)
    note: str | None = None
    autopilot: Autopilot = Autopilot.ARDUPILOT

    def __post_init__(self) -> None:
        if self.gain_kf <= 0.0:
            raise ValueError(f"gain_kf must be > 0, got {self.gain_kf}")


@dataclass(frozen=True)
class Formation:
    shape: ShapeConfig = field(default_factory=ShapeConfig)
    law: SlidingModeParams = field(default_factory=SlidingModeParams)


@dataclass(frozen=True)
class Root:
    name: str
    follower: Follower = field(default_factory=Follower)
    formation: Formation = field(default_factory=Formation)
    vehicles: dict[str, Follower] = field(default_factory=dict)


def build(mapping):
    return from_mapping(Root, mapping, source=SRC)


def err(mapping) -> str:
    with pytest.raises(ConfigError) as exc:
        build(mapping)
    return str(exc.value)


PAPER = """
name = "paper"
[follower]
gain_kf = 2          # an integer is a fine number
gains = [1, 2.5, 3]
extra = [0.5]
ids = [1, 2, 3]
autopilot = "px4"
[formation.shape]
kind = "paper"
spacing_m = 5.0
[formation.law]
kf = [1.0, 1.0, 1.0]
switching = "sign"
[vehicles.a]
count = 3
"""


def test_round_trip_from_toml(tmp_path: Path) -> None:
    p = tmp_path / "paper.toml"
    p.write_text(PAPER)
    cfg = from_mapping(Root, load_toml(p), source=str(p))
    assert cfg.name == "paper"
    assert cfg.follower.gain_kf == 2.0 and isinstance(cfg.follower.gain_kf, float)
    assert cfg.follower.gains == (1.0, 2.5, 3.0) and cfg.follower.extra == (0.5,)
    assert cfg.follower.ids == (1, 2, 3)  # lists become tuples: configs stay immutable
    assert cfg.follower.autopilot is Autopilot.PX4 and cfg.follower.note is None
    assert cfg.formation.shape == ShapeConfig(kind="paper", spacing_m=5.0)
    assert cfg.formation.law.switching == "sign" and cfg.formation.law.gain_L == SlidingModeParams().gain_L
    assert cfg.vehicles["a"].count == 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.name = "x"  # type: ignore[misc]


def test_project_configs_load_with_nested_tuples() -> None:
    shape = from_mapping(
        ShapeConfig, {"kind": "explicit", "offsets": [[1, 2, 0], [-3, 0, 1.5]]}, source=SRC, prefix="formation.shape"
    )
    assert shape.offsets == ((1.0, 2.0, 0.0), (-3.0, 0.0, 1.5))
    traj = from_mapping(TrajectoryConfig, {"kind": "line", "heading_deg": 90, "speed_m_s": 2}, source=SRC)
    assert traj.heading_deg == 90.0


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({"name": "x", "formation": {"shape": {"shpe": "v"}}}, f"{SRC}: formation.shape: unknown key 'shpe'"),
        ({"name": "x", "nme": 1}, f"{SRC}: unknown key 'nme'"),
        ({}, f"{SRC}: missing key 'name'"),
        ({"name": "x", "follower": {"gain_kf": "abc"}}, f"{SRC}: follower.gain_kf: expected a number, got 'abc'"),
        ({"name": "x", "follower": {"gain_kf": True}}, "follower.gain_kf: expected a number, got True"),
        ({"name": "x", "follower": {"gain_kf": float("nan")}}, "follower.gain_kf: expected a finite number"),
        ({"name": "x", "follower": {"count": 2.5}}, "follower.count: expected an integer, got 2.5"),
        ({"name": "x", "follower": {"count": False}}, "follower.count: expected an integer, got False"),
        ({"name": "x", "follower": {"enabled": 1}}, "follower.enabled: expected true or false, got 1"),
        ({"name": 3}, f"{SRC}: name: expected a string, got 3"),
        ({"name": "x", "follower": {"mode": "tanh"}}, "follower.mode: expected one of 'sign', 'sat', got 'tanh'"),
        ({"name": "x", "follower": {"autopilot": "inav"}}, "follower.autopilot: expected one of 'ardupilot', 'px4'"),
        ({"name": "x", "follower": {"gains": [1, 2]}}, "follower.gains: expected an array of 3 items, got 2"),
        ({"name": "x", "follower": {"gains": [1, "b", 3]}}, "follower.gains[1]: expected a number, got 'b'"),
        ({"name": "x", "follower": {"gains": "1,2,3"}}, "follower.gains: expected an array, got '1,2,3'"),
        ({"name": "x", "follower": {"ids": [1, 2.0]}}, "follower.ids[1]: expected an integer, got 2.0"),
        ({"name": "x", "follower": 5}, f"{SRC}: follower: expected a table, got 5"),
        ({"name": "x", "follower": {"note": 5}}, "follower.note: expected a string, got 5"),
        ({"name": "x", "vehicles": []}, "vehicles: expected a table, got []"),
        ({"name": "x", "vehicles": {"b": {"cnt": 1}}}, f"{SRC}: vehicles.b: unknown key 'cnt'"),
        ({"name": "x", "follower": {"gain_kf": -1}}, f"{SRC}: follower: gain_kf must be > 0, got -1.0"),
        ({"name": "x", "formation": {"law": {"kf": [1, 0, 1]}}}, "formation.law: kf must be three positive"),
        ({"name": "x", "formation": {"shape": {"spacing_m": 0}}}, "formation.shape: spacing_m must be > 0"),
    ],
)
def test_error_messages_name_file_and_key(mapping, message) -> None:
    assert message in err(mapping)


def test_prefix_is_prepended() -> None:
    with pytest.raises(ConfigError, match=r"^f\.toml: gcs\.follower\.count: expected an integer"):
        from_mapping(Follower, {"count": "x"}, source="f.toml", prefix="gcs.follower")


def test_config_error_is_value_error_and_validator_cause_kept() -> None:
    with pytest.raises(ValueError) as exc:
        build({"name": "x", "follower": {"gain_kf": -1}})
    assert isinstance(exc.value.__cause__, ValueError)


def test_non_dataclass_and_unsupported_types_are_programming_errors() -> None:
    with pytest.raises(TypeError):
        from_mapping(dict, {}, source=SRC)

    @dataclass(frozen=True)
    class Bad:
        x: set[int] = field(default_factory=set)

    with pytest.raises(TypeError, match="unsupported"):
        from_mapping(Bad, {"x": [1]}, source=SRC)


def test_load_toml_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.toml: file not found"):
        load_toml(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("a = = 1\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: invalid TOML"):
        load_toml(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_toml(tmp_path)  # a directory
    good = tmp_path / "good.toml"
    good.write_text("[a]\nb = 1\n")
    assert load_toml(good) == {"a": {"b": 1}}


def test_a_trajectory_at_or_below_the_ground_is_refused_naming_the_key(tmp_path):
    import pytest as _pytest

    from formation.config import ConfigError as _ConfigError
    from formation.scenario import load_scenario as _load

    base = ('[fleet]\n[[fleet.vehicles]]\nsysid = 1\nrole = "leader"\n'
            '[[fleet.vehicles]]\nsysid = 2\nrole = "follower"\nhome_ne_m = [0.0, 4.0]\n')
    p = tmp_path / "ground.toml"
    p.write_text(base + '[trajectory]\nkind = "line"\nstart_ned_m = [0.0, 0.0, 0.0]\n')
    with _pytest.raises(_ConfigError, match=r"ground\.toml: trajectory: .*0\.0 m above home.*at least 2 m up"):
        _load(p)
    p.write_text(base + '[trajectory]\nkind = "line"\n')  # the default is 5 m up, not the ground
    assert _load(p).trajectory.start_ned_m[2] == -5.0
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage\x80")
    with _pytest.raises(_ConfigError, match=r"binary\.toml: not a TOML text file \(not UTF-8\)"):
        _load(binary)


def test_slots_closer_than_the_separation_guard_are_refused(tmp_path):
    import pytest as _pytest

    from formation.config import ConfigError as _ConfigError
    from formation.scenario import load_scenario as _load

    p = tmp_path / "tight.toml"
    p.write_text('[fleet]\n[[fleet.vehicles]]\nsysid = 1\nrole = "leader"\n'
                 '[[fleet.vehicles]]\nsysid = 2\nrole = "follower"\nhome_ne_m = [0.0, 4.0]\n'
                 '[formation.shape]\nkind = "v"\nspacing_m = 1.0\n')
    with _pytest.raises(_ConfigError, match=r"tight\.toml: formation\.shape: .*1\.41 m apart \(min_separation_m 1\.5"):
        _load(p)
