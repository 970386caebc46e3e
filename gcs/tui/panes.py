"""The panes that draw the formation: the top-down map and the follower list with sparklines.

Each renders from a snapshot it is given (data down); only the lines that changed are redrawn
(``LinesView``).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from gcs.bus.node import BusSnapshot
from gcs.bus.schema import FormationStatus
from gcs.tui.render import follower_panel_line, map_lines
from gcs.tui.widgets import LinesView

SPARK_POINTS = 60


class FormationMap(LinesView):
    """Top-down map of the formation from the latest snapshot; only changed lines are redrawn."""

    DEFAULT_CSS = "FormationMap { height: 1fr; overflow: hidden hidden; }"  # sized to fit: never scrolls

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("waiting for the ground station…", **kwargs)
        self.snap: BusSnapshot | None = None
        self.waiting_text = ""  # no station: what the map says instead of a map

    def show_snapshot(self, snap: BusSnapshot) -> None:
        self.snap = snap
        if self.waiting_text and not snap.vehicles:
            rows = max(self.size.height, 1)
            self.show([(("", ""),)] * ((rows - 1) // 2) + [((self.waiting_text.center(self.size.width), "bold"),)])
            return
        self.show(map_lines(snap, self.size.width, self.size.height))

    def on_resize(self) -> None:
        if self.snap is not None:
            self.show_snapshot(self.snap)


class FollowerPanel(LinesView):
    """One line per follower: its errors and a sparkline of its position error (last
    ``SPARK_POINTS`` formation samples)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.sysids: list[int] = []
        self.history: dict[int, deque[float]] = {}
        self._width = -1
        self._drawn: list[int] = []  # the followers of the lines shown, in order

    def show_status(self, status: FormationStatus, new_sample: bool, *, draw: bool = True) -> None:
        """Add the new sample to each follower's history; redraw the lines (if ``draw``)."""
        self.sysids = sysids = [f.sysid for f in status.followers]
        for f in status.followers:
            history = self.history.setdefault(f.sysid, deque(maxlen=SPARK_POINTS))
            err = math.hypot(f.ex_m, f.ey_m)
            if new_sample and math.isfinite(err):  # NaN: no error yet (not in formation)
                history.append(err)
        if not draw:
            return
        width = self.scrollable_content_region.width
        old = self.lines
        if sysids != self._drawn or width != self._width:
            self._width, self._drawn = width, sysids
            self.show([follower_panel_line(f, self.history[f.sysid], width) for f in status.followers])
            return
        # Only the lines on screen (and a couple either side) are drawn again: 99 followers' lines
        # and sparklines each frame were a third of the TUI's CPU.
        top = round(self.scroll_y)
        lo, hi = top - 2, top + self.scrollable_content_region.height + 2
        self.show([follower_panel_line(f, self.history[f.sysid], width) if lo <= i < hi else old[i]
                   for i, f in enumerate(status.followers)])

    def follower_text(self, sysid: int) -> str:
        """The line of follower ``sysid`` as it reads on screen."""
        return self.line_text(self.sysids.index(sysid))

