"""Pure formatting of the TUI (gcs.tui.render): what an operator reads at a glance."""

import math

from rich.cells import cell_len

from gcs.bus.node import BusSnapshot
from gcs.bus.schema import FollowerStatus, LinkInfo, VehicleState
from gcs.tui.render import (
    FLEET_CELL_PAD,
    FLEET_COLUMNS,
    FLEET_LAYOUT,
    FOLLOWER_TEXT_WIDTH,
    SPARK_BARS,
    _heading_deg_0_359,
    _num,
    fit,
    fleet_cells,
    fleet_header_line,
    fleet_line,
    fleet_row,
    follower_panel_line,
    map_lines,
    render_map,
    sparkline_runs,
)


def test_no_negative_zero_and_unknowns_dash():
    assert _num(-0.01, "6.1f") == "   0.0"
    assert _num(-0.2, "6.1f") == "  -0.2"
    assert _num(-0.4, "3.0f") == "  0"
    assert _num(12.0, "3.0f") == " 12"
    assert _num(math.nan, "6.1f") == "—" and _num(None, "6.1f") == "—"


def vehicle(sysid: int = 2, **kw) -> VehicleState:
    base = dict(sysid=sysid, t_s=1.0, autopilot="ardupilot", mode="GUIDED", armed=True, landed_state="IN_AIR",
                n_m=1.0, e_m=2.0, d_m=-10.0, vn_m_s=2.0, yaw_rad=math.pi / 2, gps_fix=3, gps_sats=14,
                battery_v=15.8, battery_pct=90.0, prearm_ok=True,
                link=LinkInfo(rate_hz=45.0, loss_pct=0.0, last_heard_s=0.05, rtt_ms=8.0))
    base.update(kw)
    return VehicleState(**base)


def snap_of(*vs: VehicleState, now: float = 100.0, age: float = 0.0, alive=None) -> BusSnapshot:
    vehicles = {v.sysid: v for v in vs}
    return BusSnapshot(now_s=now, vehicles=vehicles, received_s={i: now - age for i in vehicles}, gcs_alive=True,
                       alive_vehicles=frozenset(vehicles if alive is None else alive))


def test_fleet_cells_text_and_health_styles():
    v = vehicle(battery_pct=30.0, link=LinkInfo(rate_hz=45.0, loss_pct=15.0, last_heard_s=0.05, rtt_ms=8.0))
    cells = fleet_cells(snap_of(v), v)
    assert [k for k, _ in FLEET_COLUMNS] == list(cells)
    assert cells["sysid"] == ("2", "") and cells["mode"] == ("GUIDED", "")
    assert cells["armed"] == ("ARMED", "bold green") and cells["status"] == ("OK", "green")
    assert cells["alt"] == ("  10.0", "") and cells["hdg"] == (" 90", "") and cells["gps"] == ("3D 14", "")
    assert cells["bat"] == ("15.8V  30%", "yellow") and cells["link"] == ("  45Hz  15%", "yellow")
    # the Text form (what get_cell shows) is the same text and style
    row = fleet_row(snap_of(v), v)
    assert row["bat"].plain == "15.8V  30%" and str(row["bat"].style) == "yellow"
    # stale: every cell of the row in the row's colour, no per-cell OK colours
    stale = fleet_cells(snap_of(v, age=2.5), v)
    assert stale["status"] == ("STALE", "yellow") and {s for _, s in stale.values()} == {"yellow"}
    lost = fleet_cells(snap_of(v, alive=()), v)
    assert lost["status"] == ("LOST", "bold red") and lost["sysid"][1] == "bold red"
    fs = vehicle(failsafe="battery", battery_pct=12.0)
    assert fleet_cells(snap_of(fs), fs)["status"] == ("FAILSAFE:battery", "bold white on red")


def test_fleet_line_is_fixed_width_columns():
    v = vehicle()
    line = fleet_line(fleet_cells(snap_of(v), v))
    assert [cell_len(t) for t, _ in line] == [w + 2 * FLEET_CELL_PAD for _, _, w in FLEET_LAYOUT]
    header = fleet_header_line()
    assert cell_len(header) == sum(cell_len(t) for t, _ in line)
    assert header.startswith(" ID   Autopilot  Mode ") and "Status" in header
    text = "".join(t for t, _ in line)
    assert text.startswith(" 2    ardupilot  GUIDED        ARMED  ")
    # the column starts line up with the header labels
    for (_, label, _), start in zip(FLEET_LAYOUT, _starts(line), strict=True):
        assert header[start + FLEET_CELL_PAD:].startswith(label)
    # a failsafe status fits its column; an over-long value is cut, never widens the row
    fs = vehicle(failsafe="battery")
    assert "FAILSAFE:battery" in "".join(t for t, _ in fleet_line(fleet_cells(snap_of(fs), fs)))
    assert fit("abcdef", 4) == "abc…" and fit("ab", 4) == "ab  "
    long = vehicle(mode="A_VERY_LONG_MODE_NAME")
    assert cell_len("".join(t for t, _ in fleet_line(fleet_cells(snap_of(long), long)))) == cell_len(header)


def _starts(line):
    pos = 0
    for t, _ in line:
        yield pos
        pos += cell_len(t)


def test_sparkline_runs():
    assert sparkline_runs([], 5) == (("▁▁▁▁▁", "green"),)
    assert sparkline_runs([1.0], 3) == (("███", "red"),)
    runs = sparkline_runs([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], 8)
    assert "".join(t for t, _ in runs) == SPARK_BARS
    assert runs[0][1] == "green" and runs[-1][1] == "red"
    # more values than columns: the max of each bucket; fewer: stretched to the width
    many = "".join(t for t, _ in sparkline_runs([0.0, 9.0] * 30, 10))
    assert many == "█" * 10
    few = "".join(t for t, _ in sparkline_runs([0.0, 1.0], 6))
    assert few == "▁▁▁███"
    assert sparkline_runs([1.0, 2.0], 0) == ()


def test_follower_panel_line_text_then_sparkline():
    f = FollowerStatus(3, 0.5, -0.2, 0.02, False, 0.4)
    line = follower_panel_line(f, [0.1, 0.5, 0.9], 80)
    text = "".join(t for t, _ in line)
    assert text.startswith("#3  ex  +0.50 ey  -0.20 eψ  +1.1° rms  0.40|    — …")
    settled = FollowerStatus(3, 0.5, -0.2, 0.02, True, 0.4, rms_settled_m=0.04)
    assert "rms  0.40| 0.04 ✓" in "".join(t for t, _ in follower_panel_line(settled, [], 80))
    assert cell_len(text) == 80 and text[FOLLOWER_TEXT_WIDTH:].strip("▁▂▃▄▅▆▇█") == ""
    assert text.endswith("█")
    done = FollowerStatus(3, math.nan, math.nan, math.nan, True, 0.1)
    text = "".join(t for t, _ in follower_panel_line(done, [], 70))
    assert "ex      —" in text and "✓" in text and text.endswith("▁" * 8)


def test_map_lines_are_render_map():
    a, b = vehicle(1, n_m=0.0, e_m=0.0), vehicle(2, n_m=-4.0, e_m=4.0)
    snap = snap_of(a, b)
    lines = map_lines(snap, 40, 12)
    assert len(lines) == 12
    assert "\n".join("".join(t for t, _ in line) for line in lines) == render_map(snap, 40, 12).plain
    assert all(cell_len("".join(t for t, _ in line)) == 40 for line in lines[:-1])
    assert "●2" in render_map(snap, 40, 12).plain


def test_heading_whole_degrees_and_unknown():
    assert _heading_deg_0_359(359.6) == 0 and _heading_deg_0_359(12.4) == 12
    assert math.isnan(_heading_deg_0_359(math.nan))
    assert _num(_heading_deg_0_359(math.nan), "3.0f") == "—"


def test_a_hundred_in_a_line_share_cells_the_map_counts_them_and_labels_only_the_leader():
    from gcs.bus.schema import FormationStatus

    vs = [vehicle(i, n_m=0.0, e_m=5.0 * ((i // 2) if i % 2 == 0 else -(i // 2))) for i in range(1, 101)]
    vs[57] = vehicle(58, n_m=0.0, e_m=vs[57].e_m, prearm_ok=False, armed=False)  # one unhealthy vehicle
    status = FormationStatus(t_s=1.0, phase="fly", leader=1, shape="line", elapsed_s=1.0, rms_m=0.1, followers=[])
    snap = snap_of(*vs)
    snap = BusSnapshot(now_s=snap.now_s, vehicles=snap.vehicles, received_s=snap.received_s, formation=status,
                       gcs_alive=True, alive_vehicles=snap.alive_vehicles)
    lines = map_lines(snap, 34, 12)
    text = "".join(t for line in lines[:-1] for t, _ in line)
    assert sum(text.count(a) for a in "↑↗→↘↓↙←↖◆") == 1  # the leader's arrow, once
    assert not any(str(n) in text for n in (10, 23, 99))  # no sysid labels over the counts
    digits = [int(ch) for ch in text if ch.isdigit()]
    assert digits and max(digits) >= 3  # cells ~20 m wide: 3-4 vehicles 5 m apart in one
    # every vehicle is drawn: counted cells + single dots + the leader's arrow = 100
    total = sum(digits) + text.count("●") + text.count("+") * 10 + sum(text.count(a) for a in "↑↗→↘↓↙←↖◆")
    assert 90 <= total <= 100  # a cell with the leader shows its arrow, not its count
    styled = [s for line in lines[:-1] for t, s in line if any(ch.isdigit() or ch == "●" for ch in t)]
    assert any(s and s != "bold" for s in styled)  # the unhealthy one's style shows in its cell
    small = map_lines(snap_of(vehicle(1, n_m=0.0, e_m=0.0), vehicle(2, n_m=0.0, e_m=8.0)), 34, 12)
    assert "●2" in "".join(t for line in small for t, _ in line)  # a small fleet keeps its labels
