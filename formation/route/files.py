"""The planners' mission files, read into MAVLink mission items (no flying decided here).

- QGroundControl's ``.plan``: JSON, ``fileType`` "Plan", ``version`` 1; ``mission`` (version 2)
  with ``items`` (``SimpleItem``: ``command``, ``frame``, ``params`` [p1..p4, lat/x, lon/y, alt/z],
  ``autoContinue``, ``doJumpId``; QGC writes NaN params as null) and ``plannedHomePosition``
  [lat, lon, alt AMSL]. A ``ComplexItem`` (survey, corridor, structure scan) is refused: it is
  not a list of mission items until QGC expands it on upload.
- The QGC WPL 110 text format (Mission Planner, MAVProxy ``wp save``, QGC's export): the line
  ``QGC WPL 110``, then one item per line, tab- (or blank-) separated: index, current, frame,
  command, p1, p2, p3, p4, x/lat, y/lon, z/alt, autocontinue. Item 0 is the home position
  (ArduPilot's mission item 0) and is not part of the route.

Which file it is comes from its contents (JSON object or the WPL header), not its name. Every
problem is a ValueError naming the file (and the item or line).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["MissionFile", "MissionItem", "read_mission_file"]


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink mission item as a planner stores it; `where` names it in messages."""

    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]  # NaN where the file has null/nan
    where: str


@dataclass(frozen=True)
class MissionFile:
    path: str
    items: tuple[MissionItem, ...]
    home: tuple[float, float, float] | None  # lat deg, lon deg, alt m AMSL, as the planner placed it


def read_mission_file(path: str | Path) -> MissionFile:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")  # a byte-order mark (Windows editors) is not content
    except FileNotFoundError:
        raise ValueError(f"file {p}: not found") from None
    except UnicodeDecodeError:
        raise ValueError(f"file {p}: not a text file (not UTF-8)") from None
    except OSError as exc:
        raise ValueError(f"file {p}: cannot read: {exc.strerror or exc}") from None
    head = text.lstrip()
    if head.startswith("{"):
        return _plan(p, text)
    if head.startswith("QGC WPL"):
        return _wpl(p, text)
    raise ValueError(f"file {p}: neither a QGroundControl .plan (JSON) nor a QGC WPL 110 .waypoints file")


def _number(v: Any, where: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"{where}: expected a number, got {v!r}")
    return float(v)


def _plan(p: Path, text: str) -> MissionFile:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"file {p}: invalid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise ValueError(f"file {p}: not a QGroundControl plan (fileType is not \"Plan\")")
    if doc.get("version") != 1:
        raise ValueError(f"file {p}: plan version {doc.get('version')!r}; version 1 is supported")
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise ValueError(f"file {p}: the plan has no mission.items")
    if mission.get("version", 2) != 2:
        raise ValueError(f"file {p}: mission version {mission.get('version')!r}; version 2 is supported")
    home = None
    h = mission.get("plannedHomePosition")
    if h is not None:
        if not isinstance(h, list) or len(h) != 3:
            raise ValueError(f"file {p}: mission.plannedHomePosition: expected [lat, lon, alt]")
        home = tuple(_number(v, f"file {p}: mission.plannedHomePosition") for v in h)
    items = []
    for i, it in enumerate(mission["items"], start=1):
        where = f"{p} mission item {i}"
        if not isinstance(it, dict):
            raise ValueError(f"{where}: expected an object")
        kind = it.get("type")
        if kind == "ComplexItem":
            raise ValueError(f"{where}: a ComplexItem ({it.get('complexItemType', '?')}) cannot be flown as a route: "
                             f"convert it to waypoints in QGroundControl")
        if kind != "SimpleItem":
            raise ValueError(f"{where}: unknown item type {kind!r}")
        params = it.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise ValueError(f"{where}: params: expected 7 numbers")
        cmd, frame = it.get("command"), it.get("frame")
        if not isinstance(cmd, int) or not isinstance(frame, int) or isinstance(cmd, bool) or isinstance(frame, bool):
            raise ValueError(f"{where}: command and frame must be integers")
        vals = tuple(_number(v, f"{where}: params") for v in params)
        items.append(MissionItem(cmd, frame, vals, where))  # type: ignore[arg-type]
    return MissionFile(str(p), tuple(items), home)  # type: ignore[arg-type]


def _wpl(p: Path, text: str) -> MissionFile:
    lines = text.splitlines()
    header = lines[0].split()
    if header[:2] != ["QGC", "WPL"] or len(header) != 3 or header[2] != "110":
        raise ValueError(f"file {p}: line 1: expected 'QGC WPL 110', got {lines[0].strip()!r}")
    items: list[MissionItem] = []
    home = None
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split()
        where = f"{p} line {n}"
        if len(f) != 12:
            raise ValueError(f"{where}: expected 12 fields (index, current, frame, command, p1..p7, autocontinue), "
                             f"got {len(f)}")
        try:
            index, frame, cmd = int(f[0]), int(f[2]), int(f[3])
            vals = tuple(float(v) for v in f[4:11])
        except ValueError:
            raise ValueError(f"{where}: not a mission item: {line.strip()!r}") from None
        if index == 0:  # the home position (ArduPilot's item 0)
            home = (vals[4], vals[5], vals[6])
            continue
        items.append(MissionItem(cmd, frame, vals, f"{p} item {index} (line {n})"))  # type: ignore[arg-type]
    return MissionFile(str(p), tuple(items), home)
