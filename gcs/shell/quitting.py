"""How a ground station run ends when it is asked to stop: the quit request and its outcome.

Quitting never kills a spawned vehicle in the air. ``"land"`` (``QUIT_LAND``) lands the fleet
and ends once every heard vehicle is down, bounded by the land timeout and ``QUIT_MARGIN_S``;
``"leave"`` (``QUIT_LEAVE``) ends at once without commanding anything. The first signal lands,
a second one leaves. ``Quit`` holds what was asked (how, why, when, how many signals) and says
what the run's result is now (``outcome``), or None while the landing goes on. Times are the
station's sim seconds. ``left_flying_lines`` says what was left running in the air and how to
take it over.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from formation.mission import Interrupt, Mission, MissionResult
from formation.mission.effects import Failure, FailureKind
from formation.mission.failures import Quit as QuitData

QUIT_LAND = "land"  # the TUI's "land and quit" (App.exit("land")); also the default with anything airborne
QUIT_LEAVE = "leave"  # the TUI's "quit and leave them flying" (App.exit("leave"))
QUIT_MARGIN_S = 10.0  # sim seconds past the land timeout before a landing quit gives up waiting


@dataclass
class Quit:
    how: str | None = None  # QUIT_LAND or QUIT_LEAVE once the station is asked to stop
    why: Interrupt = field(default_factory=Interrupt)  # the operator's quit, a signal, the TUI stopping
    started_s: float = 0.0
    signals: int = 0  # SIGINT/SIGTERM/SIGHUP received

    def ask(self, how: str | None, why: Interrupt, now_s: float) -> bool:
        """Ask to stop (``None`` is ``"land"``); False if that changes nothing (asked already, or
        asked to land after being asked to leave)."""
        how = QUIT_LAND if how is None else how
        if how not in (QUIT_LAND, QUIT_LEAVE):
            raise ValueError(f"unknown quit {how!r}: {QUIT_LAND!r} or {QUIT_LEAVE!r}")
        if self.how == QUIT_LEAVE or self.how == how:
            return False
        self.how, self.why, self.started_s = how, why, now_s
        return True

    def _result(self, ok: bool, mission: Mission, flag: bool, *, leave: bool = False, by_signal: bool = False,
                airborne: Sequence[int] = (), landed_first: bool = False,
                waited_s: float | None = None) -> MissionResult:
        """``FailureKind.QUIT``: how the stop ended the run (``text`` words it)."""
        data = QuitData(self.why.cause, self.why.signal, mission.phase, leave, by_signal, tuple(airborne),
                        landed_first, waited_s)
        return MissionResult(ok, Failure(FailureKind.QUIT, None, data), interrupted=flag)

    @property
    def leaving_by_signal(self) -> bool:
        """A second signal: leave, after a moment for the first one's LAND commands."""
        return self.how == QUIT_LEAVE and self.signals > 1

    def outcome(self, now_s: float, up: list[int], mission: Mission, *, operator: bool) -> MissionResult | None:
        """The run's result now, with ``up`` the vehicles still airborne; None to keep running."""
        if self.how is None:
            return None
        if self.how == QUIT_LEAVE:
            by_signal = self.signals > 1
            return self._result(not by_signal, mission, by_signal, leave=True, by_signal=by_signal, airborne=up)
        if not operator:
            return None  # the automatic mission lands and finishes by itself (bounded by its land timeout)
        if not up:
            return self._result(True, mission, self.signals > 0, landed_first=mission.interrupted)
        waited = now_s - self.started_s
        if waited > mission.plan.land_timeout_s + QUIT_MARGIN_S:
            return self._result(False, mission, False, airborne=up, waited_s=waited)
        return None


FEW = 8  # up to this many vehicles left running are named one by one (pid, port); more by sysid


def _sysid_ranges(sysids: Sequence[int]) -> str:
    """``1-5, 7, 9-12``."""
    out: list[tuple[int, int]] = []
    for s in sorted(sysids):
        if out and out[-1][1] == s - 1:
            out[-1] = (out[-1][0], s)
        else:
            out.append((s, s))
    return ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in out)


def _on_their_own(autopilot: str, params: Mapping[str, float]) -> str:
    """What a vehicle left running does once this gcs is silent, by its (effective) parameters."""
    if autopilot == "px4":
        dll = int(params.get("NAV_DLL_ACT", 0))
        if dll:
            return (f"hold (AUTO.LOITER), and NAV_DLL_ACT {dll} (3: Land) COM_DL_LOSS_T "
                    f"({params.get('COM_DL_LOSS_T', 10):g} s) after this gcs went silent")
        return ("hold (AUTO.LOITER; in OFFBOARD without setpoints for COM_OF_LOSS_T they fail safe: "
                "NAV_RCL_ACT, Return by default; no GCS failsafe: NAV_DLL_ACT 0)")
    fs = int(params.get("FS_GCS_ENABLE", 0))
    if fs:
        action = "land" if fs in (4, 5) else "return (RTL)"
        return (f"{action} by themselves FS_GCS_TIMEOUT ({params.get('FS_GCS_TIMEOUT', 5):g} s) after this gcs "
                f"went silent (their GCS failsafe, FS_GCS_ENABLE {fs})")
    return "hover in GUIDED (zero velocity after GUID_TIMEOUT; no GCS failsafe: FS_GCS_ENABLE 0)"


def left_flying_lines(left: dict[int, tuple[int, int]], listen_addr: tuple[str, int] | None, *, config_source: str,
                      speedup: float, autopilot: str, told_to_land: bool,
                      params: Mapping[str, float] | None = None) -> list[str]:
    """What to tell the operator about spawned vehicles left running in the air (``left``: sysid ->
    (pid, UDP port)) at the station's exit: how many, which, what they do on their own (by their
    ``params``: the GCS failsafe), how to take them over or stop them."""
    if not left:
        return []
    host, port = listen_addr or ("127.0.0.1", 14550)
    listen = f"udpin:{host}:{port}"
    mav_host = "127.0.0.1" if host in ("0.0.0.0", "") else host
    n = len(left)
    which = (", ".join(f"vehicle {s} (vehicle_sim pid {pid}, UDP 127.0.0.1:{vport})"
                       for s, (pid, vport) in sorted(left.items())) if n <= FEW
             else f"sysids {_sysid_ranges(list(left))}")
    where = (f"[gcs] {n} spawned vehicle{'s' if n > 1 else ''} still running, left in the air "
             f"(never killed while flying): {which}")
    again = ("" if config_source.startswith("<") else f" --config {config_source}") + (
        f" --speedup {speedup:g}" if speedup != 1.0 else "")
    doing = ("were told to land and land by themselves" if told_to_land
             else _on_their_own(autopilot, params or {}))
    return [where, f"[gcs] they keep sending telemetry to UDP {mav_host}:{port} and {doing}; "
                   f"take them over with 'gcs --listen {listen}{again}' (the TUI: select each, L lands it) or "
                   f"'mavproxy.py --master=udpin:{mav_host}:{port}' (then 'mode LAND'); "
                   f"stop them with 'kill {' '.join(str(pid) for pid, _ in left.values())}'"]


__all__ = ["QUIT_LAND", "QUIT_LEAVE", "QUIT_MARGIN_S", "Quit", "left_flying_lines"]
