"""``gcs rebuild RUN_DIR``: the reports of a run rebuilt from its tlog (after a SIGKILL, a power cut).

A gcs killed without warning leaves ``flight.tlog`` (every packet, both directions, flushed as
it goes) and the journal (``gcs.shell.journal``: the clock, the config as flown, the operator's
requests) but no ``metrics.json``. This flies the same mission again, offline and sans-IO, over
what was recorded: every received packet goes through the same station core
(``gcs.core.station.StationCore``, built as the station builds it) at its recorded sim time, the
journal's requests reach the mission when they did, and the mission ticks when the original did.
Nothing is sent anywhere. The mission's record then gives the same ``metrics.json``, ``run.json``,
``trajectory.csv``, ``errors.csv`` (and figures) as a run that ended normally; ``run.json`` says
``"rebuilt_from": "flight.tlog"`` and how far the record goes.

The journal records every control tick's time (``ticks.f64``), so the replayed mission ticks
exactly where the original did and decides as it did from the same packets in the same order.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

from formation.mission import events as ev
from formation.mission.text import result_text
from formation.report import report_from_mission, write_reports
from gcs.config import ConfigError, load_config
from gcs.core.station import StationCore
from gcs.shell.journal import CONFIG_NAME, RunStart, read_requests, read_start, read_ticks
from gcs.shell.runfiles import TLOG_NAME, figures_wanted
from gcs.shell.tlog import read_tlog
from mavwire.header import source_system


def replay(run_dir: Path, *, config: Path | None = None) -> tuple[StationCore, RunStart, float]:
    """Fly the run's mission again over its tlog; (core, start, sim time of the last record).

    The three recorded streams (received packets, control ticks, outside events) are merged by
    sim time, so the mission sees what it saw, in the order it saw it."""
    start = read_start(run_dir)
    cfg = load_config(config or run_dir / CONFIG_NAME)
    core = StationCore.build(cfg, speedup=start.speedup, operator=start.operator, duration_s=start.duration_s)
    mission = core.mission
    records = [(start.sim_time_s(u), f) for u, f in read_tlog(run_dir / TLOG_NAME)
               if source_system(f) != start.gcs_sysid]  # what the gcs sent: the replay sends its own (nowhere)
    last_s = records[-1][0] if records else 0.0
    ticks = read_ticks(run_dir)
    if not ticks:  # a run without ticks.f64: the control timer's grid
        period_s = 1.0 / cfg.gcs.control_rate_hz
        ticks = [i * period_s for i in range(int(last_s / period_s) + 2)]
    requests = read_requests(run_dir)
    # One time line: (t, order, kind, payload); at equal times packets come first (they were
    # read before the clock that stamped the tick or request). What the core returns goes nowhere:
    # the original sent it.
    timeline: list[tuple[float, int, int, object]] = [(t, 0, i, f) for i, (t, f) in enumerate(records)]
    timeline += [(t, 1, i, None) for i, t in enumerate(ticks)]
    timeline += [(t, 2, i, e) for i, (t, e) in enumerate(requests)]
    timeline.sort(key=lambda x: (x[0], x[1], x[2]))
    for t_s, kind, _, payload in timeline:
        if mission.finished:
            break
        if kind == 0:
            assert isinstance(payload, bytes)
            core.receive(("tlog", source_system(payload)), payload, t_s, datagram=True)
        elif kind == 1:
            core.tick(t_s)
        elif isinstance(payload, ev.Request):
            core.request(partial(_with_id, payload), t_s)
        else:
            core.send(payload, t_s)  # type: ignore[arg-type]
    return core, start, last_s


def _with_id(event: ev.Request, rid: int) -> ev.Request:
    from dataclasses import replace

    return replace(event, request_id=rid)


def rebuild(run_dir: Path, out: Path | None = None, *, config: Path | None = None,
            printer: Callable[[str], None] = print) -> list[Path]:
    """Replay ``run_dir`` and write its reports into ``out`` (default: ``run_dir``)."""
    core, start, last_s = replay(run_dir, config=config)
    mission = core.mission
    extras = {"rebuilt_from": TLOG_NAME, "recorded_until_s": last_s, "speedup": start.speedup,
              "config": str(config or run_dir / CONFIG_NAME)}
    report = report_from_mission(mission, core.events, separation=core.separation.report())
    written = write_reports(report, out or run_dir, extra=extras, plots=figures_wanted())
    outcome = result_text(mission.result) if mission.result else f"not finished (phase {mission.phase.value})"
    printer(f"[gcs] rebuilt from {run_dir / TLOG_NAME} up to sim time {last_s:.1f} s: {outcome}; "
            f"wrote {', '.join(p.name for p in written)} to {out or run_dir}")
    return written


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gcs rebuild", description=(
        "Rebuild a run's reports (metrics.json, run.json, trajectory.csv, errors.csv, figures) from its "
        "flight.tlog and journal, e.g. after the gcs was killed (SIGKILL) before it could write them."))
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="the run's log directory (holds flight.tlog)")
    p.add_argument("--out", type=Path, metavar="DIR", help="write the reports here (default: RUN_DIR)")
    p.add_argument("--config", type=Path, metavar="FILE",
                   help="the config the run flew (default: RUN_DIR/config.toml, copied there at start)")
    return p


def rebuild_main(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(list(argv))
    missing = [n for n in (TLOG_NAME, "start.json") if not (args.run_dir / n).is_file()]
    if missing:
        print(f"gcs rebuild: error: {args.run_dir}: no {' or '.join(missing)} (not a gcs run directory?)",
              file=sys.stderr)
        return 2
    try:
        rebuild(args.run_dir, args.out, config=args.config, printer=lambda s: print(s, flush=True))
    except ConfigError as exc:
        print(f"gcs rebuild: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as exc:
        print(f"gcs rebuild: error: {exc}", file=sys.stderr)
        return 2
    return 0


__all__ = ["build_parser", "rebuild", "rebuild_main", "replay"]
