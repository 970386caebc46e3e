"""PNG figures of a formation run, analogous to the seed paper's Figs 5–8 (needs the [plot] extra).

Data in, PNG path out: every function takes plain arrays keyed by a legend label, so the
offline simulator and the ground station draw their runs with the same code. matplotlib is
imported lazily with the Agg backend (no display needed); importing this module is free.

- `trajectories_3d` (Fig 5) and `trajectories_xy` (Fig 6): tracks as (n_m, e_m, d_m) NED
  arrays; drawn as a map is: east to the right, north up, altitude up (m), the same
  orientation as the TUI's map.
- `formation_errors` (Fig 7): ex(t) and ey(t) in the leader's body frame over the first
  `window_s` seconds after formation start.
- `yaw_errors` (Fig 8): eψ(t), whole run and the first seconds.
- `command_traces`: commanded velocities, e.g. sign() against the boundary layer (chattering).
- `separation`: the closest pair's distance over time against the safety radius and the guard.
Times are seconds after formation start (the caller subtracts it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["command_traces", "formation_errors", "separation", "trajectories_3d", "trajectories_xy", "yaw_errors"]

Track = tuple[ArrayLike, ArrayLike, ArrayLike]  # n_m, e_m, d_m (NED)
Series = tuple[ArrayLike, ArrayLike]  # t_s, value
_STYLES = ("-", "--", ":", "-.")  # so that identical curves (symmetric followers) stay visible


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    _plt().close(fig)
    return p


def trajectories_3d(tracks: Mapping[str, Track], path: str | Path, *,
                    title: str = "Formation trajectories (3-D)") -> Path:
    """Fig 5: every vehicle's path in 3-D, start marked with a circle and end with a square."""
    plt = _plt()
    fig = plt.figure(figsize=(7.5, 6.0))
    ax = fig.add_subplot(projection="3d")
    for label, (n, e, d) in tracks.items():
        n, e, alt = np.asarray(n), np.asarray(e), -np.asarray(d)
        (line,) = ax.plot(e, n, alt, label=label, linewidth=1.4)
        if n.size:
            ax.scatter([e[0]], [n[0]], [alt[0]], color=line.get_color(), marker="o", s=18)
            ax.scatter([e[-1]], [n[-1]], [alt[-1]], color=line.get_color(), marker="s", s=18)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("altitude (m)")
    ax.set_title(title)
    ax.legend(loc="upper left")
    return _save(fig, path)


def trajectories_xy(tracks: Mapping[str, Track], path: str | Path, *,
                    title: str = "Formation trajectories, horizontal plane") -> Path:
    """Fig 6: the horizontal plane as a map: east to the right, north up."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 6.0))
    for label, (n, e, _d) in tracks.items():
        n, e = np.asarray(n), np.asarray(e)
        (line,) = ax.plot(e, n, label=label, linewidth=1.4)
        if n.size:
            ax.plot(e[0], n[0], "o", color=line.get_color(), markersize=5)
            ax.plot(e[-1], n[-1], "s", color=line.get_color(), markersize=5)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(title + "  (o start, \u25a0 end)")
    ax.legend()
    fig.tight_layout()
    return _save(fig, path)


def formation_errors(series: Mapping[str, tuple[ArrayLike, ArrayLike, ArrayLike]], path: str | Path, *,
                     window_s: float | None = 10.0,
                     title: str = "Formation errors in the leader's body frame") -> Path:
    """Fig 7: ex(t) (top) and ey(t) (bottom); `series` maps label → (t_s, ex_m, ey_m)."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7.5, 5.5))
    for k, (label, (t, ex, ey)) in enumerate(series.items()):
        t, ex, ey = np.asarray(t), np.asarray(ex), np.asarray(ey)
        keep = t <= window_s if window_s is not None else np.ones(t.shape, bool)
        ls = _STYLES[k % len(_STYLES)]
        axes[0].plot(t[keep], ex[keep], label=label, linewidth=1.3, linestyle=ls)
        axes[1].plot(t[keep], ey[keep], label=label, linewidth=1.3, linestyle=ls)
    for ax, name in zip(axes, ("$e_x$ (m)", "$e_y$ (m)"), strict=True):
        ax.axhline(0.0, color="k", linewidth=0.6)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    axes[1].set_xlabel("time since formation start (s)")
    span = f", first {window_s:g} s" if window_s is not None else ""
    axes[0].set_title(title + span)
    fig.tight_layout()
    return _save(fig, path)


def yaw_errors(series: Mapping[str, Series], path: str | Path, *, detail_s: float | None = 10.0,
               band_rad: Sequence[float] | None = None, title: str = "Yaw error $e_\\psi = \\psi_F - \\psi_L$") -> Path:
    """Fig 8: eψ(t) over the whole run and (if `detail_s`) zoomed on the first `detail_s` s.

    `band_rad` (low, high) draws the paper's reported first-5-s band as dashed lines.
    """
    plt = _plt()
    rows = 1 if detail_s is None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(7.5, 3.2 * rows + 0.6), squeeze=False)
    for r in range(rows):
        ax = axes[r][0]
        for k, (label, (t, e)) in enumerate(series.items()):
            t, e = np.asarray(t), np.asarray(e)
            keep = t <= detail_s if r == 1 else np.ones(t.shape, bool)
            ax.plot(t[keep], e[keep], label=label, linewidth=1.2, linestyle=_STYLES[k % len(_STYLES)])
        if band_rad is not None:
            for b in band_rad:
                ax.axhline(b, color="grey", linestyle="--", linewidth=0.8)
        ax.axhline(0.0, color="k", linewidth=0.6)
        ax.set_ylabel("$e_\\psi$ (rad)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
        ax.set_xlabel("time since formation start (s)")
    axes[0][0].set_title(title)
    if rows == 2:
        axes[1][0].set_title(f"first {detail_s:g} s", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def command_traces(series: Mapping[str, Series], path: str | Path, *, ylabel: str = "commanded $v_x$ (m/s)",
                   window: tuple[float, float] | None = None, title: str = "Follower velocity command") -> Path:
    """Commanded signals over time (e.g. sign() vs boundary layer); `window` = (t0, t1) s."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    for label, (t, v) in series.items():
        t, v = np.asarray(t), np.asarray(v)
        keep = np.ones(t.shape, bool) if window is None else (t >= window[0]) & (t <= window[1])
        ax.plot(t[keep], v[keep], label=label, linewidth=1.0, drawstyle="steps-post")
    ax.set_xlabel("time since formation start (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    ax.legend(loc="upper right")
    fig.tight_layout()
    return _save(fig, path)


def separation(t_s: ArrayLike, closest_m: ArrayLike, path: str | Path, *, radius_m: float,
               min_separation_m: float = 0.0, closest: tuple[float, float, str] | None = None) -> Path:
    """The distance between the closest two airborne vehicles at each instant (m), the safety
    radius (dashed) and the guard's limit (dotted); ``closest`` = (t, distance, "a–b") marks the
    run's closest approach."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    ax.plot(np.asarray(t_s), np.asarray(closest_m), linewidth=1.0, label="closest pair")
    ax.axhline(radius_m, linestyle="--", color="tab:orange", linewidth=1.0, label=f"safety radius {radius_m:g} m")
    if min_separation_m > 0.0:
        ax.axhline(min_separation_m, linestyle=":", color="tab:red", linewidth=1.0,
                   label=f"min_separation_m {min_separation_m:g} m")
    if closest is not None:
        t, d, pair = closest
        ax.plot([t], [d], "v", color="tab:red")
        ax.annotate(f"{pair}: {d:.2f} m", (t, d), textcoords="offset points", xytext=(6, -12), fontsize=9)
    ax.set_xlabel("time since formation start (s)")
    ax.set_ylabel("distance (m, 3-D)")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.set_title("Closest pair of vehicles")
    ax.legend(loc="upper right")
    fig.tight_layout()
    return _save(fig, path)
