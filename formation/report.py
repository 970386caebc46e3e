"""One report for both paths: what a flight leaves in its output directory.

The ground station (from telemetry) and the offline simulator (from the true states) each turn
their run into a ``FlightReport``; ``write_reports`` writes the same files with the same schema:

- ``metrics.json``: per follower sysid exactly ``convergence_s, rms_m, max_m, yaw_rms_rad,
  yaw_max_abs_rad`` (``formation.metrics``), nothing else at that level;
- ``run.json``: the outcome (``ok``, ``reason``, ``interrupted``, ``final_phase``), the times
  (``formation_start_s``, ``fly_start_s``, ``end_s``), the per-follower extra figures (yaw band,
  chattering), the mission's events (typed: ``t_s, kind, severity, sysid, text``; a
  ``slots_assigned`` event also its ``assignment``: cause, slots, moved, costs) and the run's
  own extras (speedup, config, setpoints sent/dropped...);
- ``trajectory.csv``: ``t_s,sysid,n_m,e_m,d_m,yaw_rad``, formation frame (NED about the leader's
  home), ``t_s`` in seconds since formation start;
- ``errors.csv``: ``t_s,sysid,ex_m,ey_m,epsi_rad,vx_cmd_m_s,vy_cmd_m_s`` per follower and control
  tick (plus the law's own measured errors when they differ from the reported ones);
- with matplotlib: the paper's Figs 5–8 (``fig5_trajectories_3d.png``, ``fig6_trajectories_xy.png``,
  ``fig7_errors_xy.png``, ``fig8_yaw_error.png``) and ``commands_vx.png`` (``formation.plots``:
  east right, north up, altitude up), and ``separation.png`` (the closest pair's distance over
  the run, against the safety radius and the guard's limit).

``run.json``'s ``separation`` (``formation.separation``): the run's minimum pairwise 3-D distance
between airborne vehicles (``min_m``), the ``pair``, when (``at_s``, since formation start:
negative in the take-off), the ``radius_m`` (``[formation] safety_radius_m``) and ``inside``, per
pair that came within it, ``inside_s`` and its own ``min_m``. The ground station measures it on
its observations (every control tick), the offline simulator on the true states.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from formation.metrics import PAPER_YAW_BAND_RAD, FollowerMetrics
from formation.mission.effects import Notice, NoticeKind, TimedNotice
from formation.mission.machine import Mission
from formation.mission.text import describe, result_text
from formation.separation import SeparationReport


@dataclass(frozen=True)
class Track:
    """One vehicle's pose over time: ``t_s`` since formation start, formation frame NED m, yaw rad."""

    t_s: np.ndarray
    n_m: np.ndarray
    e_m: np.ndarray
    d_m: np.ndarray
    yaw_rad: np.ndarray


@dataclass(frozen=True)
class ErrorSeries:
    """One follower per control tick: ``t_s`` since formation start, errors (m, m, rad), commands (m/s)."""

    t_s: np.ndarray
    ex_m: np.ndarray
    ey_m: np.ndarray
    epsi_rad: np.ndarray
    vx_cmd_m_s: np.ndarray
    vy_cmd_m_s: np.ndarray
    measured: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # the law's own (ex, ey, eψ)


@dataclass(frozen=True)
class ReportEvent:
    t_s: float  # since the mission started
    kind: str
    severity: int
    sysid: int | None
    text: str
    # slots_assigned: {cause, slots {sysid: [dx_m, dy_m, dalt_m]}, moved, cost_m2, given_cost_m2}
    assignment: Mapping[str, Any] | None = None


@dataclass(frozen=True)
class FlightReport:
    leader: int
    followers: tuple[int, ...]
    ok: bool
    reason: str
    interrupted: bool
    final_phase: str
    formation_start_s: float | None
    fly_start_s: float | None
    end_s: float | None
    metrics: Mapping[int, FollowerMetrics]
    tracks: Mapping[int, Track]
    errors: Mapping[int, ErrorSeries]
    law: str = ""
    events: Sequence[ReportEvent] = ()
    extras: Mapping[str, Any] = field(default_factory=dict)
    separation: SeparationReport | None = None  # how close the vehicles came (the whole run, airborne)
    min_separation_m: float = 0.0  # the guard's limit, drawn in the separation figure

    def label(self, sysid: int) -> str:
        return f"{'leader' if sysid == self.leader else 'follower'} {sysid}"


def _a(values: Sequence[float]) -> np.ndarray:
    return np.asarray(values, dtype=float)


def report_events(events: Sequence[TimedNotice], started_s: float | None) -> list[ReportEvent]:
    t0 = started_s or 0.0
    return [ReportEvent(e.t_s - t0, e.notice.kind.value, int(e.notice.severity), e.notice.sysid, describe(e.notice),
                        _assignment(e.notice))
            for e in events]


def _assignment(n: Notice) -> dict[str, Any] | None:
    if n.kind is not NoticeKind.SLOTS_ASSIGNED:
        return None
    d = n.data
    return {"cause": d["cause"].value, "slots": {str(s): list(o) for s, o in sorted(d["slots"].items())},
            "moved": list(d["moved"]), "cost_m2": d["cost_m2"], "given_cost_m2": d["given_cost_m2"]}


def report_from_mission(mission: Mission, events: Sequence[TimedNotice] = (), *,
                        extras: Mapping[str, Any] | None = None,
                        separation: SeparationReport | None = None) -> FlightReport:
    """The report of a mission flown from telemetry (the law's own measurements)."""
    rec = mission.record
    tracks = {}
    for s, rows in sorted(rec.positions.items()):
        a = np.asarray(rows, dtype=float).reshape(-1, 4)
        tracks[s] = Track(_a(rec.t_of[s]), a[:, 0], a[:, 1], a[:, 2], a[:, 3])
    errors = {}
    for s, e in sorted(rec.errors.items()):
        a = np.asarray(e, dtype=float).reshape(-1, 3)
        c = np.asarray(rec.cmd_body[s], dtype=float).reshape(-1, 2)
        errors[s] = ErrorSeries(_a(rec.t_of[s][-len(a):]), a[:, 0], a[:, 1], a[:, 2], c[:, 0], c[:, 1])
    result = mission.result
    end = None if not rec.t_s or mission.formation_start_s is None else mission.formation_start_s + rec.t_s[-1]
    return FlightReport(
        leader=mission.roster.leader, followers=mission.roster.followers, ok=bool(result and result.ok),
        reason=result_text(result) if result else "not finished", interrupted=mission.interrupted,
        final_phase=mission.phase.value, formation_start_s=mission.formation_start_s,
        fly_start_s=mission.fly_start_s, end_s=end, metrics=mission.metrics(), tracks=tracks, errors=errors,
        law=mission.plan.law.switching, events=report_events(events, mission.started_s),
        extras={"frame_alignment": mission.datum.summary(), "safety_filter": mission.safety.summary(),
                **(extras or {})},
        separation=separation, min_separation_m=mission.plan.min_separation_m,
    )


def write_reports(report: FlightReport, out: Path, *, extra: Mapping[str, Any] | None = None,
                  plots: bool = True) -> list[Path]:
    """Write every file of ``report`` into ``out`` (created); the figures if matplotlib is there."""
    out.mkdir(parents=True, exist_ok=True)
    written = [_metrics(report, out / "metrics.json"), _run(report, out / "run.json", extra),
               _trajectory(report, out / "trajectory.csv"), _errors(report, out / "errors.csv")]
    if plots and importlib.util.find_spec("matplotlib") is not None and report.errors:
        written += write_figures(report, out)
    return written


def _json_safe(x: Any) -> Any:
    """NaN and infinities as null: JSON has no such numbers (readers choke on them)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


def _metrics(r: FlightReport, path: Path) -> Path:
    doc = {str(s): m.to_json_dict() for s, m in sorted(r.metrics.items())}
    path.write_text(json.dumps(_json_safe(doc), indent=2, allow_nan=False) + "\n")
    return path


def _run(r: FlightReport, path: Path, extra: Mapping[str, Any] | None) -> Path:
    doc = {
        "ok": r.ok, "reason": r.reason, "interrupted": r.interrupted, "final_phase": r.final_phase,
        "formation_start_s": r.formation_start_s, "fly_start_s": r.fly_start_s, "end_s": r.end_s,
        "followers": {str(s): m.extras_json_dict() for s, m in sorted(r.metrics.items())},
        "events": [{"t_s": e.t_s, "kind": e.kind, "severity": e.severity, "sysid": e.sysid, "text": e.text,
                    **({} if e.assignment is None else {"assignment": e.assignment})} for e in r.events],
        "extras": {**r.extras, **(extra or {})},
        "separation": None if r.separation is None else r.separation.to_json(r.formation_start_s or 0.0),
    }
    path.write_text(json.dumps(_json_safe(doc), indent=2, default=str, allow_nan=False) + "\n")
    return path


def _trajectory(r: FlightReport, path: Path) -> Path:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "sysid", "n_m", "e_m", "d_m", "yaw_rad"])
        # Time-major, one row per vehicle at each instant it was recorded (after a failover or a
        # dropped follower the vehicles recorded change).
        rows = sorted((float(tr.t_s[i]), s, i) for s, tr in r.tracks.items() for i in range(len(tr.t_s)))
        for t, s, i in rows:
            tr = r.tracks[s]
            w.writerow([f"{t:.4f}", s, f"{tr.n_m[i]:.4f}", f"{tr.e_m[i]:.4f}", f"{tr.d_m[i]:.4f}",
                        f"{tr.yaw_rad[i]:.5f}"])
    return path


def _errors(r: FlightReport, path: Path) -> Path:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        measured = any(e.measured is not None for e in r.errors.values())
        w.writerow(["t_s", "sysid", "ex_m", "ey_m", "epsi_rad", "vx_cmd_m_s", "vy_cmd_m_s"]
                   + (["ex_meas_m", "ey_meas_m", "epsi_meas_rad"] if measured else []))
        for s, e in sorted(r.errors.items()):
            cols = [e.ex_m, e.ey_m, e.epsi_rad, e.vx_cmd_m_s, e.vy_cmd_m_s] + (list(e.measured or ()) if measured
                                                                                 else [])
            for i in range(len(e.t_s)):
                w.writerow([f"{e.t_s[i]:.4f}", s, *(f"{c[i]:.5f}" if i < len(c) else "" for c in cols)])
    return path


def write_figures(r: FlightReport, out: Path) -> list[Path]:
    """The paper's Figs 5–8 for one run (plus the commanded forward velocity)."""
    from formation import plots

    tracks = {r.label(s): (tr.n_m, tr.e_m, tr.d_m) for s, tr in sorted(r.tracks.items())}
    errs = {r.label(s): (e.t_s, e.ex_m, e.ey_m) for s, e in sorted(r.errors.items())}
    yaws = {r.label(s): (e.t_s, e.epsi_rad) for s, e in sorted(r.errors.items())}
    cmds = {r.label(s): (e.t_s, e.vx_cmd_m_s) for s, e in sorted(r.errors.items())}
    law = f", law {r.law}" if r.law else ""
    sep = r.separation
    extra = []
    if sep is not None and sep.t_s:
        t0 = r.formation_start_s or 0.0
        c = sep.closest
        assert c is not None
        extra.append(plots.separation(
            np.asarray(sep.t_s) - t0, np.asarray(sep.closest_m), out / "separation.png", radius_m=sep.radius_m,
            min_separation_m=r.min_separation_m, closest=(c.t_s - t0, c.distance_m, f"{c.a}–{c.b}")))
    return [
        plots.trajectories_3d(tracks, out / "fig5_trajectories_3d.png"),
        plots.trajectories_xy(tracks, out / "fig6_trajectories_xy.png"),
        plots.formation_errors(errs, out / "fig7_errors_xy.png", window_s=10.0),
        plots.yaw_errors(yaws, out / "fig8_yaw_error.png", band_rad=PAPER_YAW_BAND_RAD, detail_s=10.0,
                         title=f"Yaw error $e_\\psi$ (dashed: the paper's first-5-s band){law}"),
        plots.command_traces(cmds, out / "commands_vx.png", title=f"Follower forward-velocity command{law}"),
        *extra,
    ]


