"""Pure formatting for the TUI: snapshot -> cell texts and styles, and the map raster. No Textual.

Kept apart from the widgets so it can be unit-tested and so the widgets stay thin.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rich.cells import cell_len
from rich.text import Text

from gcs.bus.node import BusSnapshot
from gcs.bus.schema import SEVERITY_NAMES, Event, FollowerStatus, FormationStatus, VehicleState

STALE_S = 1.5  # no fresh state for this long: STALE
LOST_S = 5.0  # ... this long (or its liveliness token gone): LOST
LOW_BATTERY_PCT = 20.0

FLEET_COLUMNS: tuple[tuple[str, str], ...] = (
    ("sysid", "ID"),
    ("ap", "Autopilot"),
    ("mode", "Mode"),
    ("armed", "Armed"),
    ("alt", "Alt m"),
    ("spd", "Spd m/s"),
    ("hdg", "Hdg°"),
    ("bat", "Battery"),
    ("gps", "GPS"),
    ("link", "Link"),
    ("heard", "Heard"),
    ("status", "Status"),
)

# Wide enough for every value the column can show (a value is never cut): modes up to
# "GUIDED_NOGPS"/"AUTO.MISSION", "FAILSAFE:emergency", "RTKfl 12", "1200Hz 100%", "1234s".
FLEET_COLUMN_WIDTHS: dict[str, int] = {
    "sysid": 3, "ap": 9, "mode": 12, "armed": 8, "alt": 6, "spd": 7, "hdg": 4, "bat": 10, "gps": 9,
    "link": 11, "heard": 6, "status": 18,
}
# Narrower than the whole table: columns are dropped in this order (last first), never cut.
# What goes first is also in the detail pane (heading, GPS, link, heard, autopilot).
FLEET_COLUMN_PRIORITY: tuple[str, ...] = ("sysid", "mode", "armed", "alt", "status", "bat", "spd", "hdg", "gps",
                                          "link", "heard", "ap")

GPS_FIX_NAMES = {0: "none", 1: "none", 2: "2D", 3: "3D", 4: "DGPS", 5: "RTKfl", 6: "RTK", 7: "static", 8: "PPP"}
ARROWS = "↑↗→↘↓↙←↖"
MAP_LABELS_MAX = 12  # more vehicles than this: the map labels only the leader


@dataclass(frozen=True)
class Health:
    status: str  # OK | STALE | LOST | FAILSAFE | NOGPS | LOWBAT | PREARM
    style: str  # rich style for the row
    age_s: float


def vehicle_health(snap: BusSnapshot, v: VehicleState) -> Health:
    age = snap.age_s(v.sysid)
    heard = v.link.last_heard_s
    if heard is not None and heard == heard:
        age = max(age, heard)
    token_gone = snap.gcs_alive and v.sysid not in snap.alive_vehicles
    if age > LOST_S or token_gone or not snap.gcs_alive:
        return Health("LOST", "bold red", age)
    if age > STALE_S:
        return Health("STALE", "yellow", age)
    if v.failsafe:
        return Health(f"FAILSAFE:{v.failsafe}", "bold white on red", age)
    if v.battery_pct is not None and v.battery_pct == v.battery_pct and v.battery_pct < LOW_BATTERY_PCT:
        return Health("LOWBAT", "bold magenta", age)
    if v.gps_fix < 3:
        return Health("NOGPS", "magenta", age)
    if v.prearm_ok is False and not v.armed:
        return Health("PREARM", "dark_orange", age)
    return Health("OK", "", age)


def _num(x: float | None, fmt: str, none: str = "—") -> str:
    if x is None or x != x:
        return none
    text = format(x, fmt)
    # No "-0.0": a value that rounds to zero shows as zero.
    return format(0.0, fmt) if text.lstrip(" -").strip("0.") == "" else text


def _heading_deg_0_359(hdg: float) -> float:
    """Whole degrees 0–359 (359.6° reads 0, not 360); NaN (no ATTITUDE yet) stays NaN."""
    return round(hdg) % 360 if hdg == hdg else hdg


def link_quality(v: VehicleState) -> str:
    rate = v.link.rate_hz
    rate_text = _num(rate, '4.0f') if rate != rate or rate < 10_000 else "9999"
    return f"{rate_text}Hz {_num(v.link.loss_pct, '3.0f')}%"


def age_text(age_s: float) -> str:
    """At most 6 columns: ``never``, ``12.3s``, ``1234s``, ``12h``."""
    if math.isinf(age_s) or age_s != age_s:
        return "never"
    if age_s < 100.0:
        return f"{age_s:4.1f}s"
    if age_s < 10_000.0:
        return f"{age_s:4.0f}s"
    return f"{min(age_s / 3600.0, 99999):.0f}h"[:6]


FleetCell = tuple[str, str]  # (text, rich style string)


def fleet_cells(snap: BusSnapshot, v: VehicleState) -> dict[str, FleetCell]:
    """One row of the fleet table: column key -> (text, style). Plain strings, so a row compares
    cheaply with the previous frame's and the widget redraws only rows that changed."""
    h = vehicle_health(snap, v)
    bat = f"{_num(v.battery_v, '4.1f')}V {_num(v.battery_pct, '3.0f')}%"
    heard = age_text(h.age_s)
    row = h.style
    ok = h.status == "OK"

    def extra(cond: bool, style: str) -> str:
        return style if ok and cond else row

    low_bat = v.battery_pct is not None and v.battery_pct == v.battery_pct and v.battery_pct < 40
    return {
        "sysid": (str(v.sysid), row),
        "ap": (v.autopilot, row),
        "mode": (v.mode or "?", row),
        "armed": ("ARMED" if v.armed else "disarmed", extra(v.armed, "bold green")),
        "alt": (_num(v.alt_m, "6.1f"), row),
        "spd": (_num(v.ground_speed_m_s, "5.1f"), row),
        "hdg": (_num(_heading_deg_0_359(v.heading_deg), "3.0f"), row),
        "bat": (bat, extra(low_bat, "yellow")),
        "gps": (f"{GPS_FIX_NAMES.get(v.gps_fix, str(v.gps_fix))} {v.gps_sats}", row),
        "link": (link_quality(v), extra(v.link.loss_pct > 10, "yellow")),
        "heard": (heard, row),
        "status": (h.status, "green" if ok else row),
    }


def fleet_row(snap: BusSnapshot, v: VehicleState) -> dict[str, Text]:
    """One row of the fleet table: column key -> styled text."""
    return {k: Text(text, style=style) for k, (text, style) in fleet_cells(snap, v).items()}


def fleet_column_width(key: str, label: str) -> int:
    return max(len(label), FLEET_COLUMN_WIDTHS.get(key, 6))


FleetLayout = tuple[tuple[str, str, int], ...]  # (column key, label, width) in display order
FLEET_LAYOUT: FleetLayout = tuple((k, label, fleet_column_width(k, label)) for k, label in FLEET_COLUMNS)
FLEET_CELL_PAD = 1  # blank columns each side of a cell


def layout_width(layout: FleetLayout) -> int:
    return sum(w + 2 * FLEET_CELL_PAD for _, _, w in layout)


def fleet_layout_for(width: int) -> FleetLayout:
    """The columns that fit in ``width`` terminal columns, whole: the most important ones
    (``FLEET_COLUMN_PRIORITY``), in the table's order. ID, mode and armed are always there."""
    chosen: set[str] = set()
    used = 0
    widths = {k: w + 2 * FLEET_CELL_PAD for k, _, w in FLEET_LAYOUT}
    for i, key in enumerate(FLEET_COLUMN_PRIORITY):
        if used + widths[key] > width and i >= 3:
            continue  # a later, narrower column may still fit
        chosen.add(key)
        used += widths[key]
    return tuple(c for c in FLEET_LAYOUT if c[0] in chosen)


def fit(text: str, width: int) -> str:
    """Exactly ``width`` columns: padded on the right, or cut with an ellipsis."""
    if len(text) <= width:
        return text.ljust(width)
    return text[: max(width - 1, 0)] + "…"


def fleet_line(cells: dict[str, FleetCell], layout: FleetLayout = FLEET_LAYOUT) -> tuple[FleetCell, ...]:
    """A fleet-table row as fixed-width runs of (text, style), one per column, padded."""
    pad = " " * FLEET_CELL_PAD
    return tuple((pad + fit(cells[k][0], w) + pad, cells[k][1]) for k, _, w in layout)


def fleet_header_line(layout: FleetLayout = FLEET_LAYOUT) -> str:
    pad = " " * FLEET_CELL_PAD
    return "".join(pad + fit(label, w) + pad for _, label, w in layout)


DETAIL_WIDTH = 38  # the detail pane's lines fit this many columns (the pane is sized for it)


def detail_text(snap: BusSnapshot, v: VehicleState | None) -> Text:
    """The selected vehicle, ten lines of at most ``DETAIL_WIDTH`` columns; heading 0–359°."""
    if v is None:
        return Text("no vehicle selected", style="dim")
    h = vehicle_health(snap, v)
    lines: list[tuple[tuple[str, str], ...]] = [
        ((f"Vehicle {v.sysid}  ({v.autopilot})", "bold"),),
        (("status   ", ""), (h.status, h.style or "green"), (f"  {v.landed_state}", "")),
        ((f"mode     {v.mode or '?'}  {'ARMED' if v.armed else 'disarmed'}", ""),),
        ((f"pos NED {_num(v.n_m, '+8.2f', '       —')}{_num(v.e_m, '+8.2f', '       —')}"
          f"{_num(v.d_m, '+8.2f', '       —')} m", ""),),
        ((f"vel NED {_num(v.vn_m_s, '+8.2f', '       —')}{_num(v.ve_m_s, '+8.2f', '       —')}"
          f"{_num(v.vd_m_s, '+8.2f', '       —')} m/s", ""),),
        _estimate_or_attitude(v),
        ((f"hdg      {_num(_heading_deg_0_359(v.heading_deg), '3.0f')}°   gps {GPS_FIX_NAMES.get(v.gps_fix, v.gps_fix)}"
          f" {v.gps_sats} sats", ""),),
        ((f"battery  {_num(v.battery_v, '.2f')} V  {_num(v.battery_pct, '.0f')} %   prearm "
          f"{'ok' if v.prearm_ok else '?' if v.prearm_ok is None else 'FAIL'}", ""),),
        ((f"link     {_num(v.link.rate_hz, '.0f')} Hz  loss {_num(v.link.loss_pct, '.1f')} %"
          f"  rtt {_num(v.link.rtt_ms, '.0f')} ms", ""),),
        ((f"heard    {_num(v.link.last_heard_s, '.2f')} s ago   failsafe ", ""),
         (v.failsafe or "none", "bold white on red" if v.failsafe else "")),
    ]
    text = Text()
    for i, runs in enumerate(lines):
        if i:
            text.append("\n")
        for run, style in runs:
            text.append(run, style=style)
    return text


def _estimate_or_attitude(v: VehicleState) -> tuple[tuple[str, str], ...]:
    """A leader the station does not command: what it estimates (the acceleration telemetry lacks,
    how far ahead of its last sample); any other vehicle: its attitude."""
    e = v.estimate
    if e is None:
        deg = math.degrees
        return ((f"att   roll {_num(deg(v.roll_rad), '+5.1f')}° pitch {_num(deg(v.pitch_rad), '+5.1f')}°", ""),)
    acc = f"{_num(e.an_m_s2, '+5.1f')}{_num(e.ae_m_s2, '+5.1f')}"
    return ((f"est acc {acc} m/s² age {_num(e.age_s, '.2f')} s", "cyan"),)


def _rms_text(x: float | None) -> str:
    return _num(x, "5.2f", "    —")


Runs = tuple[tuple[str, str], ...]


def _pack(groups: list[list[Runs]], width: int) -> Text:
    """Fields (each a few styled runs, never split) packed into lines of at most ``width``
    columns, two spaces apart; each group starts a new line."""
    text = Text()
    first_line = True
    for fields in groups:
        used = 0
        for runs in fields:
            n = sum(cell_len(t) for t, _ in runs)
            if used and used + 2 + n > width:
                text.append("\n")
                used = 0
            elif used:
                text.append("  ")
                used += 2
            elif not first_line:
                text.append("\n")
            first_line = False
            for t, style in runs:
                text.append(t, style=style)
            used += n
    return text


def formation_header(status: FormationStatus | None, width: int = 200) -> Text:
    """Phase, leader, shape, formation timer, convergence; then the two RMS figures, labelled
    (since formation start; after ``settle_s``, as metrics.json computes ``rms_m``); then the
    closest pair (now, in the run) and the safety filter's interventions (``separation_runs``).
    Packed into lines of ``width`` columns (the pane's), a field never split."""
    if status is None:
        return Text("formation: no status from the ground station", style="dim")
    conv: Runs = (("CONVERGED", "bold black on green"),) if status.converged else (("forming", "yellow"),)
    fields: list[Runs] = [
        (("phase ", "dim"), (status.phase.upper(), "bold cyan")),
        (("leader ", "dim"), (str(status.leader) if status.leader is not None else "—", "bold")),
        (("shape ", "dim"), (status.shape or "—", "")),
        (("t ", "dim"), (f"{status.elapsed_s:.1f}s", "")),
        conv,
    ]
    rms: list[Runs] = [
        (("RMS since start ", "dim"), (f"{_num(status.rms_m, '.2f')} m", "")),
        ((f"RMS settled (after {status.settle_s:g} s) ", "dim"), (f"{_num(status.rms_settled_m, '.2f')} m", "bold")),
    ]
    return _pack([fields, rms, separation_runs(status)], width)


def separation_runs(status: FormationStatus) -> list[Runs]:
    """``closest 2–3 4.1 m  run min 1–2 3.6 m`` (red inside the safety radius); the safety
    filter's interventions per vehicle when it made any (``filter 2:14 3:9``)."""
    out: list[Runs] = []
    r = status.safety_radius_m
    for label, c in (("closest ", status.closest), ("run min ", status.closest_run)):
        if c is not None:
            style = "bold white on red" if r and c.distance_m < r else ""
            out.append(((label, "dim"), (f"{c.a}–{c.b} {c.distance_m:.1f} m", style)))
    if status.interventions:
        shown = " ".join(f"{s}:{n}" for s, n in sorted(status.interventions.items(), key=lambda kv: -kv[1])[:6])
        out.append((("filter ", "dim"), (shown, "yellow")))
    return out




FOLLOWER_TEXT_WIDTH = 54  # columns of a follower line before its sparkline


def follower_runs(f: FollowerStatus) -> tuple[tuple[str, str], ...]:
    """A follower's errors as styled runs: ``#2  ex  +0.50 ey  -0.20 eψ  +1.1° rms  0.40|0.10 …``
    (rms: since formation start | settled, as in the header)."""
    mark = ("✓", "green") if f.converged else ("…", "yellow")
    return (
        (f"#{f.sysid:<3}", "bold"),
        (f"ex {_num(f.ex_m, '+6.2f', '     —')} ey {_num(f.ey_m, '+6.2f', '     —')} "
         f"eψ {_num(math.degrees(f.epsi_rad), '+5.1f', '    —')}° rms {_rms_text(f.rms_m)}|"
         f"{_rms_text(f.rms_settled_m)} ", ""),
        mark,
    )


def follower_line(f: FollowerStatus) -> Text:
    return Text.assemble(*follower_runs(f))


SPARK_BARS = "▁▂▃▄▅▆▇█"
SPARK_STYLES = ("green", "green", "yellow", "yellow", "dark_orange", "dark_orange", "red", "red")


def sparkline_runs(values: Sequence[float], width: int) -> tuple[tuple[str, str], ...]:
    """A one-line sparkline of ``values`` in ``width`` columns: the values in ``width`` buckets
    (max of each), scaled from the smallest to the largest; higher bars are redder."""
    if width <= 0:
        return ()
    if not values:
        return (("▁" * width, SPARK_STYLES[0]),)
    if len(values) == 1:
        return (("█" * width, SPARK_STYLES[-1]),)
    data = list(values)
    n = len(data)
    buckets = []
    for b in range(width):  # as textual's Sparkline: up to `width` buckets, then stretched
        part = data[b * n // width:(b + 1) * n // width]
        if part:
            buckets.append(max(part))
    lo, hi = min(data), max(data)
    extent = (hi - lo) or 1.0
    runs: list[tuple[str, str]] = []
    for col in range(width):
        v = buckets[col * len(buckets) // width]
        level = min(len(SPARK_BARS) - 1, int((v - lo) / extent * (len(SPARK_BARS) - 1) + 0.5))
        style = SPARK_STYLES[level]
        if runs and runs[-1][1] == style:
            runs[-1] = (runs[-1][0] + SPARK_BARS[level], style)
        else:
            runs.append((SPARK_BARS[level], style))
    return tuple(runs)


def follower_panel_line(f: FollowerStatus, history: Sequence[float], width: int) -> tuple[tuple[str, str], ...]:
    """One line of the formation panel: the follower's errors, then the sparkline of its
    position error history in the rest of the ``width``."""
    runs = follower_runs(f)
    used = sum(len(t) for t, _ in runs)
    pad = (" " * max(FOLLOWER_TEXT_WIDTH - used, 1), "")
    return (*runs, pad, *sparkline_runs(history, width - max(used + 1, FOLLOWER_TEXT_WIDTH)))


def event_text(e: Event) -> Text:
    sev = SEVERITY_NAMES[e.severity] if 0 <= e.severity < len(SEVERITY_NAMES) else str(e.severity)
    style = "bold red" if e.severity <= 3 else "yellow" if e.severity == 4 else ""
    who = "gcs" if e.sysid is None else f"#{e.sysid}"
    return Text.assemble((f"{e.t_s:9.2f} ", "dim"), (f"{who:>4} ", "cyan"), (f"{sev:<6} ", style),
                         (f"{e.kind:<10} ", "dim"), (e.text, style))


# ---------------------------------------------------------------------------------------------
# the top-down map


def render_map(snap: BusSnapshot, width: int, height: int) -> Text:
    """North-up raster: vehicles as their sysid, the leader as its heading arrow, desired slots
    as ``◦``. One row is two columns of distance (terminal cells are about 1:2)."""
    text = Text()
    for i, line in enumerate(map_lines(snap, width, height)):
        if i:
            text.append("\n")
        for run, style in line:
            text.append(run, style=style)
    return text


MapLine = tuple[tuple[str, str], ...]  # runs of (text, rich style)


def map_lines(snap: BusSnapshot, width: int, height: int) -> list[MapLine]:
    """The map of ``render_map`` as lines of styled runs (what the map widget draws)."""
    width, height = max(width, 8), max(height, 3)
    rows = height - 1  # last line: scale
    vs = list(snap.vehicles.values())
    status = snap.formation
    slots = [(f.slot_n_m, f.slot_e_m, f.sysid) for f in (status.followers if status else [])
             if f.slot_n_m is not None and f.slot_e_m is not None
             and f.slot_n_m == f.slot_n_m and f.slot_e_m == f.slot_e_m]
    pts = [(v.n_m, v.e_m) for v in vs if v.n_m == v.n_m and v.e_m == v.e_m] + [(n, e) for n, e, _ in slots]
    grid = [[" "] * width for _ in range(rows)]
    styles: list[list[str]] = [[""] * width for _ in range(rows)]
    if not pts:
        blank: MapLine = (("", "dim"),)
        return [blank] * (rows // 2) + [(("no vehicles".center(width), "dim"),)]
    n_lo, n_hi = min(p[0] for p in pts), max(p[0] for p in pts)
    e_lo, e_hi = min(p[1] for p in pts), max(p[1] for p in pts)
    span_e = max(e_hi - e_lo, 4.0) * 1.3
    span_n = max(n_hi - n_lo, 4.0) * 1.3
    # metres per column; a row is 2 columns of distance
    m_per_col = max(span_e / max(width - 1, 1), span_n / max(2 * (rows - 1), 1))
    c_e, c_n = (e_lo + e_hi) / 2, (n_lo + n_hi) / 2

    def cell(n: float, e: float) -> tuple[int, int] | None:
        col = round((e - c_e) / m_per_col + (width - 1) / 2)
        row = round(-(n - c_n) / (2 * m_per_col) + (rows - 1) / 2)
        if 0 <= row < rows and 0 <= col < width:
            return row, col
        return None

    for n, e, _ in slots:
        rc = cell(n, e)
        if rc:
            grid[rc[0]][rc[1]] = "◦"
            styles[rc[0]][rc[1]] = "dim cyan"
    leader = status.leader if status else None
    # A big fleet shares cells: a cell shows how many are in it (2-9, + for more), in the style of
    # the least healthy one, and only the leader keeps its label (numbers would cover the map).
    label_all = len(vs) <= MAP_LABELS_MAX
    count: dict[tuple[int, int], int] = {}
    for v in sorted(vs, key=lambda v: v.sysid == leader):
        if v.n_m != v.n_m or v.e_m != v.e_m:  # position unknown (NaN): not on the map
            continue
        rc = cell(v.n_m, v.e_m)
        if not rc:
            continue
        h = vehicle_health(snap, v)
        r, c = rc
        k = count[rc] = count.get(rc, 0) + 1
        if v.sysid == leader:
            hdg = v.heading_deg
            grid[r][c] = ARROWS[round(hdg / 45.0) % 8] if hdg == hdg else "◆"  # NaN: yaw not known yet
            styles[r][c] = "bold green" if h.status == "OK" else h.style
            label = "L"
        else:
            label = str(v.sysid) if label_all else ""
            grid[r][c] = "●" if k == 1 else str(k) if k < 10 else "+"
            if k == 1 or h.status != "OK":
                styles[r][c] = "bold" if h.status == "OK" else h.style
        for i, ch in enumerate(label):
            if c + 1 + i < width and grid[r][c + 1 + i] == " ":
                grid[r][c + 1 + i] = ch
                styles[r][c + 1 + i] = "bold yellow" if v.sysid == leader else "white"
    lines: list[MapLine] = []
    for r in range(rows):
        runs: list[tuple[str, str]] = []
        run_style, run = styles[r][0], list[str]()
        for c in range(width):
            if styles[r][c] != run_style:
                runs.append(("".join(run), run_style))
                run_style, run = styles[r][c], []
            run.append(grid[r][c])
        runs.append(("".join(run), run_style))
        lines.append(tuple(run for run in runs if run[0]))
    lines.append(((map_legend(m_per_col, width), "dim"),))
    return lines


def map_legend(m_per_col: float, width: int) -> str:
    """The longest legend that fits ``width`` whole (nothing cut mid-word)."""
    scale = f"{m_per_col:.2f} m"
    for text in (f"N↑  1 col = {scale}  ◦ slot  ● vehicle  arrow leader",
                 f"N↑ 1 col={scale} ◦ slot ● vehicle ↑ leader",
                 f"N↑ {m_per_col:.2f}m/col ◦slot ●veh ↑lead",
                 f"N↑ {scale}/col",
                 "N↑"):
        if len(text) <= width:
            return text
    return ""
