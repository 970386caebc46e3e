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

from dataclasses import dataclass

from formation.mission import Mission, MissionResult
from formation.mission.effects import Failure, FailureKind

QUIT_LAND = "land"  # the TUI's "land and quit" (App.exit("land")); also the default with anything airborne
QUIT_LEAVE = "leave"  # the TUI's "quit and leave them flying" (App.exit("leave"))
QUIT_MARGIN_S = 10.0  # sim seconds past the land timeout before a landing quit gives up waiting


def _interrupted(ok: bool, reason: str, flag: bool) -> MissionResult:
    return MissionResult(ok, Failure(FailureKind.INTERRUPTED, data={"reason": reason}), interrupted=flag)


@dataclass
class Quit:
    how: str | None = None  # QUIT_LAND or QUIT_LEAVE once the station is asked to stop
    reason: str = ""
    started_s: float = 0.0
    signals: int = 0  # SIGINT/SIGTERM/SIGHUP received

    def ask(self, how: str | None, reason: str, now_s: float) -> bool:
        """Ask to stop (``None`` is ``"land"``); False if that changes nothing (asked already, or
        asked to land after being asked to leave)."""
        how = QUIT_LAND if how is None else how
        if how not in (QUIT_LAND, QUIT_LEAVE):
            raise ValueError(f"unknown quit {how!r}: {QUIT_LAND!r} or {QUIT_LEAVE!r}")
        if self.how == QUIT_LEAVE or self.how == how:
            return False
        self.how, self.reason, self.started_s = how, reason, now_s
        return True

    @property
    def leaving_by_signal(self) -> bool:
        """A second signal: leave, after a moment for the first one's LAND commands."""
        return self.how == QUIT_LEAVE and self.signals > 1

    def outcome(self, now_s: float, up: list[int], mission: Mission, *, operator: bool) -> MissionResult | None:
        """The run's result now, with ``up`` the vehicles still airborne; None to keep running."""
        if self.how is None:
            return None
        if self.how == QUIT_LEAVE:
            what = f"{len(up)} vehicle{'s' if len(up) != 1 else ''} left in the air" if up else "nothing airborne"
            if self.signals > 1:
                return _interrupted(False, f"interrupted before the landing finished ({what})", True)
            return _interrupted(True, f"operator quit in phase {mission.phase.value} ({what})", False)
        if not operator:
            return None  # the automatic mission lands and finishes by itself (bounded by its land timeout)
        phase = mission.phase.value
        if not up:
            landed = ": the fleet landed first" if mission.interrupted else ""
            return _interrupted(True, f"{self.reason} in phase {phase}{landed}", self.signals > 0)
        waited = now_s - self.started_s
        if waited > mission.plan.land_timeout_s + QUIT_MARGIN_S:
            names = ", ".join(str(s) for s in up)
            return _interrupted(False, f"{self.reason}: vehicle(s) {names} still airborne after {waited:.0f} s "
                                       "of landing", False)
        return None


def left_flying_lines(left: dict[int, tuple[int, int]], listen_addr: tuple[str, int] | None, *, config_source: str,
                      speedup: float, autopilot: str, told_to_land: bool) -> list[str]:
    """What to tell the operator about spawned vehicles left running in the air (``left``: sysid ->
    (pid, UDP port)) at the station's exit: where they are, what they do, how to take them over."""
    if not left:
        return []
    host, port = listen_addr or ("127.0.0.1", 14550)
    listen = f"udpin:{host}:{port}"
    mav_host = "127.0.0.1" if host in ("0.0.0.0", "") else host
    where = "[gcs] left running in the air (never killed while flying): " + ", ".join(
        f"vehicle {s} (vehicle_sim pid {pid}, UDP 127.0.0.1:{vport})" for s, (pid, vport) in sorted(left.items()))
    again = ("" if config_source.startswith("<") else f" --config {config_source}") + (
        f" --speedup {speedup:g}" if speedup != 1.0 else "")
    if told_to_land:
        doing = "were told to land and land by themselves"
    elif autopilot == "px4":
        doing = ("hold (AUTO.LOITER; in OFFBOARD without setpoints for COM_OF_LOSS_T they fail safe: "
                 "NAV_RCL_ACT, Return by default)")
    else:
        doing = "hover in GUIDED (zero velocity after GUID_TIMEOUT; no GCS failsafe unless FS_GCS_ENABLE is set)"
    return [where, f"[gcs] they keep sending telemetry to UDP {mav_host}:{port} and {doing}; "
                   f"take them over with 'gcs --listen {listen}{again}' (the TUI: select each, L lands it) or "
                   f"'mavproxy.py --master=udpin:{mav_host}:{port}' (then 'mode LAND'); "
                   f"stop them with 'kill {' '.join(str(pid) for pid, _ in left.values())}'"]


__all__ = ["QUIT_LAND", "QUIT_LEAVE", "QUIT_MARGIN_S", "Quit", "left_flying_lines"]
