"""What a run leaves in its log directory (besides the .tlog written during the flight).

- ``metrics.json``: per follower sysid, ``convergence_s, rms_m, max_m, yaw_rms_rad,
  yaw_max_abs_rad`` (``formation.metrics``, the offline simulator's form), from telemetry;
- ``run.json``: the outcome, the reason, the phase log and the extra metrics;
- ``trajectory.csv``: ``t_s,sysid,n_m,e_m,d_m,yaw_rad`` in the formation frame (telemetry);
- with matplotlib: ``trajectories_3d.png``, ``xy.png``, ``errors_xy.png`` (ex, ey over the
  first 10 s) and ``error_yaw.png`` (eψ).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from gcs.mission import Mission

FIRST_SECONDS = 10.0


def write_reports(mission: Mission, log_dir: Path, *, extra: dict[str, Any] | None = None) -> list[Path]:
    log_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    metrics = mission.metrics()
    path = log_dir / "metrics.json"
    path.write_text(json.dumps({str(s): m.to_json_dict() for s, m in sorted(metrics.items())}, indent=2) + "\n")
    written.append(path)

    result = mission.result
    run = {
        "ok": bool(result and result.ok),
        "reason": result.reason if result else "not finished",
        "interrupted": mission.interrupted,
        "final_phase": mission.phase.value,
        "formation_start_s": mission.formation_start_s,
        "fly_start_s": mission.fly_start_s,
        "events": [{"t_s": t, "text": text} for t, text in mission.events],
        "extras": {str(s): m.extras_json_dict() for s, m in sorted(metrics.items())},
        **(extra or {}),
    }
    path = log_dir / "run.json"
    path.write_text(json.dumps(run, indent=2, default=str) + "\n")
    written.append(path)

    rec = mission.record
    path = log_dir / "trajectory.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "sysid", "n_m", "e_m", "d_m", "yaw_rad"])
        for sysid, rows in sorted(rec.positions.items()):
            for t, (n, e, d, yaw) in zip(rec.t_s, rows, strict=False):
                w.writerow([f"{t:.3f}", sysid, f"{n:.4f}", f"{e:.4f}", f"{d:.4f}", f"{yaw:.5f}"])
    written.append(path)
    written.extend(write_figures(mission, log_dir))
    return written


def write_figures(mission: Mission, log_dir: Path) -> list[Path]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    rec = mission.record
    if not rec.t_s:
        return []
    out: list[Path] = []
    leader = mission.plan.leader

    def label(s: int) -> str:
        return f"leader {s}" if s == leader else f"follower {s}"

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for s, rows in sorted(rec.positions.items()):
        ax.plot([r[1] for r in rows], [r[0] for r in rows], [-r[2] for r in rows], label=label(s))
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("up (m)")
    ax.legend()
    out.append(_save(fig, log_dir / "trajectories_3d.png", plt))

    fig, ax = plt.subplots(figsize=(7, 6))
    for s, rows in sorted(rec.positions.items()):
        ax.plot([r[1] for r in rows], [r[0] for r in rows], label=label(s))
    ax.plot([r[1] for r in rec.reference], [r[0] for r in rec.reference], "k:", lw=0.8, label="reference")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    out.append(_save(fig, log_dir / "xy.png", plt))

    n = sum(1 for t in rec.t_s if t <= FIRST_SECONDS)
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for s, e in sorted(rec.errors.items()):
        ax1.plot(rec.t_s[:n], [x[0] for x in e[:n]], label=label(s))
        ax2.plot(rec.t_s[:n], [x[1] for x in e[:n]], label=label(s))
    ax1.set_ylabel("ex (m)")
    ax2.set_ylabel("ey (m)")
    ax2.set_xlabel("time since formation start (s)")
    ax1.legend()
    out.append(_save(fig, log_dir / "errors_xy.png", plt))

    fig, ax = plt.subplots(figsize=(7, 4))
    for s, e in sorted(rec.errors.items()):
        ax.plot(rec.t_s, [x[2] for x in e], label=label(s))
    ax.set_ylabel("eψ (rad)")
    ax.set_xlabel("time since formation start (s)")
    ax.legend()
    out.append(_save(fig, log_dir / "error_yaw.png", plt))
    return out


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
