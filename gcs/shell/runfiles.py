"""What a run writes: its directory (claimed and locked, ``gcs.shell.rundir``), the tlog of every
packet both ways, the journal ``gcs rebuild`` needs (``gcs.shell.journal``) and, at the end, the
reports (``formation.report``). Nothing is written before the station knows it can run: the
station claims the directory only after everything that may refuse has passed."""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from formation.report import FlightReport, write_reports
from gcs.config import GcsConfig, default_config_text
from gcs.shell.journal import Journal, RunStart
from gcs.shell.rundir import RunDir
from gcs.shell.tlog import TlogWriter

logger = logging.getLogger(__name__)

TLOG_NAME = "flight.tlog"
# Set to anything but "" or "0": a run (and ``gcs rebuild``) writes no PNG figures (~2.5 s of
# matplotlib at the end of a short run; the test suite sets it where it does not look at them).
NO_PLOTS_ENV = "SKEIN_NO_PLOTS"


def figures_wanted() -> bool:
    """Whether the reports include the PNG figures (``NO_PLOTS_ENV`` unset, empty or 0)."""
    return os.environ.get(NO_PLOTS_ENV, "") in ("", "0")


def config_text(cfg: GcsConfig) -> str | None:
    """The config as flown (copied to the run directory), or None if its file went away since it
    was loaded (a rebuild then needs ``--config``)."""
    if cfg.source.startswith("<"):
        return default_config_text()
    try:
        return Path(cfg.source).read_text(encoding="utf-8")
    except OSError as exc:
        logger.warning("config %s not copied to the run directory: %s", cfg.source, exc)
        return None


def copy_route_file(cfg: GcsConfig, run_dir: Path) -> None:
    """A route's mission file beside the copied config, at the same relative path (so ``gcs
    rebuild`` of the run finds it); a file outside the config's directory is left where it is."""
    f = cfg.trajectory.file
    if f is None or cfg.source.startswith("<"):
        return
    rel = os.path.relpath(f, Path(cfg.source).parent)
    if rel.startswith("..") or os.path.isabs(rel):
        return
    try:
        (run_dir / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(f, run_dir / rel)
    except OSError as exc:
        logger.warning("route file %s not copied to the run directory: %s", f, exc)


class RunFiles:
    def __init__(self, run_dir: RunDir) -> None:
        self.run_dir = run_dir
        self.path = run_dir.path
        self.tlog: TlogWriter | None = None
        self.journal: Journal | None = None

    def open(self, cfg: GcsConfig, start: RunStart) -> None:
        """The tlog, and the journal: start.json, config.toml, requests.jsonl, ticks.f64."""
        self.tlog = TlogWriter(self.path / TLOG_NAME)
        self.journal = Journal(self.path, start, config_text(cfg))
        copy_route_file(cfg, self.path)

    def flush(self) -> None:
        """To the disk now: a SIGKILL loses at most what came since (``gcs rebuild`` replays up to here)."""
        if self.tlog is not None:
            self.tlog.flush()
        if self.journal is not None:
            self.journal.flush()

    def close(self, report: FlightReport, extra: dict[str, Any], say: Callable[[str], None]) -> None:
        """Close the tlog and the journal, write the reports, release the directory."""
        if self.tlog is not None:
            self.tlog.close()
        if self.journal is not None:
            self.journal.close()
        try:
            written = write_reports(report, self.path, extra=extra, plots=figures_wanted())
        except OSError as exc:  # a full disk must not hide why the run ended; the tlog is already closed
            logger.debug("writing the reports failed", exc_info=True)
            say(f"[gcs] could not write the reports to {self.path}: {exc}")
        else:
            say(f"[gcs] wrote {', '.join(p.name for p in written)} and {TLOG_NAME} to {self.path}")
        self.run_dir.release()


__all__ = ["NO_PLOTS_ENV", "TLOG_NAME", "RunFiles", "config_text", "copy_route_file", "figures_wanted"]
