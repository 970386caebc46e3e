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
