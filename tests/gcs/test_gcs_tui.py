"""Textual Pilot tests of the ground station TUI with a scripted in-memory bus client."""

from __future__ import annotations

import asyncio
import contextlib
import math

import pytest
from textual.command import CommandList, CommandPalette
from textual.widgets import Input, RichLog, Static

from gcs.bus.node import BusClient, BusConfig, BusSnapshot, GcsBus, SnapshotBoard
from gcs.bus.schema import (
    CommandReply,
    CommandRequest,
    Event,
    FollowerStatus,
    FormationStatus,
    LinkInfo,
    VehicleState,
)
from gcs.tui import GroundStationApp
from gcs.tui.operator import parse_shape_answer
from gcs.tui.panes import FollowerPanel, FormationMap
from gcs.tui.render import render_map, vehicle_health
from gcs.tui.screens import ConfirmScreen, HelpScreen
from gcs.tui.widgets import FleetTable
from tests.support.bus import open_on_a_free_port
from tests.support.tui import next_frame, until

SIZE = (140, 45)
WIDE = (180, 45)  # wide enough for every fleet column and the map


def vs(sysid: int, **kw) -> VehicleState:
    base = dict(sysid=sysid, t_s=1.0, autopilot="ardupilot", mode="GUIDED", armed=True, landed_state="IN_AIR",
                airborne=True,
                n_m=5.0 * (sysid - 1), e_m=-5.0 * (sysid - 1), d_m=-10.0, vn_m_s=2.0, yaw_rad=math.pi / 2,
                gps_fix=3, gps_sats=14, battery_v=15.8, battery_pct=90.0, prearm_ok=True,
                link=LinkInfo(rate_hz=45.0, loss_pct=0.0, last_heard_s=0.05, rtt_ms=8.0))
    base.update(kw)
    return VehicleState(**base)


def formation(t_s: float = 1.0, ex: float = 0.5) -> FormationStatus:
    return FormationStatus(t_s=t_s, phase="fly", leader=1, shape="vee", elapsed_s=t_s, rms_m=0.3, followers=[
        FollowerStatus(2, ex, -0.2, 0.02, False, 0.4, slot_n_m=5.0, slot_e_m=-5.0),
        FollowerStatus(3, 0.1, 0.1, 0.0, True, 0.1, slot_n_m=-5.0, slot_e_m=-5.0),
    ])


class ScriptedClient:
    """The BusClient surface the TUI uses: ``snapshot()`` and ``async send()``."""

    fleet = "test"

    def __init__(self, n: int = 3) -> None:
        self.now = 100.0
        self.vehicles = {i: vs(i) for i in range(1, n + 1)}
        self.received = {i: self.now for i in self.vehicles}
        self.formation: FormationStatus | None = formation()
        self.events: list[Event] = []
        self.gcs_alive = True
        self.alive = set(self.vehicles)
        self.sent: list[CommandRequest] = []
        self.reply_for = lambda req: CommandReply(ok=True, verb=req.verb, sysid=req.sysid, message="done")

    def snapshot(self) -> BusSnapshot:
        return BusSnapshot(now_s=self.now, vehicles=dict(self.vehicles), received_s=dict(self.received),
                           formation=self.formation, events=tuple(self.events), events_total=len(self.events),
                           gcs_alive=self.gcs_alive, alive_vehicles=frozenset(self.alive))

    async def send(self, request: CommandRequest, timeout_s: float = 5.0) -> CommandReply:
        self.sent.append(request)
        await asyncio.sleep(0)
        return self.reply_for(request)


async def settle(app, pilot) -> None:
    await pilot.pause()
    await app.workers.wait_for_complete()
    await pilot.pause()


def cell(app, sysid: int, col: str) -> str:
    return app.query_one("#fleet", FleetTable).get_cell(sysid, col).plain


def sent(client) -> list[tuple]:
    return [(r.verb, r.sysid) for r in client.sent]


@pytest.mark.asyncio
async def test_table_shows_fleet_state():
    client = ScriptedClient()
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        table = app.query_one("#fleet", FleetTable)
        assert table.row_count == 3
        assert cell(app, 2, "mode") == "GUIDED" and cell(app, 2, "armed") == "ARMED"
        assert cell(app, 2, "alt").strip() == "10.0" and cell(app, 2, "hdg").strip() == "90"
        assert cell(app, 1, "status") == "OK" and cell(app, 1, "gps") == "3D 14"
        assert cell(app, 1, "ap") == "ardupilot"
        # new state arrives: the next UI frame shows it
        client.vehicles[2] = vs(2, mode="LAND", d_m=-3.5, armed=False)
        await next_frame(pilot, app)
        assert cell(app, 2, "mode") == "LAND" and cell(app, 2, "alt").strip() == "3.5"
        assert cell(app, 2, "armed") == "disarmed"
        # a vehicle appears
        client.vehicles[4] = vs(4)
        client.received[4] = client.now
        client.alive.add(4)
        await next_frame(pilot, app)
        assert table.row_count == 4 and cell(app, 4, "status") == "OK"
        assert app.frames >= 2


@pytest.mark.asyncio
async def test_fleet_keys_send_the_right_commands():
    client = ScriptedClient()
    app = GroundStationApp(client, takeoff_alt_m=15.0)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.press("a", "t", "f", "h", "l")
        await settle(app, pilot)
        assert sent(client) == [("arm", None), ("takeoff", None), ("start_formation", None), ("hold", None),
                                ("land", None)]
        assert client.sent[1].alt_m == 15.0
        # shifted keys act on the selected vehicle (cursor on row 0 -> sysid 1; down -> 2)
        client.sent.clear()
        await pilot.press("down", "L", "A", "T", "H")
        await settle(app, pilot)
        assert sent(client) == [("land", 2), ("arm", 2), ("takeoff", 2), ("hold", 2)]
        log = app.query_one("#log", RichLog)
        assert any("land → vehicle 2: done" in line.text for line in log.lines)


@pytest.mark.asyncio
async def test_emergency_actions_ask_to_confirm():
    client = ScriptedClient()
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.press("d")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        assert "DISARM ALL vehicles" in app.screen.question
        await pilot.press("n")
        await settle(app, pilot)
        assert client.sent == [] and not isinstance(app.screen, ConfirmScreen)
        await pilot.press("d", "y")
        await settle(app, pilot)
        assert sent(client) == [("disarm", None)]
        # RTL of the selected vehicle, confirmed with a mouse click on Yes
        await pilot.press("down", "down", "R")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen) and "vehicle 3" in app.screen.question
        await pilot.click("#yes")
        await settle(app, pilot)
        assert sent(client) == [("disarm", None), ("rtl", 3)]
        # escape cancels
        await pilot.press("r", "escape")
        await settle(app, pilot)
        assert len(client.sent) == 2


@pytest.mark.asyncio
async def test_click_selects_vehicle_and_detail_view_follows():
    client = ScriptedClient()
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        # border (1) + header row (1): y=2 is the first row, y=4 the third
        await pilot.click("#fleet", offset=(4, 4))
        await pilot.pause()
        assert app.selected == 3
        detail = str(app.query_one("#detail", Static).render())
        assert "Vehicle 3" in detail and "GUIDED" in detail
        await pilot.press("A")
        await settle(app, pilot)
        assert sent(client) == [("arm", 3)]


@pytest.mark.asyncio
async def test_stale_lost_and_failsafe_vehicles_stand_out():
    client = ScriptedClient(4)
    client.received[2] = client.now - 2.5  # no state for 2.5 s
    client.alive.discard(3)  # link token gone
    client.vehicles[4] = vs(4, failsafe="battery", battery_pct=12.0)
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        table = app.query_one("#fleet", FleetTable)
        assert cell(app, 1, "status") == "OK"
        assert cell(app, 2, "status") == "STALE"
        assert "yellow" in str(table.get_cell(2, "mode").style)
        assert cell(app, 3, "status") == "LOST"
        assert "red" in str(table.get_cell(3, "sysid").style)
        assert cell(app, 4, "status") == "FAILSAFE:battery"
        assert "on red" in str(table.get_cell(4, "status").style)
        assert "need attention" in str(app.query_one("#status", Static).render())
        # it recovers
        client.received[2] = client.now
        await next_frame(pilot, app)
        assert cell(app, 2, "status") == "OK"
        # the ground station disappears: everything is LOST and the status bar says so
        client.gcs_alive = False
        await next_frame(pilot, app)
        assert {cell(app, i, "status") for i in (1, 2, 3, 4)} == {"LOST"}
        status = app.query_one("#status", Static)
        assert "NO GROUND STATION" in str(status.render()) and status.has_class("nogcs")


@pytest.mark.asyncio
async def test_formation_panel_map_and_log():
    client = ScriptedClient()
    client.events.append(Event(t_s=1.0, kind="statustext", text="PreArm: Compass not calibrated", severity=4, sysid=2))
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await next_frame(pilot, app)
        header = str(app.query_one("#formation-header", Static).render())
        assert "FLY" in header and "vee" in header
        followers = app.query_one("#followers", FollowerPanel)
        assert followers.sysids == [2, 3]
        assert followers.follower_text(2).startswith("#2  ex  +0.50 ey  -0.20")
        assert followers.follower_text(3).rstrip("▁▂▃▄▅▆▇█").rstrip().endswith("✓")
        for k in range(5):
            client.formation = formation(t_s=2.0 + k, ex=0.5 + k)
            await next_frame(pilot, app)
        data = list(followers.history[2])
        assert len(data) >= 4 and max(data) > 3.0
        # the sparkline on screen: the growing error ends in a full bar
        assert followers.follower_text(2).rstrip().endswith("█") and "▁" in followers.follower_text(2)
        assert "ex  +4.50" in followers.follower_text(2)
        map_text = app.query_one("#map", FormationMap).plain
        assert "◦" in map_text and "→" in map_text  # slots and the leader heading east
        log = app.query_one("#log", RichLog)
        assert any("PreArm: Compass not calibrated" in line.text for line in log.lines)
        client.events.append(Event(t_s=2.0, kind="command", text="arm FAILED", severity=4))
        await next_frame(pilot, app)
        texts = [line.text for line in log.lines]
        assert sum("PreArm: Compass" in t for t in texts) == 1 and any("arm FAILED" in t for t in texts)


@pytest.mark.asyncio
async def test_failed_reply_is_logged_as_error():
    client = ScriptedClient()
    client.reply_for = lambda req: CommandReply.failure(req, "no ground station: nobody serves skein/test/cmd/land")
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.press("l")
        await settle(app, pilot)
        assert app.replies and not app.replies[-1].ok
        assert any("✗ land → all: no ground station" in line.text for line in app.query_one("#log", RichLog).lines)


@pytest.mark.asyncio
async def test_command_palette_runs_actions():
    client = ScriptedClient()
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.press("ctrl+p")
        await until(pilot, lambda: isinstance(app.screen, CommandPalette), what="the command palette")
        await pilot.press(*"Land al")

        def land_all_highlighted() -> bool:  # the search has run (in a worker) and put "Land all" first
            found = app.screen.query_one(CommandList)
            return found.highlighted is not None and "Land all" in str(
                found.get_option_at_index(found.highlighted).prompt)
        await until(pilot, land_all_highlighted, what="'Land all' highlighted")
        await pilot.press("enter")
        await settle(app, pilot)
        assert sent(client) == [("land", None)]


@pytest.mark.asyncio
async def test_help_mode_and_shape_dialogs():
    client = ScriptedClient()
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.press("question_mark")
        await pilot.pause()
        assert isinstance(app.screen, HelpScreen)
        assert "start the formation" in str(app.screen.query_one("#help-text", Static).render())
        await pilot.press("escape")
        await pilot.pause()
        assert not isinstance(app.screen, HelpScreen)
        # set mode of the selected vehicle (1): the dialog is prefilled with its mode
        await pilot.press("m")
        await pilot.pause()
        field = app.screen.query_one(Input)
        assert field.value == "GUIDED"
        field.value = "loiter"
        await pilot.press("enter")
        await settle(app, pilot)
        assert client.sent[-1].verb == "set_mode" and client.sent[-1].mode == "LOITER" and client.sent[-1].sysid == 1
        await pilot.press("s")
        await pilot.pause()
        app.screen.query_one(Input).value = "5,5 -5,-5"
        await pilot.press("enter")
        await settle(app, pilot)
        assert client.sent[-1].verb == "set_shape" and client.sent[-1].offsets == [(5.0, 5.0), (-5.0, -5.0)]
        # escape cancels a dialog without sending
        n = len(client.sent)
        await pilot.press("s", "escape")
        await settle(app, pilot)
        assert len(client.sent) == n


def test_parse_shape_and_health_and_map_units():
    assert parse_shape_answer("vee").shape == "vee"
    assert parse_shape_answer("5,5; -5,-5").offsets == [(5.0, 5.0), (-5.0, -5.0)]
    with pytest.raises(ValueError):
        parse_shape_answer("5,5,5 1,2")
    client = ScriptedClient()
    snap = client.snapshot()
    assert vehicle_health(snap, snap.vehicles[1]).status == "OK"
    text = render_map(snap, 40, 12).plain
    assert text.count("\n") == 11 and "m/col" in text  # the legend's short form: it fits 40 columns
    assert "1 col = " in render_map(snap, 60, 12).plain
    empty = render_map(BusSnapshot(now_s=0.0), 40, 12).plain
    assert "no vehicles" in empty


@pytest.mark.e2e
@pytest.mark.asyncio
async def test_tui_over_the_real_bus_in_process():
    """The same app, fed by a real GcsBus + BusClient over loopback zenoh TCP."""
    board = SnapshotBoard()
    for i in (1, 2, 3):
        board.set_vehicle(vs(i))
    board.set_formation(formation())
    received: list[CommandRequest] = []

    def sink(req: CommandRequest) -> str:
        received.append(req)
        return f"{req.verb} ok"

    bus, endpoint = open_on_a_free_port(lambda ep: GcsBus(board, sink, BusConfig(fleet="tui", listen=(ep,))))
    client = BusClient(BusConfig.client(endpoint, fleet="tui"), source="tui-test")
    task = None
    try:
        task = asyncio.create_task(bus.run(0.05))
        client.open()
        app = GroundStationApp(client)
        async with app.run_test(size=SIZE) as pilot:
            await until(pilot, lambda: app.query_one("#fleet", FleetTable).row_count == 3
                        and "OK" in cell(app, 3, "status"), 5.0, "three vehicles over the bus")
            assert cell(app, 3, "status") == "OK"
            await pilot.press("t")
            await asyncio.wait_for(app.workers.wait_for_complete(), 10)
            await pilot.pause()
            assert [(r.verb, r.sysid, r.source) for r in received] == [("takeoff", None, "tui-test")]
            assert app.replies[-1].ok and app.replies[-1].message == "takeoff ok"
    finally:
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        client.close()
        bus.close()


def screen_row(table: FleetTable, y: int) -> tuple[str, list[str]]:
    """Line ``y`` of the fleet table's content as drawn: its text and its segment styles."""
    strip = table.render_line(y)
    return strip.text, [str(seg.style) for seg in strip if seg.text.strip()]


@pytest.mark.asyncio
async def test_fleet_table_draws_rows_cursor_and_highlights():
    client = ScriptedClient(4)
    client.received[2] = client.now - 2.5  # STALE
    client.vehicles[4] = vs(4, failsafe="battery", battery_pct=12.0)
    app = GroundStationApp(client)
    async with app.run_test(size=WIDE) as pilot:  # every column
        await pilot.pause()
        table = app.query_one("#fleet", FleetTable)
        header, _ = screen_row(table, 0)
        assert header.startswith(" ID   Autopilot  Mode          Armed ")
        text, styles = screen_row(table, 1)
        assert text.startswith(" 1    ardupilot  GUIDED        ARMED ") and table.row_text(0).startswith(text.rstrip())
        cursor_bg = styles[0].split(" on ")[1]
        text2, styles2 = screen_row(table, 2)
        assert text2.startswith(" 2    ardupilot  GUIDED ") and "STALE" in table.row_text(1)
        assert all(s.startswith("yellow") for s in styles2) and cursor_bg not in styles2[0]
        _, styles4 = screen_row(table, 4)
        assert all("white on red" in s for s in styles4)
        # the cursor moves with ↓: row 2 is drawn with the cursor background, row 1 is not
        await pilot.press("down")
        await pilot.pause()
        assert table.cursor_row == 1 and app.selected == 2
        assert screen_row(table, 2)[1][0].endswith(cursor_bg) and not screen_row(table, 1)[1][0].endswith(cursor_bg)
        assert "yellow" in screen_row(table, 2)[1][0]  # the health colour stays readable under the cursor
        # new values are drawn in the next frame
        client.vehicles[3] = vs(3, mode="LOITER")
        await next_frame(pilot, app)
        assert screen_row(table, 3)[0].startswith(" 3    ardupilot  LOITER ")
        # a vehicle disappears: the cursor stays on the same vehicle
        await pilot.press("down")
        await pilot.pause()
        assert app.selected == 3
        del client.vehicles[1]
        await next_frame(pilot, app)
        assert table.row_keys == [2, 3, 4] and table.cursor_row == 1 and app.selected == 3
        assert screen_row(table, 1)[0].startswith(" 2 ")


@pytest.mark.asyncio
async def test_twenty_vehicles_scroll_keys_and_click():
    client = ScriptedClient(20)
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        table = app.query_one("#fleet", FleetTable)
        assert table.row_count == 20
        visible = table.scrollable_content_region.height - 1  # below the header (and above a scrollbar)
        assert visible < 20  # the table scrolls
        for _ in range(19):
            await pilot.press("down")
        await pilot.pause()
        assert app.selected == 20 and table.cursor_row == 19
        # the cursor row is on screen, the header stays on top
        assert screen_row(table, 0)[0].startswith(" ID ")
        drawn = [screen_row(table, y)[0].split()[0] for y in range(1, visible + 1)]
        assert drawn[-1] == "20" and drawn[0] == str(20 - visible + 1)
        await pilot.press("D")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen) and "vehicle 20" in app.screen.question
        await pilot.press("y")
        await settle(app, pilot)
        # a click on the first drawn row (border + header: y=2) selects what is drawn there
        await pilot.click("#fleet", offset=(4, 2))
        await pilot.pause()
        assert app.selected == int(drawn[0])
        assert f"Vehicle {drawn[0]} " in str(app.query_one("#detail", Static).render())
        await pilot.press("home")
        await pilot.pause()
        assert app.selected == 1 and screen_row(table, 1)[0].split()[0] == "1"
        await pilot.press("H")
        await settle(app, pilot)
        assert sent(client) == [("disarm", 20), ("hold", 1)]
        # the follower panel lists every follower (scrolling too)
        followers = app.query_one("#followers", FollowerPanel)
        assert followers.sysids == [2, 3]  # the scripted formation has two followers


@pytest.mark.asyncio
async def test_the_log_follows_its_newest_line_and_its_scroll_bar_keeps_up():
    """The log pane grows without laying the screen out again (widgets.EventLog): it still scrolls
    to the newest line, and its scroll bar appears and tracks the number of lines."""
    client = ScriptedClient()
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await next_frame(pilot, app)
        log = app.query_one("#log", RichLog)
        for k in range(30):
            client.events.append(Event(t_s=2.0 + k, kind="statustext", text=f"line {k}", sysid=1))
            if k % 10 == 9:  # ten lines to a frame
                await next_frame(pilot, app)
            else:
                await pilot.pause()
        await next_frame(pilot, app)
        assert any("line 29" in line.text for line in log.lines)
        assert log.show_vertical_scrollbar
        assert log.vertical_scrollbar.window_virtual_size == len(log.lines) > log.scrollable_content_region.height
        assert log.max_scroll_y > 0 and log.scroll_y == log.max_scroll_y  # the newest line is on screen
        bottom = log.render_line(log.scrollable_content_region.height - 1).text
        assert "line 29" in bottom


@pytest.mark.asyncio
async def test_a_big_fleet_draws_its_panes_in_turns_and_every_pane_keeps_up():
    """Above BIG_FLEET vehicles the table and map, then the formation and vehicle panes, are drawn
    on alternate frames: each is at most a frame behind, and the followers' error history still
    gets every formation sample."""
    client = ScriptedClient(30)
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await next_frame(pilot, app)
        followers = app.query_one("#followers", FollowerPanel)
        before = len(followers.history[2])
        for k in range(6):  # one new formation sample (and a moved vehicle 1) per UI frame
            client.formation = formation(t_s=10.0 + k, ex=1.0 + k)
            client.vehicles[1] = vs(1, n_m=100.0 + k, d_m=-10.0 - k)
            await next_frame(pilot, app)
        await next_frame(pilot, app, 2)  # two more frames: every pane has had its turn
        assert len(followers.history[2]) - before == 6  # no sample was skipped on the frames not drawn
        assert "ex  +6.00" in followers.follower_text(2)
        assert cell(app, 1, "alt").strip() == "15.0"  # the table
        assert "+105.00" in str(app.query_one("#detail", Static).render())  # the vehicle pane
        assert "t 15.0s" in str(app.query_one("#formation-header", Static).render())  # the formation header
