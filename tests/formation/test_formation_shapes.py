"""Formation shapes: slot counts, distinct slots, symmetry, the paper's offsets."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from formation.shapes import Offset, ShapeConfig, min_separation_m, offsets_for

GENERATED = ["paper", "v", "line_abreast", "column", "diamond"]


def test_paper_shape_is_the_papers() -> None:
    assert offsets_for(ShapeConfig(), 2) == [Offset(5.0, 5.0), Offset(-5.0, -5.0)]


def test_classic_shapes_for_three_followers() -> None:
    def xy(kind):
        return [o.xy for o in offsets_for(ShapeConfig(kind=kind, spacing_m=2.0), 3)]

    assert xy("v") == [(-2, 2), (-2, -2), (-4, 4)]
    assert xy("line_abreast") == [(0, 2), (0, -2), (0, 4)]
    assert xy("column") == [(-2, 0), (-4, 0), (-6, 0)]
    assert xy("diamond") == [(-2, 2), (-2, -2), (-4, 0)]


@given(kind=st.sampled_from(GENERATED), n=st.integers(0, 30), s=st.floats(0.5, 20.0), dalt=st.floats(-5, 5))
def test_counts_distinct_and_spaced(kind, n, s, dalt) -> None:
    offs = offsets_for(ShapeConfig(kind=kind, spacing_m=s, dalt_m=dalt), n)
    assert len(offs) == n
    assert len({o.xy for o in offs}) == n  # no two slots coincide
    assert all(o.dalt_m == dalt for o in offs)
    # Neighbours at least one spacing apart, and nobody on the leader.
    if n:
        flat = [Offset(o.dx_m, o.dy_m, 0.0) for o in offs]
        assert min_separation_m(flat) >= s * (1 - 1e-9)


@given(kind=st.sampled_from(["paper", "v", "line_abreast", "diamond"]), pairs=st.integers(1, 8))
def test_symmetric_shapes(kind, pairs) -> None:
    n = 2 * pairs if kind != "diamond" else 3  # diamond: the classic one
    pts = {o.xy for o in offsets_for(ShapeConfig(kind=kind), n)}
    if kind == "paper":  # point symmetry through the leader
        assert pts == {(-x, -y) for x, y in pts}
    else:  # mirror symmetry about the leader's forward axis
        assert pts == {(x, -y) for x, y in pts}


def test_diamond_fills_centre_first_and_makes_full_lattices() -> None:
    cfg = ShapeConfig(kind="diamond", spacing_m=1.0)
    assert offsets_for(cfg, 4)[2].xy == (-2.0, 0.0)  # the tail on the centre line first
    full = {o.xy for o in offsets_for(cfg, 8)}  # 3×3 lattice minus the leader
    assert full == {(-(i + j), i - j) for i in range(3) for j in range(3)} - {(0, 0)}
    for n in (3, 5, 8):  # balanced about the forward axis whenever a row is complete or centred
        assert sum(o.dy_m for o in offsets_for(cfg, n)) == 0.0


@given(kind=st.sampled_from(["v", "column", "diamond"]), n=st.integers(1, 20))
def test_trailing_shapes_stay_behind(kind, n) -> None:
    assert all(o.dx_m < 0.0 for o in offsets_for(ShapeConfig(kind=kind), n))


def test_slots_are_stable_when_followers_are_added() -> None:
    # Follower k keeps its slot when more followers join (except diamond, which regrows).
    for kind in ["paper", "v", "line_abreast", "column"]:
        cfg = ShapeConfig(kind=kind)
        assert offsets_for(cfg, 7)[:4] == offsets_for(cfg, 4)


def test_explicit_offsets() -> None:
    cfg = ShapeConfig(kind="explicit", offsets=((1.0, 2.0, 0.0), (-3.0, 0.0, 2.0)))
    assert offsets_for(cfg, 2) == [Offset(1.0, 2.0, 0.0), Offset(-3.0, 0.0, 2.0)]
    assert offsets_for(cfg, 1) == [Offset(1.0, 2.0, 0.0)]
    with pytest.raises(ValueError, match="only 2 explicit offsets"):
        offsets_for(cfg, 3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"spacing_m": 0.0}, "spacing_m must be > 0"),
        ({"kind": "explicit"}, "non-empty"),
        ({"kind": "explicit", "offsets": ((1.0, 1.0, 0.0), (1.0, 1.0, 0.0))}, "distinct"),
        ({"kind": "explicit", "offsets": ((0.0, 0.0, 0.0),)}, "on the leader"),
        ({"kind": "v", "offsets": ((1.0, 1.0, 0.0),)}, "only used by kind 'explicit'"),
    ],
)
def test_shape_config_validation(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        ShapeConfig(**kwargs)


def test_negative_count_rejected() -> None:
    with pytest.raises(ValueError):
        offsets_for(ShapeConfig(), -1)


# -- one vocabulary: names and aliases, everywhere ------------------------------------------------
def test_shape_kind_names_and_aliases() -> None:
    from formation.shapes import GENERATED_SHAPES, SHAPE_ALIASES, SHAPE_KINDS, shape_kind

    assert all(shape_kind(k) == k for k in SHAPE_KINDS)
    assert shape_kind(" Line ") == "line_abreast" and shape_kind("vee") == "v" and shape_kind("FILE") == "column"
    assert all(kind in GENERATED_SHAPES for kind in SHAPE_ALIASES.values())
    with pytest.raises(ValueError) as err:
        shape_kind("lin")
    text = str(err.value)
    assert text.startswith("unknown shape 'lin'; one of paper, v (vee, wedge), line_abreast (line, abreast")
    assert "column (file" in text and "diamond" in text and "explicit" in text
    with pytest.raises(ValueError, match="unknown shape 'explicit'") as err:
        shape_kind("explicit", allow_explicit=False)
    assert "explicit" not in str(err.value).split(";", 1)[1]


def test_alias_means_what_its_kind_means() -> None:
    for alias, kind in [("line", "line_abreast"), ("vee", "v"), ("wedge", "v"), ("file", "column")]:
        cfg = ShapeConfig(kind=alias, spacing_m=3.0)
        assert cfg.kind == kind and cfg == ShapeConfig(kind=kind, spacing_m=3.0)
        assert offsets_for(cfg, 4) == offsets_for(ShapeConfig(kind=kind, spacing_m=3.0), 4)


def test_config_loader_takes_aliases_and_lists_the_names(tmp_path) -> None:
    from formation.config import ConfigError, from_mapping

    assert from_mapping(ShapeConfig, {"kind": "line"}, source="x.toml", prefix="formation.shape").kind == "line_abreast"
    with pytest.raises(ConfigError) as err:
        from_mapping(ShapeConfig, {"kind": "blob"}, source="x.toml", prefix="formation.shape")
    assert "x.toml" in str(err.value) and "formation.shape" in str(err.value)
    assert "unknown shape 'blob'; one of paper, v (vee, wedge), line_abreast (line" in str(err.value)


def test_existing_configs_keep_their_meaning() -> None:
    from pathlib import Path

    from formation.scenario import load_scenario

    root = Path(__file__).parents[2] / "configs"
    kinds = {p.name: load_scenario(p).formation.shape.kind for p in sorted(root.glob("*.toml"))}
    assert kinds == {"crossing12.toml": "line_abreast", "external_square.toml": "v", "line7.toml": "line_abreast",
                     "line100.toml": "line_abreast",
                     "paper.toml": "paper", "route_square.toml": "v", "shapes7.toml": "line_abreast", "v5.toml": "v"}
