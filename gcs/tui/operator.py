"""What the operator can do from the TUI: the keys, the commands they send over the bus, and quitting.

``OperatorApp`` is the ground station app without its screen: the key bindings and their
actions (fleet-wide, or for the selected vehicle; disarm and RTL ask to confirm), the command
palette, and the quit question when vehicles are airborne (what the station says: ``airborne``).
A command goes out with ``await client.send(request)`` in a worker, never blocking the UI; its
reply is logged (to the ``#log`` pane the subclass composes) and notified.
``gcs.tui.app.GroundStationApp`` adds what the operator sees.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterable
from typing import Any, ClassVar, Protocol

from rich.text import Text
from textual.app import App, SystemCommand
from textual.binding import Binding, BindingType
from textual.css.query import NoMatches
from textual.screen import Screen
from textual.widgets import RichLog

from gcs.bus.node import BusSnapshot
from gcs.bus.schema import CommandReply, CommandRequest, SchemaError
from gcs.tui.screens import SHAPE_NAMES_TEXT, AskScreen, ConfirmScreen, HelpScreen, QuitScreen
from gcs.tui.stick import StickScreen
from gcs.tui.watch import QUIT_LAND, QUIT_LEAVE, airborne

logger = logging.getLogger(__name__)


class BusClientLike(Protocol):
    fleet: str

    def snapshot(self) -> BusSnapshot: ...

    async def send(self, request: CommandRequest, timeout_s: float = ...) -> CommandReply: ...


class OperatorApp(App[str | None]):
    """Keys and commands over ``client`` (see the module docstring). ``selected`` is the vehicle
    the per-vehicle keys act on; ``snap`` the latest snapshot (the subclass keeps it)."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("a", "arm_all", "Arm"),
        Binding("t", "takeoff_all", "Takeoff"),
        Binding("f", "start_formation", "Formation"),
        Binding("h", "hold_all", "Hold"),
        Binding("l", "land_all", "Land"),
        Binding("r", "rtl_all", "RTL!"),
        Binding("d", "disarm_all", "Disarm!"),
        Binding("m", "set_mode", "Mode"),
        Binding("s", "set_shape", "Shape"),
        Binding("v", "stick", "Stick"),
        Binding("A", "arm_selected", "Arm sel", show=False),
        Binding("T", "takeoff_selected", "Takeoff sel", show=False),
        Binding("H", "hold_selected", "Hold sel", show=False),
        Binding("L", "land_selected", "Land sel", show=False),
        Binding("R", "rtl_selected", "RTL sel", show=False),
        Binding("D", "disarm_selected", "Disarm sel", show=False),
        Binding("J", "readmit_selected", "Rejoin sel", show=False),
        Binding("question_mark", "help", "Help"),
        Binding("q", "quit", "Quit"),
    ]

    def __init__(self, client: BusClientLike, *, takeoff_alt_m: float = 10.0, command_timeout_s: float = 10.0,
                 endpoint: str = "the fleet bus", remote: bool = False) -> None:
        super().__init__()
        self.client = client
        self.endpoint = endpoint
        self.remote = remote
        self.takeoff_alt_m = takeoff_alt_m
        self.command_timeout_s = command_timeout_s
        self.selected: int | None = None
        self.snap: BusSnapshot | None = None
        self.replies: list[CommandReply] = []

    def log_line(self, text: str, style: str = "") -> None:
        with contextlib.suppress(NoMatches):
            self.query_one("#log", RichLog).write(Text(text, style=style))

    def send(self, request: CommandRequest) -> None:
        """Send without blocking the UI; the reply is logged and notified."""
        self.log_line(f"→ {request.describe()}", "cyan")
        self.run_worker(self._send(request), group="commands")

    async def _send(self, request: CommandRequest) -> CommandReply:
        try:
            reply = await self.client.send(request, self.command_timeout_s)
        except Exception as exc:  # a broken client must not kill the UI: the reply says what failed
            logger.debug("sending %s raised", request.describe(), exc_info=True)
            reply = CommandReply.failure(request, f"{type(exc).__name__}: {exc}")
        self.replies.append(reply)
        if reply.ok:
            self.log_line(f"✓ {request.describe()}: {reply.message or 'ok'}", "green")
            self.notify(f"{request.describe()}: {reply.message or 'ok'}", timeout=3)
        else:
            self.log_line(f"✗ {request.describe()}: {reply.error}", "bold red")
            self.notify(f"{request.describe()} failed: {reply.error}", severity="error", timeout=6)
        return reply

    def _selected_or_warn(self) -> int | None:
        if self.selected is None:
            self.notify("no vehicle selected", severity="warning")
        return self.selected

    def _confirm_then_send(self, request: CommandRequest, question: str) -> None:
        def answered(yes: bool | None) -> None:
            if yes:
                self.send(request)
            else:
                self.log_line(f"cancelled: {request.describe()}", "dim")

        self.push_screen(ConfirmScreen(question), answered)

    def _do(self, verb: str, selected: bool, **fields: Any) -> None:
        sysid = None
        if selected:
            sysid = self._selected_or_warn()
            if sysid is None:
                return
        request = CommandRequest(verb, sysid=sysid, **fields)
        target = "ALL vehicles" if sysid is None else f"vehicle {sysid}"
        if verb == "disarm":
            self._confirm_then_send(request, f"DISARM {target}? In the air this stops the motors.")
        elif verb == "rtl":
            self._confirm_then_send(request, f"Return to launch: {target}?")
        else:
            self.send(request)

    def action_arm_all(self) -> None:
        self._do("arm", False)

    def action_arm_selected(self) -> None:
        self._do("arm", True)

    def action_takeoff_all(self) -> None:
        self._do("takeoff", False, alt_m=self.takeoff_alt_m)

    def action_takeoff_selected(self) -> None:
        self._do("takeoff", True, alt_m=self.takeoff_alt_m)

    def action_start_formation(self) -> None:
        self._do("start_formation", False)

    def action_hold_all(self) -> None:
        self._do("hold", False)

    def action_hold_selected(self) -> None:
        self._do("hold", True)

    def action_land_all(self) -> None:
        self._do("land", False)

    def action_land_selected(self) -> None:
        self._do("land", True)

    def action_stick(self) -> None:
        """The virtual stick: keys fly the leader until Escape (``gcs.tui.stick``)."""
        self.log_line("virtual stick: W/S A/D Q/E R/F (arrows too) fly the leader; Esc ends", "cyan")
        self.push_screen(StickScreen(self.nudge))

    def nudge(self, request: CommandRequest) -> None:
        """One stick nudge: sent without a log line each (a held key repeats them); a refusal is said."""
        async def send() -> None:
            try:
                reply = await self.client.send(request, self.command_timeout_s)
            except Exception as exc:  # a broken client must not kill the UI
                reply = CommandReply.failure(request, f"{type(exc).__name__}: {exc}")
            self.replies.append(reply)
            if not reply.ok:
                self.notify(f"stick: {reply.error}", severity="error", timeout=4)
        self.run_worker(send(), group="stick")

    def action_readmit_selected(self) -> None:
        self._do("readmit", True)

    def action_rtl_all(self) -> None:
        self._do("rtl", False)

    def action_rtl_selected(self) -> None:
        self._do("rtl", True)

    def action_disarm_all(self) -> None:
        self._do("disarm", False)

    def action_disarm_selected(self) -> None:
        self._do("disarm", True)

    def action_set_mode(self) -> None:
        sysid = self._selected_or_warn()
        if sysid is None:
            return
        current = self.snap.vehicles[sysid].mode if self.snap and sysid in self.snap.vehicles else ""

        def got(mode: str | None) -> None:
            if mode:
                self.send(CommandRequest("set_mode", sysid=sysid, mode=mode.upper()))

        self.push_screen(AskScreen(f"Flight mode for vehicle {sysid}:", "GUIDED, LOITER, BRAKE, LAND…", current), got)

    def action_set_shape(self) -> None:
        def got(answer: str | None) -> None:
            if not answer:
                return
            try:
                request = parse_shape_answer(answer)
            except (ValueError, SchemaError) as exc:
                self.notify(f"bad shape: {exc}", severity="error")
                return
            self.send(request)

        self.push_screen(AskScreen(f"Formation shape: {SHAPE_NAMES_TEXT}, or offsets x,y per follower",
                                   "v   or   5,5 -5,-5"), got)

    def action_help(self) -> None:
        self.push_screen(HelpScreen())

    async def action_quit(self) -> None:
        """Quit; with vehicles airborne ask first: land and quit, leave them flying, or cancel."""
        up = airborne(self.snap)
        if not up:
            self.exit(None)
            return
        if isinstance(self.screen, QuitScreen):
            return
        hint = (f"leave: the ground station at {self.endpoint} keeps flying them" if self.remote
                else "leave: this ground station exits; the vehicles (and spawned vehicle_sim processes) keep running")

        def answered(answer: str | None) -> None:
            if answer in (QUIT_LAND, QUIT_LEAVE):
                self.exit(answer)
            else:
                self.log_line("quit cancelled", "dim")

        self.push_screen(QuitScreen(up, hint), answered)

    # command palette -------------------------------------------------------------------------
    def get_system_commands(self, screen: Screen[Any]) -> Iterable[SystemCommand]:
        yield from super().get_system_commands(screen)
        yield SystemCommand("Arm all", "Arm every vehicle", self.action_arm_all)
        yield SystemCommand("Arm selected", "Arm the selected vehicle", self.action_arm_selected)
        yield SystemCommand("Take off all", f"Take off to {self.takeoff_alt_m:g} m", self.action_takeoff_all)
        yield SystemCommand("Take off selected", "Take off the selected vehicle", self.action_takeoff_selected)
        yield SystemCommand("Start formation", "Start the formation mission phase", self.action_start_formation)
        yield SystemCommand("Hold all", "Every vehicle holds position", self.action_hold_all)
        yield SystemCommand("Hold selected", "The selected vehicle holds position", self.action_hold_selected)
        yield SystemCommand("Land all", "Land every vehicle", self.action_land_all)
        yield SystemCommand("Land selected", "Land the selected vehicle", self.action_land_selected)
        yield SystemCommand("RTL all", "Return every vehicle to launch (confirm)", self.action_rtl_all)
        yield SystemCommand("RTL selected", "Return the selected vehicle to launch (confirm)", self.action_rtl_selected)
        yield SystemCommand("Disarm all", "Disarm every vehicle (confirm)", self.action_disarm_all)
        yield SystemCommand("Disarm selected", "Disarm the selected vehicle (confirm)", self.action_disarm_selected)
        yield SystemCommand("Rejoin selected", "Take the selected vehicle (dropped from the formation, flying) back in",
                            self.action_readmit_selected)
        yield SystemCommand("Set mode", "Set the flight mode of the selected vehicle", self.action_set_mode)
        yield SystemCommand("Virtual stick", "Fly the leader by hand (W/S A/D Q/E R/F, Esc ends)", self.action_stick)
        yield SystemCommand("Set shape", "Change the formation shape or offsets", self.action_set_shape)
        yield SystemCommand("Help", "Keys and symbols", self.action_help)


def parse_shape_answer(answer: str) -> CommandRequest:
    """``vee`` -> shape; ``5,5 -5,-5`` -> offsets [(5, 5), (-5, -5)]."""
    answer = answer.strip()
    if any(ch.isdigit() for ch in answer) and "," in answer:
        offsets = []
        for pair in answer.replace(";", " ").split():
            x, y = pair.split(",")
            offsets.append((float(x), float(y)))
        return CommandRequest("set_shape", offsets=offsets)
    return CommandRequest("set_shape", shape=answer)

