"""Where one ground-station run writes its files, claimed only once the station knows it can run.

The rule (also in the README and ``gcs --help``):

- ``--log-dir DIR`` (``per_run=False``): the files go in DIR exactly as given (scripts and tests
  read ``DIR/metrics.json``). A later run in the same DIR replaces them; a run while another
  live gcs holds ``DIR/gcs.lock`` is refused (``RunDirInUse``, exit status 2), so two
  processes never write the same directory.
- without it (``per_run=True``), the config's ``gcs.log_dir`` (e.g. ``logs/default``) is a base
  directory: every run gets its own ``BASE/<UTC time>-<pid>/`` (``20250101T120000Z-4242``) and
  ``BASE/latest`` is a symlink to the newest run, updated when a run starts.

The lock is an advisory ``flock`` on ``gcs.lock`` (it holds the owner's pid): the kernel
releases it when the process ends, however it ends, so a crashed run never blocks the next one.
Nothing is truncated before the lock is held: a refused run leaves the directory as it was.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

logger = logging.getLogger(__name__)

LOCK_NAME = "gcs.lock"
LATEST_NAME = "latest"


class RunDirInUse(OSError):
    """Another live process holds the directory's lock."""

    def __init__(self, path: Path, owner: str) -> None:
        super().__init__(errno.EBUSY, f"log directory {path} is in use by another gcs ({owner}); "
                                      "give another --log-dir, or none to get a new directory per run")
        self.path = path

    def __str__(self) -> str:
        return str(self.strerror)


@dataclass
class RunDir:
    """A claimed run directory: ``path`` is where the files go; ``release()`` drops the lock."""

    path: Path
    _fd: int | None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing drops the flock; the file stays (see the module docstring)
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None


def run_name(now_unix_s: float, pid: int) -> str:
    """``<UTC time>-<pid>``: sorts by start time, unique per process."""
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(now_unix_s)) + f"-{pid}"


def _lock(path: Path) -> int:
    """Lock ``path/gcs.lock`` or raise ``RunDirInUse``; the lock file is not truncated until held."""
    lock_path = path / LOCK_NAME
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        try:
            owner = os.pread(fd, 200, 0).decode("utf-8", "replace").split()
        finally:
            os.close(fd)
        raise RunDirInUse(path, f"pid {owner[0]}" if owner else "pid unknown") from None
    except BaseException:
        os.close(fd)
        raise
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def _point_latest(base: Path, name: str) -> None:
    """``base/latest`` -> ``name`` (relative), replaced atomically; a failure is only a warning."""
    latest = base / LATEST_NAME
    tmp = base / f".{LATEST_NAME}.{os.getpid()}"
    try:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        os.symlink(name, tmp)
        os.replace(tmp, latest)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        logger.warning("could not point %s at %s: %s", latest, name, exc)


def claim_run_dir(log_dir: Path, *, per_run: bool, now_unix_s: float | None = None) -> RunDir:
    """Create and lock where this run writes (see the module docstring)."""
    if not per_run:
        log_dir.mkdir(parents=True, exist_ok=True)
        return RunDir(log_dir, _lock(log_dir))
    log_dir.mkdir(parents=True, exist_ok=True)
    name = run_name(time.time() if now_unix_s is None else now_unix_s, os.getpid())
    for n in range(1, 100):  # time + pid is fresh unless one process starts two runs in a second
        candidate = name if n == 1 else f"{name}.{n}"
        with contextlib.suppress(FileExistsError):
            (log_dir / candidate).mkdir()  # never an existing directory: no run reuses another's
            name = candidate
            break
    else:
        raise FileExistsError(errno.EEXIST, f"{log_dir}: no fresh run directory for {name}")
    path = log_dir / name
    run = RunDir(path, _lock(path))
    _point_latest(log_dir, name)
    return run


__all__ = ["LATEST_NAME", "LOCK_NAME", "RunDir", "RunDirInUse", "claim_run_dir", "run_name"]
