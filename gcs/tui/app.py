"""The Textual ground station: renders bus snapshots at a fixed rate, sends commands over the bus.

Data down, messages up: the only input is ``client.snapshot()`` (a ``BusSnapshot``), polled by
one ``set_interval`` timer at ``ui_hz`` (≤ 10); the only output is ``await client.send(request)``
run in a worker (the keys and commands: ``gcs.tui.operator.OperatorApp``, which this extends
with the screen). Nothing here is touched from zenoh threads. The client's lifetime belongs to
the caller (``tui_main`` opens and closes the ``BusClient`` around ``app.run()``).
"""

from __future__ import annotations

import contextlib

from rich.text import Text
from textual import events
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.css.query import NoMatches
from textual.timer import Timer
from textual.widgets import Footer, Header, RichLog, Static

from gcs.bus.node import BusSnapshot
from gcs.bus.schema import EventKind
from gcs.tui.operator import BusClientLike, OperatorApp
from gcs.tui.panes import FollowerPanel, FormationMap
from gcs.tui.render import detail_text, event_text, fleet_cells, formation_header, vehicle_health
from gcs.tui.watch import DisarmWatch, StationWait
from gcs.tui.widgets import EventLog, FleetTable

MAX_UI_HZ = 10.0
QUIT_NO_STATION = "no-station"  # App.return_value: no ground station answered within station_timeout_s

# Layout (the screen must fit 120×40 and degrade below it; nothing is cut mid-value):
MAP_MIN_W, MAP_MAX_W = 34, 60  # the map's width; hidden when the terminal is narrower than MAP_HIDE_BELOW_W
MAP_HIDE_BELOW_W = 110
BIG_FLEET = 20  # more vehicles: the fleet table and the map + follower list are redrawn on alternate frames
COMPACT_BELOW_H = 36  # shorter terminals: no title bar, a shorter log
FULL_FLEET_W = 129  # every fleet column + the border (render.layout_width(FLEET_LAYOUT) + 2)


class GroundStationApp(OperatorApp):
    """The skein ground station TUI. ``client`` is a ``BusClient`` or anything with the same
    ``snapshot()`` / ``async send()`` (tests use a scripted one).

    It ends with ``App.return_value``: None (an ordinary quit, nothing airborne), ``"land"``
    (the operator chose "land and quit"), ``"leave"`` ("quit and leave them flying"), or
    ``"no-station"`` (no ground station answered within ``station_timeout_s``). The caller acts
    on it: the in-process station lands and waits, or leaves the vehicles running; ``gcs tui
    --connect`` sends the fleet-wide land over the bus for "land" and nothing otherwise.
    ``endpoint`` names where the station is expected (default: the client's connect endpoints);
    ``remote`` words the quit question for a TUI whose station runs elsewhere."""

    TITLE = "skein ground station"
    AUTO_FOCUS = "#fleet"
    CSS = """
    #top { height: 1fr; }
    #fleet { width: 1fr; border: round $primary; }
    #map { width: 34; border: round $primary; }
    #mid { height: 12; }
    #formation { width: 1fr; border: round $secondary; }
    #formation-header { height: auto; }
    #followers { height: 1fr; }
    #detail { width: 42; height: 1fr; border: round $secondary; padding: 0 1; }
    #log { height: 9; border: round $panel; }
    #banner { height: auto; display: none; padding: 0 1; background: $warning 30%; text-style: bold; }
    #banner.show { display: block; }
    #banner.nogcs { background: $error; color: $text; }
    #status { height: 1; background: $boost; padding: 0 1; }
    #status.nogcs { background: $error; color: $text; text-style: bold; }
    """

    def __init__(
        self,
        client: BusClientLike,
        *,
        ui_hz: float = MAX_UI_HZ,
        takeoff_alt_m: float = 10.0,
        command_timeout_s: float = 10.0,
        endpoint: str | None = None,
        remote: bool = False,
        station_timeout_s: float | None = None,
    ) -> None:
        if endpoint is None:
            connect = getattr(getattr(client, "config", None), "connect", ())
            endpoint = ", ".join(connect) if connect else "the fleet bus"
        super().__init__(client, takeoff_alt_m=takeoff_alt_m, command_timeout_s=command_timeout_s,
                         endpoint=endpoint, remote=remote)
        self.station_timeout_s = station_timeout_s
        self.disarm = DisarmWatch()
        self.station_wait = StationWait(endpoint)
        self.ui_hz = min(float(ui_hz), MAX_UI_HZ)
        self._timer: Timer | None = None
        self._events_seen = 0
        self._formation_t: float | None = None
        self.frames = 0
        self._stopping = False
        self._static_cache: dict[str, Text | str] = {}

    # layout ----------------------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        yield Header(show_clock=False)
        with Horizontal(id="top"):
            table = FleetTable(id="fleet")
            table.border_title = "Fleet"
            yield table
            fmap = FormationMap(id="map")
            fmap.border_title = "Map (north up)"
            yield fmap
        with Horizontal(id="mid"):
            with Vertical(id="formation") as form:
                form.border_title = "Formation"
                yield Static(id="formation-header")
                yield FollowerPanel(id="followers")
            detail = Static(id="detail")
            detail.border_title = "Vehicle"
            yield detail
        log = EventLog(id="log", max_lines=1000, wrap=True, markup=False)
        log.border_title = "Log"
        yield log
        yield Static(id="banner")
        yield Static(id="status")
        yield Footer()

    def on_resize(self, event: events.Resize) -> None:
        self.fit_layout(event.size.width, event.size.height)

    def fit_layout(self, width: int, height: int) -> None:
        """Size the panes for a ``width``×``height`` terminal: the map takes what the fleet table
        leaves (within MAP_MIN_W..MAP_MAX_W) or is hidden when narrow; short: compact."""
        with contextlib.suppress(NoMatches):
            fmap = self.query_one("#map", FormationMap)
            if width < MAP_HIDE_BELOW_W:
                fmap.display = False
            else:
                fmap.display = True
                fmap.styles.width = max(MAP_MIN_W, min(MAP_MAX_W, width - FULL_FLEET_W))
            compact = height < COMPACT_BELOW_H
            self.query_one(Header).display = not compact
            self.query_one("#log", RichLog).styles.height = 6 if compact else 9
            self.query_one(Footer).compact = width < 120

    def on_mount(self) -> None:
        self.fit_layout(self.size.width, self.size.height)
        self._tick()
        self._timer = self.set_interval(1.0 / self.ui_hz, self._tick)

    def on_unmount(self) -> None:
        self._stopping = True
        if self._timer is not None:
            self._timer.stop()
            self._timer = None

    # rendering -------------------------------------------------------------------------------
    def _tick(self) -> None:
        if self._stopping:
            return
        try:
            self.render_snapshot(self.client.snapshot())
        except NoMatches:  # the app is tearing down
            return

    def render_snapshot(self, snap: BusSnapshot) -> None:
        self.snap = snap
        self.frames += 1
        # A big fleet changes most rows of the table, the map and the follower list every frame:
        # the top of the screen (table and map) and the middle (formation and vehicle panes) take
        # turns, each at half the UI rate. Textual composites the box around everything a frame
        # changed, every widget in it: one band a frame is half the widgets and half the lines.
        big = len(snap.vehicles) > BIG_FLEET
        top = not big or self.frames % 2 == 0
        mid = not big or self.frames % 2 == 1
        if top:
            self._render_fleet(snap)
            self.query_one(FormationMap).show_snapshot(snap)
            self._render_status(snap)  # the fleet's health count, with the table
        if mid:
            self._render_detail(snap)
        self._render_formation(snap, draw=mid)
        self._render_log(snap)
        self._render_banner(snap)
        self._check_station_timeout(snap)

    def _render_fleet(self, snap: BusSnapshot) -> None:
        table = self.query_one("#fleet", FleetTable)
        keys = sorted(snap.vehicles)
        if keys != table.row_keys:
            table.update_rows({sysid: fleet_cells(snap, snap.vehicles[sysid]) for sysid in keys})
        else:  # only the rows on screen are worth their cells (100 vehicles: ~30 of them)
            view = table.keys_in_view()
            table.update_rows({s: fleet_cells(snap, snap.vehicles[s]) if s in view or (old := table.cells_of(s)) is None
                               else old for s in keys})
        if table.selected is not None and self.selected not in table.row_keys:
            self.selected = table.selected

    def _set(self, selector: str, content: Text | str) -> None:
        """Static.update only when the content changed; the screen is laid out again only when the
        number of lines changed (an auto-height pane must grow or shrink with it)."""
        old = self._static_cache.get(selector)
        if old != content:
            self._static_cache[selector] = content
            relayout = old is None or _line_count(old) != _line_count(content)
            self.query_one(selector, Static).update(content, layout=relayout)

    def _render_formation(self, snap: BusSnapshot, *, draw: bool = True) -> None:
        """The formation header and the follower list (if ``draw``); the followers' histories always."""
        status = snap.formation
        if draw:
            header = self.query_one("#formation-header", Static)
            self._set("#formation-header", formation_header(status, header.content_region.width or 200))
        if status is None:
            return
        new_sample = status.t_s != self._formation_t
        self._formation_t = status.t_s
        self.query_one("#followers", FollowerPanel).show_status(status, new_sample, draw=draw)

    def _render_detail(self, snap: BusSnapshot) -> None:
        v = snap.vehicles.get(self.selected) if self.selected is not None else None
        self._set("#detail", detail_text(snap, v))

    def _render_log(self, snap: BusSnapshot) -> None:
        new = snap.events_total - self._events_seen
        if new <= 0:
            return
        log = self.query_one("#log", RichLog)
        for event in snap.events[-min(new, len(snap.events)):] if snap.events else ():
            if event.kind is EventKind.AUTO_DISARM:  # gathered into one line for all (DisarmWatch)
                self.disarm.note_event(event, snap.now_s)
            else:
                log.write(event_text(event))
        self._events_seen = snap.events_total

    def _render_banner(self, snap: BusSnapshot) -> None:
        """One line above the status bar when something needs the operator: no ground station
        (where, and that it retries), or the auto-disarm countdown; the auto-disarm itself is
        logged."""
        self.station_wait.update(snap)
        self.disarm.update(snap)
        line = self.disarm.pop_log_line(snap.now_s)
        if line:
            self.log_line(line, "bold yellow")
        waiting = self.station_wait.text(snap)
        text = waiting or self.disarm.countdown_text(snap)
        self.query_one(FormationMap).waiting_text = waiting
        banner = self.query_one("#banner", Static)
        banner.set_class(bool(text), "show")
        banner.set_class(bool(waiting), "nogcs")
        if self._static_cache.get("#banner") != text:
            self._static_cache["#banner"] = text
            banner.update(text)  # may change the height (shown/hidden): a re-layout

    def _check_station_timeout(self, snap: BusSnapshot) -> None:
        if (self.station_timeout_s is not None and not self.station_wait.seen
                and self.station_wait.waited_s(snap) >= self.station_timeout_s):
            self.exit(QUIT_NO_STATION)

    @property
    def banner_text(self) -> str:
        return str(self._static_cache.get("#banner", ""))

    def _render_status(self, snap: BusSnapshot) -> None:
        bar = self.query_one("#status", Static)
        n = len(snap.vehicles)
        bad = sum(1 for v in snap.vehicles.values() if vehicle_health(snap, v).status != "OK")
        target = f"selected #{self.selected}" if self.selected is not None else "no selection"
        if snap.gcs_alive:
            text = f"station connected · fleet '{self.client.fleet}' · {n} vehicles, {bad} need attention"
            bar.remove_class("nogcs")
        else:
            text = f"NO GROUND STATION · fleet '{self.client.fleet}' · {n} vehicles last seen"
            bar.add_class("nogcs")
        if snap.decode_errors:
            text += f" · {snap.decode_errors} bad payloads"
        self._set("#status", f"{text} · {target} · ? help")

    def on_fleet_table_row_highlighted(self, event: FleetTable.RowHighlighted) -> None:
        self.selected = event.sysid
        if self.snap is not None:
            self._render_detail(self.snap)
            self._render_status(self.snap)


def _line_count(content: Text | str) -> int:
    return (content.plain if isinstance(content, Text) else content).count("\n") + 1

