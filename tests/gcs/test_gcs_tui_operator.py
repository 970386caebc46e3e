"""Pilot tests of what the operator sees and decides: quitting with vehicles airborne, the
auto-disarm countdown, no ground station, the RMS figures, headings, and the layout at 120×40
and 100×30 (nothing cut mid-value)."""

from __future__ import annotations

import math

import pytest
from rich.cells import cell_len
from textual.widgets import Footer, Header, RichLog, Static

from gcs.bus.node import BusSnapshot
from gcs.bus.schema import CommandReply, CommandRequest, Event, EventKind, FollowerStatus, FormationStatus
from gcs.tui import GroundStationApp
from gcs.tui.__main__ import finish_quit
from gcs.tui.app import QUIT_NO_STATION
from gcs.tui.panes import FollowerPanel, FormationMap
from gcs.tui.render import detail_text, formation_header
from gcs.tui.screens import SHAPE_NAMES_TEXT, HelpScreen, QuitScreen, help_text
from gcs.tui.watch import DisarmWatch, airborne
from gcs.tui.widgets import FleetTable
from tests.gcs.test_gcs_tui import ScriptedClient, settle, vs
from tests.support.tui import next_frame, until

SIZE = (120, 40)


def log_text(app) -> str:
    return "\n".join(line.text for line in app.query_one("#log", RichLog).lines)


# -- 1. q while flying ---------------------------------------------------------------------------
@pytest.mark.asyncio
async def test_quit_with_nothing_airborne_just_quits():
    client = ScriptedClient()
    for i in client.vehicles:
        client.vehicles[i] = vs(i, armed=False, landed_state="ON_GROUND", airborne=False, d_m=0.0)
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.press("q")
        await pilot.pause()
    assert app.return_value is None and client.sent == []


@pytest.mark.asyncio
@pytest.mark.parametrize(("answer", "result"), [("l", "land"), ("f", "leave"), ("#land", "land"),
                                                ("#leave", "leave")])  # a key, or a click on the button
async def test_quit_while_flying_asks_land_leave_or_cancel(answer, result):
    client = ScriptedClient()  # three vehicles IN_AIR
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        await pilot.press("q")
        await pilot.pause()
        assert isinstance(app.screen, QuitScreen)
        assert app.screen.question == ("3 vehicles airborne (1, 2, 3): land and quit / quit and leave them flying"
                                       " / cancel")
        # cancel (c or Escape): nothing happens, the TUI runs on
        await pilot.press("c")
        await pilot.pause()
        assert not isinstance(app.screen, QuitScreen) and app.is_running and "quit cancelled" in log_text(app)
        await pilot.press("q")
        await pilot.pause()
        await pilot.press("escape")
        await pilot.pause()
        assert app.is_running and not isinstance(app.screen, QuitScreen)
        await pilot.press("q")
        await pilot.pause()
        if answer.startswith("#"):
            await pilot.click(answer)
        else:
            await pilot.press(answer)
        await pilot.pause()
    assert app.return_value == result
    assert client.sent == []  # the app never commands the fleet on quit: its caller does


def test_airborne_is_what_the_station_says_and_needs_a_station():
    client = ScriptedClient()
    client.vehicles[2] = vs(2, landed_state="ON_GROUND", armed=True, airborne=False, d_m=0.0)
    client.vehicles[3] = vs(3, landed_state="UNDEFINED", armed=True, airborne=True, d_m=-0.2)  # not read by the TUI
    assert airborne(client.snapshot()) == [1, 3]
    client.gcs_alive = False  # nothing could be commanded: quitting asks nothing
    assert airborne(client.snapshot()) == []


class CommandingClient:
    def __init__(self, reply: CommandReply) -> None:
        self.reply = reply
        self.sent: list[CommandRequest] = []

    def command(self, request: CommandRequest, timeout_s: float = 5.0) -> CommandReply:
        self.sent.append(request)
        return self.reply


def test_remote_quit_lands_only_when_asked(capsys):
    ok = CommandingClient(CommandReply(ok=True, verb="land", message="LAND accepted by every vehicle"))
    assert finish_quit(None, ok, "tcp/h:7447") == 0 and ok.sent == []
    assert finish_quit("leave", ok, "tcp/h:7447") == 0 and ok.sent == []
    assert "fly on under the ground station at tcp/h:7447" in capsys.readouterr().out
    assert finish_quit("land", ok, "tcp/h:7447") == 0
    assert [(r.verb, r.sysid) for r in ok.sent] == [("land", None)]  # the fleet-wide land, and its reply
    assert "land → all: LAND accepted by every vehicle" in capsys.readouterr().out
    refused = CommandingClient(CommandReply(ok=False, verb="land", error="bus error: no ground station"))
    assert finish_quit("land", refused, "tcp/h:7447") == 1
    assert "land → all failed: bus error: no ground station" in capsys.readouterr().err


@pytest.mark.asyncio
async def test_help_says_what_quit_does():
    app = GroundStationApp(ScriptedClient())
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("question_mark")
        await pilot.pause()
        assert isinstance(app.screen, HelpScreen)
        text = " ".join(help_text().split())
        assert "Nothing airborne: it just quits" in text
        assert "land and quit [/b] (lands them, quits when they are down)" in text.replace("quit[/b]", "quit [/b]")
        assert "quit and leave them flying" in text and "cancel" in text
        assert ("gcs tui --connect[/b]: quitting never commands the fleet unless you choose land and quit "
                "(then it sends the fleet-wide land and waits for the station's reply)") in text
        await pilot.press("escape")


@pytest.mark.asyncio
async def test_the_virtual_stick_turns_keys_into_nudges_until_escape():
    from gcs.tui.stick import SPEED_M_S, YAW_DEG_S, StickScreen

    client = ScriptedClient()
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await pilot.press("v")
        await until(pilot, lambda: isinstance(app.screen, StickScreen))
        for key in ("w", "w", "right", "e"):
            await pilot.press(key)
        await until(pilot, lambda: len(client.sent) == 4)
        assert [r.verb for r in client.sent] == ["nudge"] * 4 and all(r.sysid is None for r in client.sent)
        assert [r.stick for r in client.sent] == [(SPEED_M_S, 0, 0, 0), (SPEED_M_S, 0, 0, 0), (0, SPEED_M_S, 0, 0),
                                                 (0, 0, 0, YAW_DEG_S)]
        await pilot.press("escape")
        await until(pilot, lambda: not isinstance(app.screen, StickScreen))
        await pilot.press("a")   # the keys are the fleet's again: a arms
        await until(pilot, lambda: len(client.sent) == 5)
        assert client.sent[-1].verb == "arm"


# -- 2. auto-disarm ------------------------------------------------------------------------------
def on_ground(client: ScriptedClient, armed: bool, disarm_in_s: float | None = None) -> None:
    for i in client.vehicles:
        client.vehicles[i] = vs(i, armed=armed, landed_state="ON_GROUND", airborne=False, d_m=0.0, vn_m_s=0.0,
                                auto_disarm_in_s=disarm_in_s, auto_disarm_delay_s=10.0)


@pytest.mark.asyncio
async def test_armed_on_the_ground_shows_the_stations_countdown_then_logs_its_auto_disarm_events_once():
    client = ScriptedClient()
    on_ground(client, armed=True, disarm_in_s=10.0)
    app = GroundStationApp(client)
    async with app.run_test(size=SIZE) as pilot:
        await next_frame(pilot, app)
        assert app.banner_text == "armed on the ground: auto-disarm in 10 s — take off (t) or disarm (d)"
        assert app.query_one("#banner", Static).display
        on_ground(client, armed=True, disarm_in_s=7.0)  # the station counts (sim seconds)
        await next_frame(pilot, app)
        assert app.banner_text == "armed on the ground: auto-disarm in 7 s — take off (t) or disarm (d)"
        # the station saw them disarm by themselves; a STATUSTEXT saying so is only logged as such
        on_ground(client, armed=False)
        client.events += [Event(t_s=30.0, kind=EventKind.AUTO_DISARM, text="disarmed itself", severity=5, sysid=i)
                          for i in (1, 2, 3)]
        client.events += [Event(t_s=30.0, kind=EventKind.STATUSTEXT, text="Auto disarmed", severity=6, sysid=1)]
        await next_frame(pilot, app)
        await next_frame(pilot, app)  # and one more: nothing is logged twice
        assert app.banner_text == "" and not app.query_one("#banner", Static).display
        log = log_text(app)
        assert log.count("vehicles 1, 2, 3 disarmed on the ground (auto-disarm after 10 s)") == 1, log
        assert "disarmed itself" not in log  # the events come out as the one line


def snap_at(vehicles, now_s: float) -> BusSnapshot:
    return BusSnapshot(now_s=now_s, vehicles={v.sysid: v for v in vehicles}, gcs_alive=True,
                       alive_vehicles=frozenset(v.sysid for v in vehicles))


def test_disarm_watch_gathers_the_vehicles_of_one_auto_disarm_until_none_counts_down():
    w = DisarmWatch()
    counting = [vs(1, auto_disarm_in_s=0.4, auto_disarm_delay_s=10.0), vs(2, auto_disarm_in_s=0.5,
                                                                          auto_disarm_delay_s=10.0)]
    w.update(snap_at(counting, 0.0))
    assert w.remaining_s(snap_at(counting, 0.0)) == 0.4
    w.note_event(Event(t_s=10.0, kind=EventKind.AUTO_DISARM, text="", sysid=1), 0.5)
    w.update(snap_at([vs(1, auto_disarm_delay_s=10.0), counting[1]], 0.5))
    assert w.pop_log_line(0.5) is None  # vehicle 2 still counts down: wait for it (a while)
    w.note_event(Event(t_s=10.1, kind=EventKind.AUTO_DISARM, text="", sysid=2), 0.6)
    w.update(snap_at([vs(1, auto_disarm_delay_s=10.0), vs(2, auto_disarm_delay_s=10.0)], 0.6))
    assert w.pop_log_line(0.6) == "vehicles 1, 2 disarmed on the ground (auto-disarm after 10 s)"
    assert w.pop_log_line(3.0) is None
    w.note_event(Event(t_s=20.0, kind=EventKind.STATUSTEXT, text="Auto disarmed", sysid=3), 4.0)
    assert w.pop_log_line(9.0) is None  # only the station's event counts


# -- 3. no ground station ------------------------------------------------------------------------
@pytest.mark.asyncio
async def test_no_ground_station_says_where_and_retries_then_times_out():
    client = ScriptedClient(0)
    client.gcs_alive = False
    client.formation = None
    app = GroundStationApp(client, endpoint="tcp/127.0.0.1:1", station_timeout_s=5.0)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.banner_text.startswith("no ground station"))
        assert app.banner_text == "no ground station answers at tcp/127.0.0.1:1 — retrying (0 s)"
        status = str(app.query_one("#status", Static).render())
        assert status.startswith("NO GROUND STATION") and app.query_one("#status").has_class("nogcs")
        assert "no ground station answers at tcp/127.0.0.1:1" in app.query_one(FormationMap).plain
        client.now += 3.0
        await until(pilot, lambda: "(3 s)" in app.banner_text)  # the next UI refresh (10 Hz)
        assert app.banner_text == "no ground station answers at tcp/127.0.0.1:1 — retrying (3 s)"
        client.now += 2.5
        await until(pilot, lambda: app.return_value is not None)
    assert app.return_value == QUIT_NO_STATION


@pytest.mark.asyncio
async def test_station_lost_later_is_said_and_does_not_time_out():
    client = ScriptedClient()
    app = GroundStationApp(client, endpoint="tcp/10.0.0.5:7447", station_timeout_s=1.0)
    async with app.run_test(size=SIZE) as pilot:
        await next_frame(pilot, app)
        assert app.banner_text == ""
        client.gcs_alive = False
        client.now += 30.0
        await next_frame(pilot, app)
        client.now += 2.0
        await next_frame(pilot, app)
        assert app.banner_text == "ground station at tcp/10.0.0.5:7447 lost — retrying (2 s)"
        assert app.is_running  # the timeout is for the first answer only
        await pilot.press("q")  # no station: nothing could be commanded, so no question
        await pilot.pause()
    assert app.return_value is None


# -- 4. one vocabulary ---------------------------------------------------------------------------
def test_tui_shape_names_are_the_stations():
    from formation.shapes import SHAPE_ALIASES, shape_kind

    for part in SHAPE_NAMES_TEXT.replace("(", ",").replace(")", ",").split(","):
        if part.strip():
            assert shape_kind(part.strip(), allow_explicit=False)  # every name the TUI offers is one
    assert all(kind in SHAPE_NAMES_TEXT for kind in set(SHAPE_ALIASES.values()))


# -- 5. RMS that agrees, 6. timer/heading ----------------------------------------------------------
def test_formation_header_shows_both_rms_labelled():
    st = FormationStatus(t_s=10.0, phase="fly", leader=1, shape="v", elapsed_s=12.3, rms_m=1.5, settle_s=5.0,
                         rms_settled_m=0.04, followers=[FollowerStatus(2, 0.1, 0.0, 0.0, True, 1.5,
                                                                       rms_settled_m=0.04)])
    text = formation_header(st).plain
    assert "RMS since start 1.50 m  RMS settled (after 5 s) 0.04 m" in text
    early = formation_header(FormationStatus(t_s=1.0, phase="form_up", rms_m=2.0)).plain
    assert "RMS settled (after 5 s) — m" in early


def test_detail_heading_is_0_to_359():
    client = ScriptedClient()
    v = vs(1, yaw_rad=math.radians(359.8))
    text = detail_text(client.snapshot(), v).plain
    assert "hdg        0°" in text and "360" not in text
    assert "hdg      359°" in detail_text(client.snapshot(), vs(1, yaw_rad=math.radians(359.4))).plain


def test_detail_shows_an_external_leaders_estimate_in_place_of_its_attitude():
    from dataclasses import replace

    from gcs.bus.schema import LeaderEstimate
    from gcs.tui.render import DETAIL_WIDTH

    client = ScriptedClient()
    plain = detail_text(client.snapshot(), vs(1)).plain
    assert "att   roll" in plain and "est acc" not in plain
    est = LeaderEstimate(1.0, 2.0, -10.0, 5.0, 0.0, 0.0, -1.8, 1.8, 0.0, 1.5, 0.3, 0.05)
    text = detail_text(client.snapshot(), replace(vs(1), estimate=est)).plain
    assert "est acc  -1.8 +1.8 m/s² age 0.05 s" in text and "att   roll" not in text
    assert len(text.splitlines()) == 10 and max(map(len, text.splitlines())) <= DETAIL_WIDTH


# -- 6. the layout fits ---------------------------------------------------------------------------
def fits_whole(app, width: int, height: int) -> None:
    """Every pane inside the screen; every line of text inside its pane (nothing cut)."""
    for w in app.screen.query("*"):
        if w.display and w.region.area:
            r = w.region
            assert r.right <= width and r.bottom <= height, (w, r)
    table = app.query_one("#fleet", FleetTable)
    content_w = table.scrollable_content_region.width
    assert cell_len(table.header_text()) <= content_w
    assert all(cell_len(table.row_text(i)) <= content_w for i in range(table.row_count))
    detail = app.query_one("#detail", Static)
    dw = detail.content_region.width
    for line in str(detail.render()).splitlines():
        assert cell_len(line) <= dw, (line, dw)
    panel = app.query_one("#followers", FollowerPanel)
    for y in range(len(panel.lines)):
        assert cell_len(panel.line_text(y)) <= panel.scrollable_content_region.width
    fmap = app.query_one(FormationMap)
    if fmap.display:
        legend = fmap.line_text(len(fmap.lines) - 1)
        assert legend.startswith("N↑") and cell_len(legend) <= fmap.size.width
    header = app.query_one("#formation-header", Static)
    snap = app.snap
    assert snap is not None and snap.formation is not None
    lines = formation_header(snap.formation, header.content_region.width).plain.splitlines()
    assert str(header.render()).splitlines() == lines  # what is drawn
    for line in lines:  # no line wraps (a value from its unit)
        assert cell_len(line) <= header.content_region.width, (line, header.content_region.width)
    status = str(app.query_one("#status", Static).render())
    assert cell_len(status) <= app.query_one("#status").content_region.width, status


def worst_case_formation() -> FormationStatus:
    """The widest formation texts: a long phase and shape, two-digit RMS figures and errors."""
    return FormationStatus(t_s=1.0, phase="form_up", leader=1, shape="line_abreast", elapsed_s=1234.5, rms_m=12.34,
                           settle_s=12.5, rms_settled_m=10.05, followers=[
                               FollowerStatus(2, -12.34, -12.34, -3.1, False, 12.34, -5.0, -5.0, rms_settled_m=10.05),
                               FollowerStatus(3, 0.1, 0.1, 0.0, True, 0.1, slot_n_m=-5.0, slot_e_m=-5.0)])


@pytest.mark.asyncio
async def test_layout_at_120x40_shows_table_map_and_legend_whole():
    client = ScriptedClient()
    client.formation = worst_case_formation()
    app = GroundStationApp(client)
    async with app.run_test(size=(120, 40)) as pilot:
        await settle(app, pilot)
        fits_whole(app, 120, 40)
        table = app.query_one("#fleet", FleetTable)
        assert {"sysid", "mode", "armed", "alt", "status", "bat"} <= set(table.column_keys)
        assert table.header_text().rstrip().endswith("Status")
        fmap = app.query_one(FormationMap)
        assert fmap.display and "slot" in fmap.line_text(len(fmap.lines) - 1)
        assert app.query_one(Header).display
        assert table.scrollable_content_region.height - 1 >= 10  # ten vehicles in view


@pytest.mark.asyncio
async def test_layout_at_100x30_drops_the_map_and_columns_never_cuts():
    client = ScriptedClient()
    client.formation = worst_case_formation()
    app = GroundStationApp(client)
    async with app.run_test(size=(100, 30)) as pilot:
        await settle(app, pilot)
        fits_whole(app, 100, 30)
        assert not app.query_one(FormationMap).display
        table = app.query_one("#fleet", FleetTable)
        assert "ap" not in table.column_keys and {"sysid", "mode", "armed", "alt", "status"} <= set(table.column_keys)
        assert table.scrollable_content_region.height - 1 >= 3  # the three vehicles in view
        assert not app.query_one(Header).display and app.query_one(Footer).compact
        # wider again: the columns and the map come back
        await pilot.resize_terminal(180, 45)
        await settle(app, pilot)
        await next_frame(pilot, app)  # the formation header is worded for the new width on the next frame
        assert app.query_one(FormationMap).display and table.column_keys[:3] == ["sysid", "ap", "mode"]
        fits_whole(app, 180, 45)
