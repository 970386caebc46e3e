"""Formation-quality metrics from time series, defined once for the simulator, gcs, TUI and tests.

Inputs are 1-D numpy-compatible arrays sampled at times `t_s` (seconds, increasing) of one
follower's formation error ex, ey (m) and eψ (rad); `start_s` is when the formation started.
Times in the results are seconds after `start_s`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "FollowerMetrics",
    "RunningRms",
    "YawBand",
    "chatter_rms",
    "convergence_time",
    "follower_metrics",
    "yaw_band_check",
]

# The paper's reported yaw-error band during the first 5 s (§4).
PAPER_YAW_BAND_RAD = (-0.04, 0.08)


def _arrays(t_s: ArrayLike, *series: ArrayLike) -> tuple[np.ndarray, ...]:
    t = np.asarray(t_s, dtype=float)
    out = [t]
    for s in series:
        a = np.asarray(s, dtype=float)
        if a.shape[0] != t.shape[0]:
            raise ValueError(f"series of length {a.shape[0]} does not match {t.shape[0]} times")
        out.append(a)
    if t.ndim != 1 or (t.size > 1 and np.any(np.diff(t) <= 0.0)):
        raise ValueError("t_s must be one-dimensional and strictly increasing")
    return tuple(out)


def convergence_time(
    t_s: ArrayLike, ex: ArrayLike, ey: ArrayLike, *, start_s: float = 0.0, threshold_m: float = 0.1
) -> float | None:
    """Seconds after `start_s` from which |(ex, ey)| stays below `threshold_m` to the end.

    It is the time of the first sample of the final run of below-threshold samples; None if
    the last sample (at or after `start_s`) is not below the threshold or there is none.
    """
    t, x, y = _arrays(t_s, ex, ey)
    keep = t >= start_s
    t, norm = t[keep], np.hypot(x[keep], y[keep])
    if t.size == 0 or not norm[-1] < threshold_m:
        return None
    above = np.flatnonzero(~(norm < threshold_m))
    first = 0 if above.size == 0 else above[-1] + 1
    return float(t[first] - start_s)


@dataclass(frozen=True)
class YawBand:
    """The paper's yaw check: eψ in [low, high] over the first `window_s`, near zero after."""

    min_in_window_rad: float | None
    max_in_window_rad: float | None
    max_abs_after_rad: float | None
    ok: bool


def yaw_band_check(
    t_s: ArrayLike,
    epsi: ArrayLike,
    *,
    start_s: float = 0.0,
    window_s: float = 5.0,
    band_rad: tuple[float, float] = PAPER_YAW_BAND_RAD,
    after_max_abs_rad: float = 0.08,
) -> YawBand:
    """Check eψ against the paper's band during [start, start + window) and |eψ| ≤ limit after.

    `ok` needs samples in both parts; the "around zero" afterwards is read as a bound on |eψ|.
    """
    t, e = _arrays(t_s, epsi)
    first = (t >= start_s) & (t < start_s + window_s)
    after = t >= start_s + window_s
    lo = float(e[first].min()) if first.any() else None
    hi = float(e[first].max()) if first.any() else None
    aft = float(np.abs(e[after]).max()) if after.any() else None
    ok = (
        lo is not None
        and hi is not None
        and aft is not None
        and band_rad[0] <= lo
        and hi <= band_rad[1]
        and aft <= after_max_abs_rad
    )
    return YawBand(lo, hi, aft, ok)


def chatter_rms(t_s: ArrayLike, cmd: ArrayLike, *, from_s: float = -math.inf) -> float | None:
    """RMS of |d cmd / dt| over samples at or after `from_s` (units of cmd per second).

    `cmd` is shape (n,) or (n, k) — e.g. commanded (vx, vy) in m/s gives m/s². Finite
    differences between consecutive samples; a chattering sign() law scores high here.
    """
    t, c = _arrays(t_s, cmd)
    keep = t >= from_s
    t, c = t[keep], c[keep]
    if t.size < 2:
        return None
    d = np.diff(c, axis=0) / np.diff(t).reshape((-1,) + (1,) * (c.ndim - 1))
    mag2 = d**2 if d.ndim == 1 else np.sum(d**2, axis=tuple(range(1, d.ndim)))
    return float(np.sqrt(np.mean(mag2)))


@dataclass(frozen=True)
class FollowerMetrics:
    """Summary of one follower's run; errors are measured from `start + settle_s` on."""

    convergence_s: float | None
    rms_m: float | None
    max_m: float | None
    yaw_rms_rad: float | None
    yaw_max_abs_rad: float | None
    yaw_band: YawBand | None = None
    chatter_rms_m_s2: float | None = None

    def to_json_dict(self) -> dict[str, float | None]:
        """The stable metrics record: exactly these five keys."""
        return {
            "convergence_s": self.convergence_s,
            "rms_m": self.rms_m,
            "max_m": self.max_m,
            "yaw_rms_rad": self.yaw_rms_rad,
            "yaw_max_abs_rad": self.yaw_max_abs_rad,
        }

    def extras_json_dict(self) -> dict[str, Any]:
        """Optional figures (yaw band, chattering), kept apart from the stable record."""
        out: dict[str, Any] = {"chatter_rms_m_s2": self.chatter_rms_m_s2}
        if self.yaw_band is not None:
            b = self.yaw_band
            out["yaw_band"] = {
                "min_in_window_rad": b.min_in_window_rad,
                "max_in_window_rad": b.max_in_window_rad,
                "max_abs_after_rad": b.max_abs_after_rad,
                "ok": b.ok,
            }
        return out


def follower_metrics(
    t_s: ArrayLike,
    ex: ArrayLike,
    ey: ArrayLike,
    epsi: ArrayLike,
    *,
    start_s: float = 0.0,
    threshold_m: float = 0.1,
    settle_s: float = 5.0,
    cmd_vel_body_m_s: ArrayLike | None = None,
) -> FollowerMetrics:
    """All metrics of one follower. RMS/max use samples at t ≥ start_s + settle_s (None if none).

    `cmd_vel_body_m_s`, optional (n, 2) commanded velocities, adds the chattering measure.
    """
    t, x, y, e = _arrays(t_s, ex, ey, epsi)
    late = t >= start_s + settle_s
    norm, yaw = np.hypot(x[late], y[late]), np.abs(e[late])
    have = bool(late.any())
    chatter = None
    if cmd_vel_body_m_s is not None:
        chatter = chatter_rms(t, cmd_vel_body_m_s, from_s=start_s + settle_s)
    return FollowerMetrics(
        convergence_s=convergence_time(t, x, y, start_s=start_s, threshold_m=threshold_m),
        rms_m=float(np.sqrt(np.mean(norm**2))) if have else None,
        max_m=float(norm.max()) if have else None,
        yaw_rms_rad=float(np.sqrt(np.mean(yaw**2))) if have else None,
        yaw_max_abs_rad=float(yaw.max()) if have else None,
        yaw_band=yaw_band_check(t, e, start_s=start_s),
        chatter_rms_m_s2=chatter,
    )


class RunningRms:
    """Each follower's RMS position error |(ex, ey)| (m) over one flight's growing series, kept up
    as samples are added (each ``update`` reads only the new ones: a status polled at the
    station's rate over a 100-vehicle fleet must not recompute every series).

    Two figures: over every sample since formation start (``update``'s result), and, as
    ``follower_metrics`` computes ``rms_m``, over the samples at t ≥ ``settle_s`` (``settled``; a
    follower is absent until it has one). As ``FlightRecord.metrics``, only a series as long as
    the times counts towards ``settled``. ``flight`` identifies the flight (a new one starts over).
    """

    def __init__(self) -> None:
        self.settled: dict[int, float] = {}
        self._flight: object | None = None
        self._n: dict[int, int] = {}
        self._sum_sq: dict[int, float] = {}
        self._n_late: dict[int, int] = {}
        self._sum_sq_late: dict[int, float] = {}

    def update(self, flight: object, t_s: Sequence[float], errors: Mapping[int, Sequence[Sequence[float]]],
               settle_s: float) -> dict[int, float]:
        """``t_s``: sample times (s from formation start); ``errors``: per follower (ex, ey, eψ)."""
        if flight is not self._flight:
            self._flight, self._n, self._sum_sq = flight, {}, {}
            self._n_late, self._sum_sq_late, self.settled = {}, {}, {}
        out = {}
        for s, errs in errors.items():
            n = self._n.get(s, 0)
            acc = self._sum_sq.get(s, 0.0)
            n_late = self._n_late.get(s, 0)
            acc_late = self._sum_sq_late.get(s, 0.0)
            aligned = len(errs) == len(t_s)
            for i in range(n, len(errs)):
                ex, ey = errs[i][0], errs[i][1]
                sq = ex * ex + ey * ey
                acc += sq
                if aligned and t_s[i] >= settle_s:
                    acc_late += sq
                    n_late += 1
            self._n[s], self._sum_sq[s] = len(errs), acc
            self._n_late[s], self._sum_sq_late[s] = n_late, acc_late
            if errs:
                out[s] = math.sqrt(acc / len(errs))
            if n_late:
                self.settled[s] = math.sqrt(acc_late / n_late)
        return out
