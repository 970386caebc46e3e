"""PX4's HEARTBEAT.custom_mode encoding, shared by the simulator's PX4 personality and the gcs's
PX4 adapter (each keeps its own table of mode numbers; tests check both against the reference).

``commander/px4_custom_mode.h``: the 32-bit custom_mode is the union ``uint16 reserved; uint8
main_mode; uint8 sub_mode``, i.e. main mode in byte 2 and sub mode in byte 3 (``main << 16 |
sub << 24``). DO_SET_MODE carries the same two numbers apart (param2 main, param3 sub). Pure.
"""

from __future__ import annotations

MAIN_SHIFT = 16
SUB_SHIFT = 24
_BYTE = 0xFF


def custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of PX4 main mode ``main`` and sub mode ``sub``."""
    return int(main) << MAIN_SHIFT | int(sub) << SUB_SHIFT


def main_sub(mode: int) -> tuple[int, int]:
    """(main mode, sub mode) of PX4's HEARTBEAT.custom_mode ``mode``."""
    return (mode >> MAIN_SHIFT) & _BYTE, (mode >> SUB_SHIFT) & _BYTE


__all__ = ["MAIN_SHIFT", "SUB_SHIFT", "custom_mode", "main_sub"]
