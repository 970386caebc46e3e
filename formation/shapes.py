"""Formation shapes: each follower's desired offset from the leader, in the leader's body frame.

`Offset(dx_m, dy_m, dalt_m)`: dx forward, dy right (the paper's (δxd, δyd)), dalt the
altitude above the leader in metres (positive up, unlike NED z). Slot k (0-based) belongs to
follower k. Every shape works for any number of followers; `spacing_m` is the along/across
step between neighbouring slots, so the paper's shape with spacing 5 m gives (5, 5), (−5, −5).
"""

from __future__ import annotations

import math
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "GENERATED_SHAPES",
    "SHAPE_ALIASES",
    "SHAPE_KINDS",
    "Offset",
    "ShapeConfig",
    "ShapeKind",
    "min_separation_m",
    "offsets_for",
    "shape_kind",
    "shape_names_text",
]

ShapeKind = Literal["paper", "v", "line_abreast", "column", "diamond", "explicit"]
SHAPE_KINDS: tuple[ShapeKind, ...] = typing.get_args(ShapeKind)
GENERATED_SHAPES: tuple[ShapeKind, ...] = tuple(k for k in SHAPE_KINDS if k != "explicit")
"""The shapes made from a spacing alone (a name is enough: config, bus ``set_shape``, TUI)."""

# THE one vocabulary of shape names: every place that reads a shape name (the scenario config,
# the bus verb ``set_shape``, the TUI's shape dialog) goes through ``shape_kind``.
SHAPE_ALIASES: dict[str, ShapeKind] = {
    "vee": "v",
    "wedge": "v",
    "line": "line_abreast",
    "abreast": "line_abreast",
    "line-abreast": "line_abreast",
    "file": "column",
    "single_file": "column",
}


def shape_names_text(kinds: tuple[ShapeKind, ...] = SHAPE_KINDS) -> str:
    """``paper, v (vee, wedge), line_abreast (line, abreast, …), …``: the names and their aliases."""
    parts = []
    for k in kinds:
        aliases = [a for a, kind in SHAPE_ALIASES.items() if kind == k]
        parts.append(f"{k} ({', '.join(aliases)})" if aliases else k)
    return ", ".join(parts)


def shape_kind(name: str, *, allow_explicit: bool = True) -> ShapeKind:
    """The shape kind for ``name`` (a kind or an alias, any case, surrounding blanks ignored).

    Raises ValueError listing the names when ``name`` is none of them (``explicit`` only counts
    when ``allow_explicit``: a bare name cannot carry offsets)."""
    key = str(name).strip().lower()
    kinds = SHAPE_KINDS if allow_explicit else GENERATED_SHAPES
    kind = SHAPE_ALIASES.get(key, key)
    for k in kinds:
        if k == kind:
            return k
    raise ValueError(f"unknown shape {name!r}; one of {shape_names_text(kinds)}")


@dataclass(frozen=True)
class Offset:
    """Desired follower offset in the leader's body frame (forward, right, up), metres."""

    dx_m: float
    dy_m: float
    dalt_m: float = 0.0

    @property
    def xy(self) -> tuple[float, float]:
        """(δxd, δyd) as the kinematics functions take it."""
        return (self.dx_m, self.dy_m)


@dataclass(frozen=True)
class ShapeConfig:
    """`[formation.shape]` table.

    kind: `paper` — diagonal line through the leader, (s, s), (−s, −s), (2s, 2s), …;
    `v` — wedge behind the leader, (−s, s), (−s, −s), (−2s, 2s), …;
    `line_abreast` — side by side, (0, s), (0, −s), (0, 2s), …;
    `column` — single file behind, (−s, 0), (−2s, 0), …;
    `diamond` — a square lattice turned 45° with the leader at the front corner, filled row by
    row: (−s, s), (−s, −s), (−2s, 0), (−2s, 2s), … (three followers make the classic diamond);
    `explicit` — `offsets` as [dx_m, dy_m, dalt_m] triples, one per follower.
    `dalt_m` is added to every generated slot (explicit triples carry their own).
    `kind` may be any name of ``shape_kind`` (an alias such as `line` or `vee`); it is stored as
    the kind it names (`line_abreast`, `v`), so an alias means exactly what its kind means.
    """

    kind: str = "paper"  # a ShapeKind after __post_init__ (aliases are resolved there)
    spacing_m: float = 5.0
    dalt_m: float = 0.0
    offsets: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", shape_kind(self.kind))
        if not self.spacing_m > 0.0:
            raise ValueError(f"spacing_m must be > 0, got {self.spacing_m}")
        if self.kind == "explicit":
            if not self.offsets:
                raise ValueError("kind 'explicit' needs a non-empty offsets list")
            if len(set(self.offsets)) != len(self.offsets):
                raise ValueError("offsets must be distinct")
            if any(o[0] == 0.0 and o[1] == 0.0 and o[2] == 0.0 for o in self.offsets):
                raise ValueError("an offset of (0, 0, 0) puts a follower on the leader")
        elif self.offsets:
            raise ValueError(f"offsets is only used by kind 'explicit', not {self.kind!r}")


def _alternating(n: int, slot: Callable[[int, float], tuple[float, float]]) -> list[tuple[float, float]]:
    # Followers 0, 1 take rank 1 on the right/left (or front/back), 2, 3 rank 2, and so on.
    return [slot((k // 2) + 1, 1.0 if k % 2 == 0 else -1.0) for k in range(n)]


def _diamond(n: int, s: float) -> list[tuple[float, float]]:
    # Lattice points i·(−s, s) + j·(−s, −s), 0 ≤ i, j < m, without the leader's (0, 0), in
    # the smallest m×m lattice that holds n (m = 2 for three followers: the classic diamond).
    m = 1
    while m * m - 1 < n:
        m += 1
    pts = [(i, j) for i in range(m) for j in range(m) if (i, j) != (0, 0)]
    # Within a row: centre line first, then outwards, right before left (keeps it balanced).
    pts.sort(key=lambda ij: (ij[0] + ij[1], abs(ij[0] - ij[1]), ij[1] - ij[0]))
    return [(-(i + j) * s, (i - j) * s) for i, j in pts[:n]]


def offsets_for(cfg: ShapeConfig, n_followers: int) -> list[Offset]:
    """Desired offsets for `n_followers` followers (slot k → follower k), leader body frame."""
    if n_followers < 0:
        raise ValueError("n_followers must be >= 0")
    s = cfg.spacing_m
    if cfg.kind == "explicit":
        if n_followers > len(cfg.offsets):
            raise ValueError(f"{n_followers} followers but only {len(cfg.offsets)} explicit offsets")
        return [Offset(*o) for o in cfg.offsets[:n_followers]]
    if cfg.kind == "paper":
        xy = _alternating(n_followers, lambda r, side: (side * r * s, side * r * s))
    elif cfg.kind == "v":
        xy = _alternating(n_followers, lambda r, side: (-r * s, side * r * s))
    elif cfg.kind == "line_abreast":
        xy = _alternating(n_followers, lambda r, side: (0.0, side * r * s))
    elif cfg.kind == "column":
        xy = [(-(k + 1) * s, 0.0) for k in range(n_followers)]
    elif cfg.kind == "diamond":
        xy = _diamond(n_followers, s)
    else:  # pragma: no cover - Literal keeps this unreachable
        raise ValueError(f"unknown shape kind {cfg.kind!r}")
    # `+ 0.0` turns −0.0 into 0.0 so that equal slots compare and print equal.
    return [Offset(dx + 0.0, dy + 0.0, cfg.dalt_m) for dx, dy in xy]


def min_separation_m(offsets: list[Offset]) -> float:
    """Smallest 3-D distance between two slots or between a slot and the leader, metres."""
    pts = [(0.0, 0.0, 0.0)] + [(o.dx_m, o.dy_m, o.dalt_m) for o in offsets]
    return min(
        (math.dist(a, b) for i, a in enumerate(pts) for b in pts[i + 1 :]),
        default=math.inf,
    )
