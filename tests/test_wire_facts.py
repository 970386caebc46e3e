"""Facts each side keeps in its own words, checked against their source. The two sides' mode tables
against the autopilots' own numbers, read from the project's reference
(shared/reference/mavlink-autopilots.md: §1.5 ArduCopter's ``mode.h``, §3 PX4's
``px4_custom_mode.h`` with the custom_mode values measured for the modes the mission uses).

The gcs (gcs.mavlink.adapters) and the simulator (vehicle_sim.modes, vehicle_sim.px4.modes) keep
their own tables on purpose, so that the simulator cannot hide a gcs mistake; each is checked here
against the reference instead of against the other. The custom_mode encoding itself is one shared
function (mavwire.px4mode).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from gcs.mavlink.adapters import CopterMode, PX4Adapter, Px4AutoSubMode, Px4MainMode, Px4Mode
from mavwire import px4mode
from vehicle_sim.modes import Mode
from vehicle_sim.px4 import modes as sim_px4

REFERENCE = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "mavlink-autopilots.md"


def _reference() -> list[str]:
    if not REFERENCE.exists():
        pytest.skip(f"no reference beside the repository ({REFERENCE})")
    return REFERENCE.read_text().replace("**", "").splitlines()


def _line(lines: list[str], start: str) -> str:
    found = [line for line in lines if line.lstrip().startswith(start)]
    assert len(found) == 1, (start, found)
    return found[0]


def _named(line: str) -> dict[str, int]:
    """``NAME 3`` pairs of one reference line (a digit in the name, as EXTERNAL1–8, is no name)."""
    return {name: int(n) for name, n in re.findall(r"\b([A-Z][A-Z_]+) (\d+)\b", line)}


def _custom_values(line: str) -> dict[str, int]:
    """``NAME 3 (= 196608`` : the custom_mode value the reference gives for that mode."""
    return {name: int(v) for name, v in re.findall(r"\b([A-Z][A-Z_]+) \d+ \(= (\d+)", line)}


def _copter() -> dict[str, int]:
    lines = _reference()
    at = lines.index(next(line for line in lines if line.startswith("### 1.5 Mode numbers")))
    table = next(line for line in lines[at:] if line.startswith("STABILIZE="))
    return {name: int(n) for name, n in re.findall(r"\b([A-Z_]+)=(\d+)", table)}


def _agrees(table: type, reference: dict[str, int]) -> None:
    ours = {m.name: int(m.value) for m in table}
    assert ours, table
    assert {name: reference.get(name) for name in ours} == ours, table.__qualname__


def test_arducopter_mode_numbers_of_both_sides_are_the_reference():
    reference = _copter()
    assert len(reference) >= 20   # the line was read
    _agrees(CopterMode, reference)   # the gcs decodes every number ArduCopter sends
    assert set(CopterMode.__members__) == set(reference)
    _agrees(Mode, reference)         # the simulator implements some


def test_px4_main_and_sub_modes_of_both_sides_are_the_reference():
    lines = _reference()
    mains = _named(_line(lines, "- Main modes:"))
    subs = _named(_line(lines, "- AUTO sub modes:"))
    assert {"POSCTL", "OFFBOARD", "AUTO"} <= set(mains) and {"TAKEOFF", "LOITER", "LAND", "RTL"} <= set(subs)
    _agrees(Px4MainMode, mains)
    assert set(Px4MainMode.__members__) == set(mains)   # the gcs names every main mode PX4 can report
    _agrees(Px4AutoSubMode, subs)
    _agrees(sim_px4.Main, mains)
    _agrees(sim_px4.AutoSub, subs)
    posctl = {name: int(n) for n, name in re.findall(r"(\d+) ([A-Z]+)", _line(lines, "- POSCTL sub modes:"))}
    assert posctl["SLOW"] == sim_px4.POSCTL_SLOW


def test_px4_custom_mode_values_are_the_measured_ones():
    lines = _reference()
    mains = _custom_values(_line(lines, "- Main modes:"))
    subs = _custom_values(_line(lines, "- AUTO sub modes:"))
    assert {"POSCTL", "OFFBOARD"} <= set(mains) and {"TAKEOFF", "LAND"} <= set(subs)
    expected = {(Px4MainMode[name], 0): value for name, value in mains.items()}
    expected |= {(Px4MainMode.AUTO, Px4AutoSubMode[name]): value for name, value in subs.items()}
    nav = {(sim_px4.Main.POSCTL, 0): sim_px4.Nav.POSCTL, (sim_px4.Main.OFFBOARD, 0): sim_px4.Nav.OFFBOARD,
           (sim_px4.Main.AUTO, sim_px4.AutoSub.TAKEOFF): sim_px4.Nav.AUTO_TAKEOFF,
           (sim_px4.Main.AUTO, sim_px4.AutoSub.LOITER): sim_px4.Nav.AUTO_LOITER,
           (sim_px4.Main.AUTO, sim_px4.AutoSub.MISSION): sim_px4.Nav.AUTO_MISSION,
           (sim_px4.Main.AUTO, sim_px4.AutoSub.RTL): sim_px4.Nav.AUTO_RTL,
           (sim_px4.Main.AUTO, sim_px4.AutoSub.LAND): sim_px4.Nav.AUTO_LAND}
    for (main, sub), value in expected.items():
        assert px4mode.custom_mode(main, sub) == value
        assert px4mode.main_sub(value) == (main, sub)
        gcs = Px4Mode(main, sub)
        assert gcs.custom_mode == value and Px4Mode.from_custom_mode(value) == gcs
        assert PX4Adapter().mode_name(value) == gcs.name
        assert sim_px4.custom_mode(nav[(main, sub)]) == value   # what the simulator's HEARTBEAT says


def test_retryable_results_are_mavlinks_temporarily_rejected_and_failed():
    """The mission's autopilot-neutral copy of the two MAV_RESULT codes both shells mark retryable."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from formation.mission.events import RETRYABLE_RESULTS

    assert frozenset({mavlink2.MAV_RESULT_TEMPORARILY_REJECTED, mavlink2.MAV_RESULT_FAILED}) == RETRYABLE_RESULTS
