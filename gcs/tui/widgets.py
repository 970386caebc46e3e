"""Line-API widgets for the parts of the screen that change every frame.

Each keeps its content as plain (text, style) runs from ``gcs.tui.render``, turns a line into a
``Strip`` only when that line changed, and refreshes only the changed lines. Rich rendering of
whole tables (``DataTable``) or ``Text`` (``Static``) each frame was most of the TUI's CPU.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

from rich.cells import cell_len
from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual import events
from textual.binding import Binding, BindingType
from textual.geometry import Region, Size
from textual.message import Message
from textual.reactive import Reactive
from textual.scroll_view import ScrollView
from textual.strip import Strip
from textual.widgets import RichLog

from gcs.tui.render import (
    FLEET_LAYOUT,
    FleetCell,
    FleetLayout,
    fleet_header_line,
    fleet_layout_for,
    fleet_line,
    layout_width,
)

Runs = Sequence[tuple[str, str]]


def _strip(runs: Runs, base: Style) -> Strip:
    parse = Style.parse
    segments = [Segment(text, base + parse(style) if style else base) for text, style in runs if text]
    return Strip(segments, sum(cell_len(text) for text, _ in runs))


class FleetTable(ScrollView, can_focus=True):
    """The fleet table: a fixed header row and one row per vehicle, a row cursor (↑/↓, click),
    zebra stripes, per-cell health styles from ``render.fleet_cells``. It shows the columns that
    fit its width whole (``render.fleet_layout_for``): narrower, it drops columns, never cuts one."""

    COMPONENT_CLASSES: ClassVar[set[str]] = {
        "fleet-table--header", "fleet-table--cursor", "fleet-table--even-row", "fleet-table--odd-row",
    }
    DEFAULT_CSS = """
    FleetTable {
        background: $surface;
        color: $foreground;
        &:focus {
            background-tint: $foreground 5%;
            & > .fleet-table--cursor {
                background: $block-cursor-background;
                color: $block-cursor-foreground;
                text-style: $block-cursor-text-style;
            }
        }
        &:dark > .fleet-table--even-row { background: $surface-darken-1 40%; }
        & > .fleet-table--header { text-style: bold; background: $panel; color: $foreground; }
        &:ansi > .fleet-table--header { background: ansi_bright_blue; color: ansi_default; }
        & > .fleet-table--even-row { background: $surface-lighten-1 50%; }
        & > .fleet-table--cursor {
            background: $block-cursor-blurred-background;
            color: $block-cursor-blurred-foreground;
            text-style: $block-cursor-blurred-text-style;
        }
    }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("up", "cursor_up", "Up", show=False),
        Binding("down", "cursor_down", "Down", show=False),
        Binding("home", "cursor_first", "First", show=False),
        Binding("end", "cursor_last", "Last", show=False),
        Binding("pageup", "page_up", "Page up", show=False),
        Binding("pagedown", "page_down", "Page down", show=False),
    ]

    class RowHighlighted(Message):
        """The cursor moved to another vehicle (``sysid``)."""

        def __init__(self, table: FleetTable, sysid: int) -> None:
            super().__init__()
            self.table = table
            self.sysid = sysid

        @property
        def control(self) -> FleetTable:
            return self.table

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.row_keys: list[int] = []  # sysids, top to bottom
        self._cells: dict[int, dict[str, FleetCell]] = {}
        self._lines: dict[int, tuple[FleetCell, ...]] = {}
        self._strips: dict[int, Strip] = {}  # row index -> uncropped strip
        self._header: Strip | None = None
        self.cursor_row = 0
        self.columns: FleetLayout = FLEET_LAYOUT
        self._width = layout_width(self.columns)
        self.virtual_size = Size(self._width, 1)

    # data ------------------------------------------------------------------------------------
    @property
    def row_count(self) -> int:
        return len(self.row_keys)

    @property
    def selected(self) -> int | None:
        return self.row_keys[self.cursor_row] if self.row_keys else None

    def get_cell(self, sysid: int, key: str) -> Text:
        text, style = self._cells[sysid][key]
        return Text(text, style=style)

    def row_text(self, index: int) -> str:
        """The row at ``index`` as it reads on screen (the columns shown, unscrolled)."""
        return "".join(text for text, _ in self._lines[self.row_keys[index]])

    def header_text(self) -> str:
        return fleet_header_line(self.columns)

    def cells_of(self, sysid: int) -> dict[str, FleetCell] | None:
        return self._cells.get(sysid)

    def keys_in_view(self, margin: int = 2) -> set[int]:
        """The sysids of the rows on screen (and ``margin`` rows either side), and the cursor's:
        the rows worth computing this frame (the others are brought up to date when scrolled to)."""
        top = round(self.scroll_y)
        lo, hi = max(0, top - margin), min(len(self.row_keys), top + self._visible_rows() + margin)
        keys = set(self.row_keys[lo:hi])
        if self.selected is not None:
            keys.add(self.selected)
        return keys

    @property
    def column_keys(self) -> list[str]:
        return [k for k, _, _ in self.columns]

    def set_columns(self, columns: FleetLayout) -> None:
        if columns == self.columns:
            return
        self.columns = columns
        self._width = layout_width(columns)
        self._lines = {k: fleet_line(c, columns) for k, c in self._cells.items()}
        self._strips.clear()
        self._header = None
        self.virtual_size = Size(self._width, len(self.row_keys) + 1)
        self.refresh()

    def on_resize(self) -> None:
        self.set_columns(fleet_layout_for(self.scrollable_content_region.width))

    def update_rows(self, rows: dict[int, dict[str, FleetCell]]) -> None:
        """Show ``rows`` (sysid -> cells, in display order). Redraws only the rows that changed;
        the cursor stays on the same vehicle when the set of vehicles changes."""
        keys = list(rows)
        if keys != self.row_keys:
            keep = self.selected
            self.row_keys = keys
            self._cells = dict(rows)
            self._lines = {k: fleet_line(c, self.columns) for k, c in rows.items()}
            self._strips.clear()
            self.virtual_size = Size(self._width, len(keys) + 1)
            if keep in keys:
                self.cursor_row = keys.index(keep)
            self.cursor_row = max(0, min(self.cursor_row, len(keys) - 1))
            self.refresh()
            if self.selected is not None and self.selected != keep:
                self.post_message(self.RowHighlighted(self, self.selected))
            return
        for i, key in enumerate(keys):
            cells = rows[key]
            if cells != self._cells[key]:
                self._cells[key] = cells
                line = fleet_line(cells, self.columns)
                if line != self._lines[key]:
                    self._lines[key] = line
                    self._refresh_row(i)

    # cursor ----------------------------------------------------------------------------------
    def move_cursor(self, row: int) -> None:
        if not self.row_keys:
            return
        row = max(0, min(row, len(self.row_keys) - 1))
        if row != self.cursor_row:
            old, self.cursor_row = self.cursor_row, row
            self._refresh_row(old)
            self._refresh_row(row)
            self.post_message(self.RowHighlighted(self, self.row_keys[row]))
        self._scroll_to_cursor()

    def _visible_rows(self) -> int:
        return max(self.scrollable_content_region.height - 1, 1)

    def _scroll_to_cursor(self) -> None:
        top = round(self.scroll_y)
        if self.cursor_row < top:
            self.scroll_to(y=self.cursor_row, animate=False)
        elif self.cursor_row >= top + self._visible_rows():
            self.scroll_to(y=self.cursor_row - self._visible_rows() + 1, animate=False)

    def action_cursor_up(self) -> None:
        self.move_cursor(self.cursor_row - 1)

    def action_cursor_down(self) -> None:
        self.move_cursor(self.cursor_row + 1)

    def action_cursor_first(self) -> None:
        self.move_cursor(0)

    def action_cursor_last(self) -> None:
        self.move_cursor(len(self.row_keys) - 1)

    def action_page_up(self) -> None:
        self.move_cursor(self.cursor_row - self._visible_rows())

    def action_page_down(self) -> None:
        self.move_cursor(self.cursor_row + self._visible_rows())

    def row_at(self, y: int) -> int | None:
        """The row index under content line ``y`` (0 is the header), or None."""
        if y < 1:
            return None
        index = y - 1 + round(self.scroll_y)
        return index if index < len(self.row_keys) else None

    async def _on_click(self, event: events.Click) -> None:
        offset = event.get_content_offset(self)
        if offset is None:
            return
        row = self.row_at(offset.y)
        if row is not None:
            event.stop()
            self.move_cursor(row)

    # rendering -------------------------------------------------------------------------------
    def _refresh_row(self, index: int) -> None:
        self._strips.pop(index, None)
        y = 1 + index - round(self.scroll_y)
        if 1 <= y < self.size.height:
            self.refresh(Region(0, y, self.size.width, 1))

    def notify_style_update(self) -> None:
        super().notify_style_update()
        self._strips.clear()
        self._header = None

    def _row_strip(self, index: int) -> Strip:
        strip = self._strips.get(index)
        if strip is None:
            component = ("fleet-table--cursor" if index == self.cursor_row
                         else "fleet-table--even-row" if index % 2 == 0 else "fleet-table--odd-row")
            base = self.rich_style + self.get_component_rich_style(component, partial=True)
            runs = self._lines[self.row_keys[index]]
            if index == self.cursor_row:
                # keep the health colours readable, but the cursor's background wins
                keep_bg = Style.from_color(bgcolor=base.bgcolor)
                segments = [Segment(t, base + Style.parse(s) + keep_bg if s else base) for t, s in runs]
                strip = Strip(segments, self._width)
            else:
                strip = _strip(runs, base)
            self._strips[index] = strip
        return strip

    def render_line(self, y: int) -> Strip:
        scroll_x = round(self.scroll_x)
        width = self.size.width
        base = self.rich_style
        if y == 0:
            if self._header is None:
                style = base + self.get_component_rich_style("fleet-table--header", partial=True)
                self._header = Strip([Segment(fleet_header_line(self.columns), style)], self._width)
            strip = self._header
        else:
            index = y - 1 + round(self.scroll_y)
            if index >= len(self.row_keys):
                return Strip.blank(width, base)
            strip = self._row_strip(index)
        return strip.crop_extend(scroll_x, scroll_x + width, base)


class LinesView(ScrollView):
    """Lines of styled runs (map, follower list): redraws only the lines that changed, scrolls
    vertically when there are more lines than rows."""

    DEFAULT_CSS = "LinesView { overflow-x: hidden; }"

    def __init__(self, placeholder: str = "", **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.lines: list[Runs] = [((placeholder, "dim"),)] if placeholder else []
        self._strips: dict[int, Strip] = {}

    @property
    def plain(self) -> str:
        return "\n".join("".join(t for t, _ in line) for line in self.lines)

    def line_text(self, y: int) -> str:
        return "".join(t for t, _ in self.lines[y])

    def show(self, lines: Sequence[Runs]) -> None:
        old, lines = self.lines, list(lines)
        if lines == old:
            return
        self.lines = lines
        if len(lines) != len(old):
            self.virtual_size = Size(self.size.width, len(lines))
        width, top, height = self.size.width, round(self.scroll_y), self.size.height
        for y in range(max(len(lines), len(old))):
            if y >= len(lines) or y >= len(old) or lines[y] != old[y]:
                self._strips.pop(y, None)
                if top <= y < top + height:
                    self.refresh(Region(0, y - top, width, 1))

    def notify_style_update(self) -> None:
        super().notify_style_update()
        self._strips.clear()

    def render_line(self, y: int) -> Strip:
        width = self.size.width
        base = self.rich_style
        y += round(self.scroll_y)
        if y >= len(self.lines):
            return Strip.blank(width, base)
        strip = self._strips.get(y)
        if strip is None:
            strip = self._strips[y] = _strip(self.lines[y], base)
        return strip.crop_extend(0, width, base)


class EventLog(RichLog):
    """The log pane: a ``RichLog`` whose growth by a line does not lay the whole screen out again.

    ``Widget.virtual_size`` is a layout reactive: each line written re-arranged and repainted every
    widget on screen (at 100 vehicles, ~20 ms for one event). Here it only repaints the log and its
    scroll bar; when the scroll bar appears (``show_vertical_scrollbar``, a layout reactive) the
    screen is laid out again as before."""

    virtual_size: Reactive[Size] = Reactive(Size(0, 0), repaint=True)

    def watch_virtual_size(self, old: Size, new: Size) -> None:
        self._scroll_update(new)


__all__ = ["FLEET_LAYOUT", "EventLog", "FleetTable", "LinesView"]
