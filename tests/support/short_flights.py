"""Scenario files cut down for e2e flights that need only part of what a config flies.

``edited(path, tmp_path, edits)`` writes ``path``'s text with each ``(old, new)`` replaced (each
``old`` must occur exactly once: a config that changed under the test fails loudly, not silently
unedited). ``V5_IN_ITS_SLOTS``: configs/v5.toml with every follower taking off at its slot of the
V and the fleet (and its line) at 3 m instead of 6, for tests whose point is not the V's form-up
from a line abreast (flown at full length by tests/gcs/test_gcs_e2e.py's spawned V of five).
``default_with(tmp_path, edits)``: the embedded default config (gcs.config) with ``edits`` applied.
``FAST_LANDING``: any config's vehicles land at 1.5 m/s instead of 0.5 (LAND_SPEED 150 cm/s, within
ArduCopter's 30..200): flown to touchdown and disarm as before, in a third of the sim time.
``first_vehicles(text, n)``: a config's text with only its first ``n`` vehicles (a smaller fleet of
the same scenario); ``apply(text, edits, where)``: the edits as ``edited`` applies them.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from gcs.config import default_config_text

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
V5 = CONFIGS / "v5.toml"

V5_IN_ITS_SLOTS: tuple[tuple[str, str], ...] = (
    ("takeoff_alt_m = 6.0", "takeoff_alt_m = 3.0"),
    ("start_ned_m = [0.0, 0.0, -6.0]", "start_ned_m = [0.0, 0.0, -3.0]"),
    ("home_ne_m = [0.0, 4.0]", "home_ne_m = [-5.0, 5.0]"),
    ("home_ne_m = [0.0, -4.0]", "home_ne_m = [-5.0, -5.0]"),
    ("home_ne_m = [0.0, 8.0]", "home_ne_m = [-10.0, 10.0]"),
    ("home_ne_m = [0.0, -8.0]", "home_ne_m = [-10.0, -10.0]"),
)

FAST_LANDING: tuple[tuple[str, str], ...] = (("[fleet.params]\n", "[fleet.params]\nLAND_SPEED = 150\n"),)


def edited(path: Path, tmp_path: Path, edits: Iterable[tuple[str, str]], name: str | None = None) -> Path:
    """``path``'s text with each (old, new) of ``edits`` applied once, written to ``tmp_path``."""
    out = tmp_path / (name or path.name)
    out.write_text(apply(path.read_text(), edits, path.name))
    return out


def apply(text: str, edits: Iterable[tuple[str, str]], where: str) -> str:
    """``text`` with each (old, new) of ``edits`` applied; each ``old`` must occur exactly once."""
    for old, new in edits:
        assert text.count(old) == 1, f"{where}: {old!r} occurs {text.count(old)} times, not once"
        text = text.replace(old, new)
    return text


VEHICLE_TABLE = "[[fleet.vehicles]]"


def first_vehicles(text: str, n: int) -> str:
    """The config ``text`` with only its first ``n`` ``[[fleet.vehicles]]`` tables (in file order;
    everything else as written). The vehicle tables must be consecutive, as in configs/."""
    head, *blocks = text.split(VEHICLE_TABLE)
    if len(blocks) < n:
        raise ValueError(f"the config has {len(blocks)} vehicles, not {n}")
    last = blocks[-1]
    end = last.find("\n[", 1)  # the table after the last vehicle's (its keys end there)
    rest, blocks[-1] = ("", last) if end < 0 else (last[end + 1:], last[:end + 1])
    return VEHICLE_TABLE.join([head, *blocks[:n]]) + rest


def default_with(tmp_path: Path, edits: Iterable[tuple[str, str]], name: str = "default.toml") -> Path:
    """The embedded default config with each (old, new) of ``edits`` applied once, in ``tmp_path``."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    plain = tmp_path / f"plain-{name}"
    plain.write_text(default_config_text())
    return edited(plain, tmp_path, edits, name)
