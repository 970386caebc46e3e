"""Logging for the ``gcs`` programs (station and ``gcs tui``): stdlib ``logging``, configured once
at start by the CLI.

Every module logs through ``logging.getLogger(__name__)``; only the program's entry point
decides where records go. ``configure_logging`` installs one handler on the root logger
(writing to whatever ``sys.stderr`` is when a record comes, unless given a stream) and sets
the root level; a few chatty libraries (``QUIET_LIBRARIES``) stay at WARNING, so ``--debug``
does not drown the station's records in matplotlib's font search.

While a Textual TUI owns the terminal nothing may be written to it: ``logging_to(stream)``
sends the records to ``stream`` (the run's ``gcs.log``) for the duration of a ``with`` block.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

LEVEL_NAMES = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")
DEFAULT_LEVEL = logging.WARNING
QUIET_LIBRARIES = ("matplotlib", "PIL", "asyncio")
FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
HANDLER_NAME = "skein-gcs"


def parse_level(text: str) -> int:
    """``--log-level`` values: a level name (any case) or a number."""
    name = text.strip().upper()
    if name in LEVEL_NAMES:
        return int(logging.getLevelName(name))
    if name.isdigit():
        return int(name)
    raise argparse.ArgumentTypeError(f"invalid log level {text!r}: one of {', '.join(LEVEL_NAMES)}")


def add_logging_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("logging")
    g.add_argument("--log-level", type=parse_level, default=DEFAULT_LEVEL, metavar="LEVEL",
                   help="log records of this level and above to stderr: DEBUG, INFO, WARNING, ERROR or "
                        "CRITICAL (default WARNING; with the TUI they go to gcs.log in the log directory)")
    g.add_argument("--debug", action="store_true",
                   help="--log-level DEBUG, and a fatal error prints its full traceback instead of one line")


def level_of(args: argparse.Namespace) -> int:
    return logging.DEBUG if getattr(args, "debug", False) else int(getattr(args, "log_level", DEFAULT_LEVEL))


class StderrHandler(logging.StreamHandler[TextIO]):
    """A stream handler that, unless given a stream, writes to the ``sys.stderr`` of the moment
    (like ``logging.lastResort``): a replaced ``sys.stderr`` (pytest's capture) is followed."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self._stream: TextIO | None = None
        super().__init__(stream)

    @property
    def stream(self) -> TextIO:
        return sys.stderr if self._stream is None else self._stream

    @stream.setter
    def stream(self, value: TextIO | None) -> None:
        self._stream = None if value is sys.stderr else value


def configure_logging(level: int = DEFAULT_LEVEL, stream: TextIO | None = None) -> StderrHandler:
    """Send records of ``level`` and above to ``stream`` (default: ``sys.stderr``).

    Idempotent: a handler installed by an earlier call is replaced, so ``main()`` run twice in
    one process (tests) does not log every record twice."""
    root = logging.getLogger()
    for old in [h for h in root.handlers if h.get_name() == HANDLER_NAME]:
        root.removeHandler(old)
    handler = StderrHandler(stream)
    handler.set_name(HANDLER_NAME)
    handler.setFormatter(logging.Formatter(FORMAT))
    handler.setLevel(level)
    root.addHandler(handler)
    root.setLevel(level)
    for name in QUIET_LIBRARIES:
        logging.getLogger(name).setLevel(max(level, logging.WARNING))
    return handler


def installed_handler() -> StderrHandler | None:
    for h in logging.getLogger().handlers:
        if h.get_name() == HANDLER_NAME and isinstance(h, StderrHandler):
            return h
    return None


@contextmanager
def logging_to(stream: TextIO) -> Iterator[None]:
    """Within the block, the handler of ``configure_logging`` writes to ``stream`` (e.g. the
    run's ``gcs.log`` while the TUI owns the terminal); afterwards, to where it wrote before."""
    handler = installed_handler()
    if handler is None:
        yield
        return
    previous = handler.setStream(stream)
    try:
        yield
    finally:
        if previous is not None:
            handler.setStream(previous)
