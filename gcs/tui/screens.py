"""Modal screens: confirm an emergency action, ask for a value, help."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label, Static

from gcs.tui.watch import QUIT_LAND, QUIT_LEAVE

# The shape names the station takes (formation.shapes' vocabulary, which the TUI may not import:
# it reaches the station only through the bus). A test checks they agree.
SHAPE_NAMES_TEXT = "paper, v (vee), line_abreast (line), column (file), diamond"


class ConfirmScreen(ModalScreen[bool]):
    """Yes/No for an emergency action. ``y`` / Enter on Yes confirms; ``n`` / Escape cancels."""

    DEFAULT_CSS = """
    ConfirmScreen { align: center middle; }
    ConfirmScreen > Vertical { width: 64; height: auto; border: thick $error; background: $surface; padding: 1 2; }
    ConfirmScreen #question { width: 100%; content-align: center middle; text-style: bold; }
    ConfirmScreen Horizontal { height: auto; align: center middle; margin-top: 1; }
    ConfirmScreen Button { margin: 0 2; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("y", "answer(True)", "Yes"), Binding("n", "answer(False)", "No"),
                Binding("escape", "answer(False)", "Cancel")]

    def __init__(self, question: str) -> None:
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(self.question, id="question")
            with Horizontal():
                yield Button("Yes (y)", variant="error", id="yes")
                yield Button("No (n)", variant="primary", id="no")

    def on_mount(self) -> None:
        self.query_one("#no", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


class QuitScreen(ModalScreen[str | None]):
    """Quitting with vehicles in the air: ``l`` land and quit (``"land"``), ``f`` quit and leave
    them flying (``"leave"``), ``c`` / Escape cancel (``None``). Cancel has the focus."""

    DEFAULT_CSS = """
    QuitScreen { align: center middle; }
    QuitScreen > Vertical { width: 80; max-width: 96%; height: auto; border: thick $warning; background: $surface;
                            padding: 1 2; }
    QuitScreen #question { width: 100%; text-style: bold; }
    QuitScreen #hint { width: 100%; color: $text-muted; margin-top: 1; }
    QuitScreen Horizontal { height: auto; align: center middle; margin-top: 1; }
    QuitScreen Button { margin: 0 1; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("l", "answer('land')", "Land and quit"),
                                             Binding("f", "answer('leave')", "Leave them flying"),
                                             Binding("c", "answer(None)", "Cancel"),
                                             Binding("escape", "answer(None)", "Cancel")]

    def __init__(self, airborne: list[int], leave_hint: str = "") -> None:
        super().__init__()
        self.airborne = list(airborne)
        self.leave_hint = leave_hint

    @property
    def question(self) -> str:
        n = len(self.airborne)
        ids = ", ".join(map(str, self.airborne))
        what = f"{n} vehicle{'s' if n != 1 else ''} airborne ({ids})"
        return f"{what}: land and quit / quit and leave them flying / cancel"

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(self.question, id="question")
            if self.leave_hint:
                yield Label(self.leave_hint, id="hint")
            with Horizontal():
                yield Button("Land and quit (l)", variant="warning", id="land")
                yield Button("Quit, leave them flying (f)", variant="error", id="leave")
                yield Button("Cancel (c)", variant="primary", id="cancel")

    def on_mount(self) -> None:
        self.query_one("#cancel", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss({"land": QUIT_LAND, "leave": QUIT_LEAVE}.get(event.button.id or ""))

    def action_answer(self, answer: str | None) -> None:
        self.dismiss(answer)


class AskScreen(ModalScreen[str | None]):
    """One line of input (flight mode, shape). Enter submits, Escape cancels."""

    DEFAULT_CSS = """
    AskScreen { align: center middle; }
    AskScreen > Vertical { width: 70; height: auto; border: thick $accent; background: $surface; padding: 1 2; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, prompt: str, placeholder: str = "", value: str = "") -> None:
        super().__init__()
        self.prompt, self.placeholder, self.value = prompt, placeholder, value

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(self.prompt)
            yield Input(value=self.value, placeholder=self.placeholder, id="answer")

    def on_mount(self) -> None:
        self.query_one(Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.dismiss(event.value.strip() or None)

    def action_cancel(self) -> None:
        self.dismiss(None)


HELP_TEXT = """\
[b]skein ground station — keys[/b]

Lower-case keys act on the [b]whole fleet[/b]; Shift acts on the [b]selected vehicle[/b] only
(select with ↑/↓ or a mouse click in the fleet table).

  [b]a[/b] / [b]A[/b]   arm                     [b]t[/b] / [b]T[/b]   take off (to the takeoff altitude)
  [b]f[/b]       start the formation        [b]h[/b] / [b]H[/b]   hold position (brake / loiter)
  [b]l[/b] / [b]L[/b]   land                    [b]r[/b] / [b]R[/b]   return to launch  [red](asks to confirm)[/red]
  [b]d[/b] / [b]D[/b]   disarm  [red](asks to confirm; in the air this stops the motors)[/red]
  [b]J[/b]       rejoin: take the selected vehicle, dropped from the formation and flying, back in
  [b]m[/b]       set the flight mode of the selected vehicle (e.g. GUIDED, LOITER)
  [b]s[/b]       set the formation shape: {shapes}
          or offsets "5,5 -5,-5" (x forward, y right, m, one pair per follower)
  [b]v[/b]       virtual stick: W/S A/D (or the arrows) Q/E R/F fly the leader, the formation follows;
          let go and the trajectory resumes from where the leader is; Esc ends it
  [b]ctrl+p[/b]  command palette (every action, searchable)
  [b]?[/b]       this help

  [b]q[/b]       quit. Nothing airborne: it just quits. Vehicles airborne: it asks first —
          [b]land and quit[/b] (lands them, quits when they are down), [b]quit and leave them flying[/b]
          (the vehicles keep running), or [b]cancel[/b].
          [b]gcs tui --connect[/b]: quitting never commands the fleet unless you choose land and
          quit (then it sends the fleet-wide land and waits for the station's reply).

Fleet table status: [green]OK[/green], [yellow]STALE[/yellow] (no state for > 1.5 s),
[bold red]LOST[/bold red] (> 5 s, or the vehicle's link token is gone), [bold white on red]FAILSAFE[/],
LOWBAT, NOGPS, PREARM.
Map: north up, ● vehicles, arrow = leader and its heading, ◦ desired slots.
Formation: RMS since start (from formation start, form-up included) and RMS settled
(after settle_s, as metrics.json's rms_m). Armed on the ground, the vehicles disarm by
themselves after DISARM_DELAY (10 s): the countdown shows above the status line.

Press Escape, q or ? to close."""


def help_text() -> str:
    return HELP_TEXT.replace("{shapes}", SHAPE_NAMES_TEXT)


class HelpScreen(ModalScreen[None]):
    DEFAULT_CSS = """
    HelpScreen { align: center middle; }
    HelpScreen > Static { width: 100; max-width: 100%; height: auto; max-height: 100%; border: thick $primary;
                          background: $surface; padding: 0 1; overflow-y: auto; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "close", "Close"), Binding("q", "close", "Close"),
                Binding("question_mark", "close", "Close")]

    def compose(self) -> ComposeResult:
        yield Static(help_text(), id="help-text")

    def action_close(self) -> None:
        self.dismiss(None)
