"""Modal screens: confirm an emergency action, ask for a value, help."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label, Static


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
  [b]m[/b]       set the flight mode of the selected vehicle (e.g. GUIDED, LOITER)
  [b]s[/b]       set the formation shape: a name (line, vee, …) or offsets "5,5 -5,-5"
  [b]ctrl+p[/b]  command palette (every action, searchable)
  [b]?[/b]       this help            [b]q[/b]  quit (the ground station keeps flying)

Fleet table status: [green]OK[/green], [yellow]STALE[/yellow] (no state for > 1.5 s),
[bold red]LOST[/bold red] (> 5 s, or the vehicle's link token is gone), [bold white on red]FAILSAFE[/],
LOWBAT, NOGPS, PREARM.
Map: north up, ● vehicles, arrow = leader and its heading, ◦ desired slots.

Press Escape, q or ? to close."""


class HelpScreen(ModalScreen[None]):
    DEFAULT_CSS = """
    HelpScreen { align: center middle; }
    HelpScreen > Static { width: 100; height: auto; border: thick $primary; background: $surface; padding: 1 2; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "close", "Close"), Binding("q", "close", "Close"),
                Binding("question_mark", "close", "Close")]

    def compose(self) -> ComposeResult:
        yield Static(HELP_TEXT, id="help-text")

    def action_close(self) -> None:
        self.dismiss(None)
