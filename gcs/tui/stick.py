"""The virtual stick: while this screen is up, keys fly the leader (``nudge`` commands on the bus).

W / S or the up / down arrows: forward, back; A / D or left / right: left, right; Q / E: yaw left,
right; R / F: up, down; Escape or V: done. Each key press (and each repeat while it is held) sends
one ``nudge``; the station holds a nudge half a second, so letting go of the key lets go of the
leader and the formation's trajectory resumes from where the leader is. Only a leader the station
commands is nudged: one that flies itself is refused (the reply says so).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

from textual import events
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Label

from gcs.bus.schema import CommandRequest

SPEED_M_S = 2.0       # a key's horizontal speed
CLIMB_M_S = 1.0       # R / F
YAW_DEG_S = 30.0      # Q / E

# key -> (forward, right, up, yaw) in units of the speeds above
STICK_KEYS: dict[str, tuple[float, float, float, float]] = {
    "w": (1, 0, 0, 0), "up": (1, 0, 0, 0),
    "s": (-1, 0, 0, 0), "down": (-1, 0, 0, 0),
    "a": (0, -1, 0, 0), "left": (0, -1, 0, 0),
    "d": (0, 1, 0, 0), "right": (0, 1, 0, 0),
    "q": (0, 0, 0, -1), "e": (0, 0, 0, 1),
    "r": (0, 0, 1, 0), "f": (0, 0, -1, 0),
}
HELP = ("VIRTUAL STICK: the leader flies by hand\n"
        "W/S ↑/↓ forward, back   A/D ←/→ left, right   Q/E yaw   R/F up, down   Esc or V: done")


def stick_request(key: str, source: str = "tui") -> CommandRequest | None:
    """The ``nudge`` a key asks for (None: not a stick key)."""
    unit = STICK_KEYS.get(key)
    if unit is None:
        return None
    fwd, right, up, yaw = unit
    return CommandRequest("nudge", stick=(fwd * SPEED_M_S, right * SPEED_M_S, up * CLIMB_M_S, yaw * YAW_DEG_S),
                          source=source)


class StickScreen(ModalScreen[None]):
    """Keys become nudges (``send``); Escape or V closes it."""

    DEFAULT_CSS = """
    StickScreen { align: center bottom; background: $background 0%; }
    StickScreen > Vertical { width: 96; max-width: 98%; height: auto; border: thick $accent; background: $surface;
                             padding: 0 1; margin-bottom: 2; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "done", "Done"), Binding("v", "done", "Done")]

    def __init__(self, send: Callable[[CommandRequest], None]) -> None:
        super().__init__()
        self.send = send
        self.sent = 0

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(HELP, id="stick-help")

    def on_key(self, event: events.Key) -> None:
        request = stick_request(event.key)
        if request is None:
            return
        event.stop()
        self.sent += 1
        self.send(request)

    def action_done(self) -> None:
        self.dismiss(None)
