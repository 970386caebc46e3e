"""Configs derived from the repository's for tests and benchmarks."""

from __future__ import annotations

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
