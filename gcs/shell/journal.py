"""The run's journal: what a replay of the tlog needs besides the tlog (``gcs.shell.rebuild``).

A run directory gets two small files next to ``flight.tlog``, both written as the run goes, so a
SIGKILLed gcs leaves them complete up to its last moment:

- ``start.json``, once the run starts: the clock (``t0_unix_s``: the UNIX time of sim time 0,
  ``speedup``: sim seconds per wall second; the tlog's stamps are UNIX wall time), the mission's
  kind (operator or automatic), ``duration_s`` and the gcs's own sysid; ``config.toml`` beside
  it is the configuration as flown (its text, so a later edit of the file changes nothing);
- ``requests.jsonl``, one line per event that reached the mission from outside the link: the
  operator's requests (from the bus or the TUI), interrupts (Ctrl-C, SIGTERM, quit) and spawned
  vehicles that exited, each with its sim time ``t_s``. Every line is flushed when written.
- ``ticks.f64``: the sim time of every control tick, little-endian float64s (the control tick
  runs on a timer and on fresh telemetry: only its record lets a replay tick where it did);
  flushed with the tlog (``flush()``), once per tick.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, BinaryIO, TextIO, get_args

from formation.mission import events as ev
from formation.mission.actions import Action, ActionKind
from formation.mission.effects import InterruptCause
from formation.shapes import Offset

START_NAME = "start.json"
CONFIG_NAME = "config.toml"
REQUESTS_NAME = "requests.jsonl"
TICKS_NAME = "ticks.f64"
_F64 = struct.Struct("<d")

_TYPES: dict[str, type] = {t.__name__: t for t in (*get_args(ev.Request), ev.Interrupt, ev.VehicleExited)}


@dataclass(frozen=True)
class RunStart:
    """How to turn the tlog's UNIX stamps into the run's sim time, and which mission flew."""

    t0_unix_s: float
    speedup: float
    operator: bool
    duration_s: float | None
    gcs_sysid: int

    def sim_time_s(self, unix_s: float) -> float:
        return (unix_s - self.t0_unix_s) * self.speedup


def encode_event(t_s: float, event: ev.Event) -> str:
    """One journal line (JSON, no newline) for an outside event at sim time ``t_s``."""
    name = type(event).__name__
    if name not in _TYPES:
        raise TypeError(f"not a journal event: {name}")
    body: dict[str, Any] = asdict(event)
    if isinstance(event, ev.SetOffsets):
        body["offsets"] = {str(s): asdict(o) for s, o in event.offsets.items()}
    if isinstance(event, ev.VehicleCommands):
        body["actions"] = [{"kind": a.kind.value, "alt_m": a.alt_m, "mode": a.mode} for a in event.actions]
    if isinstance(event, ev.Interrupt):
        body["cause"] = event.cause.value
    return json.dumps({"t_s": t_s, "type": name, "event": body}, allow_nan=False)


def decode_event(line: str) -> tuple[float, ev.Event]:
    """The inverse of ``encode_event``; ``ValueError`` for a line that is not one."""
    try:
        d = json.loads(line)
        cls = _TYPES[d["type"]]
        body: dict[str, Any] = dict(d["event"])
        t_s = float(d["t_s"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"not a journal line: {line[:80]!r}") from exc
    try:
        if cls is ev.SetOffsets:
            body["offsets"] = {int(s): Offset(**o) for s, o in body["offsets"].items()}
        if cls is ev.VehicleCommands:
            body["actions"] = tuple(Action(ActionKind(a["kind"]), a.get("alt_m"), a.get("mode"))
                                    for a in body["actions"])
            body["sysids"] = tuple(body["sysids"])
        if cls is ev.Interrupt:
            body["cause"] = InterruptCause(body["cause"])
        return t_s, cls(**body)
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"bad {d['type']} in the journal: {exc}") from exc


class Journal:
    """Writes ``start.json``, ``config.toml`` and ``requests.jsonl`` into a run directory."""

    def __init__(self, run_dir: Path, start: RunStart, config_text: str | None) -> None:
        self.run_dir = run_dir
        _write_atomically(run_dir / START_NAME, json.dumps(asdict(start), indent=1) + "\n")
        if config_text is not None:
            _write_atomically(run_dir / CONFIG_NAME, config_text)
        self._file: TextIO | None = open(run_dir / REQUESTS_NAME, "w", encoding="utf-8")  # noqa: SIM115
        self._ticks: BinaryIO | None = open(run_dir / TICKS_NAME, "wb")  # noqa: SIM115
        self.lines = 0

    def __call__(self, t_s: float, event: ev.Event | None) -> None:
        """Record an outside event, or with ``None`` a control tick, at sim time ``t_s``."""
        if event is None:
            if self._ticks is not None:
                self._ticks.write(_F64.pack(t_s))
            return
        if self._file is None:
            return
        self._file.write(encode_event(t_s, event) + "\n")
        self._file.flush()
        self.lines += 1

    def flush(self) -> None:
        if self._ticks is not None:
            self._ticks.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._ticks is not None:
            self._ticks.close()
            self._ticks = None


def read_start(run_dir: Path) -> RunStart:
    d: Mapping[str, Any] = json.loads((run_dir / START_NAME).read_text(encoding="utf-8"))
    return RunStart(float(d["t0_unix_s"]), float(d["speedup"]), bool(d["operator"]),
                    None if d.get("duration_s") is None else float(d["duration_s"]), int(d["gcs_sysid"]))


def read_requests(run_dir: Path) -> list[tuple[float, ev.Event]]:
    """The journal's events in order; a torn last line (the gcs killed mid-write) is skipped."""
    path = run_dir / REQUESTS_NAME
    if not path.exists():
        return []
    out = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            out.append(decode_event(line))
        except ValueError:
            if i == len(lines) - 1:
                break
            raise
    return out


def read_ticks(run_dir: Path) -> list[float]:
    """The control ticks' sim times; a torn last value is dropped; [] when the file is missing."""
    path = run_dir / TICKS_NAME
    if not path.exists():
        return []
    data = path.read_bytes()
    return [v for (v,) in _F64.iter_unpack(data[:len(data) - len(data) % _F64.size])]


def _write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


__all__ = [
    "CONFIG_NAME",
    "REQUESTS_NAME",
    "START_NAME",
    "TICKS_NAME",
    "Journal",
    "RunStart",
    "decode_event",
    "encode_event",
    "read_requests",
    "read_start",
    "read_ticks",
]
