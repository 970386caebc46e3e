"""Kernel-side steering of datagrams that need no answer, so that they do not wake the process.

At real time most datagrams a vehicle receives are never answered (20 Hz setpoints, the ground
station's heartbeats, other vehicles' positions): the loop only notes them and handles them at
its next deadline, at the step they arrived at (:class:`~vehicle_sim.pacer.Runner`). Waking up for
them costs as much as the work itself on a busy host. On Linux two UDP sockets can share the
vehicle's port (``SO_REUSEPORT``) with a classic BPF program choosing the socket per datagram
(``SO_ATTACH_REUSEPORT_CBPF``, Linux ≥ 4.5): index 1, the *quiet* socket, for a datagram that is
exactly one MAVLink frame of a deferrable kind, else index 0, the socket the loop waits on. The
quiet socket is read at every wake-up with the kernel's receive timestamp of each datagram
(``SO_TIMESTAMPNS``), so the flight is the same as if each had woken the loop.

A datagram delivered to every socket of the port (broadcast, multicast) must still be handled
once: each socket also gets a plain socket filter (``SO_ATTACH_FILTER``) that keeps only its own
kind. The test is the same as :meth:`vehicle_sim.endpoint.Endpoint.deferrable`, with the header
facts of :mod:`mavwire.header`: MAVLink 2 — length = 12 + payload length (+ 13 if signed), id from
bytes 7–9; MAVLink 1 — length = 8 + payload length, id from byte 5. Pure: builds the programs;
:mod:`vehicle_sim.udp` attaches them.
"""

from __future__ import annotations

import ctypes
import struct
from collections.abc import Collection
from dataclasses import dataclass

from mavwire.header import (
    IFLAG_SIGNED,
    INCOMPAT_OFFSET,
    LEN_OFFSET,
    MAGIC_V1,
    MAGIC_V2,
    MIN_FRAME_V1,
    MIN_FRAME_V2,
    MSGID_OFFSET_V1,
    MSGID_OFFSET_V2,
    SIGNATURE_LEN,
)

# Linux socket options (asm-generic values, x86 and arm alike); Python's socket module lacks them.
SO_ATTACH_FILTER = 26
SO_ATTACH_REUSEPORT_CBPF = 51
SO_TIMESTAMPNS = 35          # SO_TIMESTAMPNS_OLD: struct timespec of 64-bit longs
SCM_TIMESTAMPNS = SO_TIMESTAMPNS
TIMESPEC = struct.Struct("@qq")

MAIN, QUIET = 0, 1           # socket indices in the reuseport group (the order they were bound)
UDP_HEADER_LEN = 8           # a socket filter sees the UDP header; the reuseport program sees the payload

# Classic BPF opcodes (linux/filter.h).
_LD, _LDX, _ALU, _JMP, _RET, _MISC = 0x00, 0x01, 0x04, 0x05, 0x06, 0x07
_W, _B, _ABS, _LEN, _K, _X = 0x00, 0x10, 0x20, 0x80, 0x00, 0x08
_ADD, _OR, _AND, _LSH = 0x00, 0x40, 0x50, 0x60
_JA, _JEQ, _JGE = 0x00, 0x10, 0x30
_TAX = 0x00
_INSN = struct.Struct("=HBBI")


@dataclass(frozen=True, slots=True)
class _Op:
    code: int
    k: int = 0
    jt: str | None = None   # label to jump to when true (or always, for ja)
    jf: str | None = None
    label: str | None = None


def _assemble(ops: list[_Op]) -> bytes:
    """Resolve labels to the relative offsets classic BPF wants (jumps only go forward)."""
    where = {op.label: i for i, op in enumerate(ops) if op.label is not None}
    out = []
    for i, op in enumerate(ops):
        def rel(label: str | None, i: int = i) -> int:
            if label is None:
                return 0
            off = where[label] - i - 1
            if not 0 <= off <= 255:
                raise ValueError(f"BPF jump to {label} out of range")
            return off
        if op.code == _JMP | _JA:   # the offset of an unconditional jump is k
            out.append(_INSN.pack(op.code, 0, 0, rel(op.jt)))
        else:
            out.append(_INSN.pack(op.code, rel(op.jt), rel(op.jf), op.k))
    return b"".join(out)


def classifier(deferrable_ids: Collection[int], base: int, if_quiet: int, otherwise: int) -> bytes:
    """A classic BPF program returning ``if_quiet`` for a datagram that is exactly one MAVLink frame
    with an id in ``deferrable_ids``, else ``otherwise``. ``base`` is where the UDP payload starts
    in what the program sees (0 for a reuseport program, UDP_HEADER_LEN for a socket filter).
    A load past the end of the packet would make the kernel return 0 (drop, for a socket filter):
    the length is checked before any load."""
    b = base
    ops = [
        _Op(_LD | _W | _LEN),                       # A = length seen
        _Op(_ALU | _ADD | _K, (-b) & 0xFFFFFFFF),   # A = payload length
        _Op(_MISC | _TAX),                          # X = A
        _Op(_JMP | _JGE | _K, MIN_FRAME_V1, jf="no"),   # no load below may fail (a failed load returns 0)
        _Op(_LD | _B | _ABS, b + 0),
        _Op(_JMP | _JEQ | _K, MAGIC_V2, jt="v2", jf="v1?"),
        _Op(_JMP | _JEQ | _K, MAGIC_V1, jt="v1", jf="no", label="v1?"),
        # MAVLink 2: 12 + len (+ 13 signed) must be the whole datagram; id = b7 | b8 << 8 | b9 << 16
        _Op(_LD | _B | _ABS, b + INCOMPAT_OFFSET, label="v2"),
        _Op(_ALU | _AND | _K, IFLAG_SIGNED),
        _Op(_JMP | _JEQ | _K, 0, jt="v2u", jf="v2s"),
        _Op(_LD | _B | _ABS, b + LEN_OFFSET, label="v2u"),
        _Op(_ALU | _ADD | _K, MIN_FRAME_V2),
        _Op(_JMP | _JA, jt="v2len"),
        _Op(_LD | _B | _ABS, b + LEN_OFFSET, label="v2s"),
        _Op(_ALU | _ADD | _K, MIN_FRAME_V2 + SIGNATURE_LEN),
        _Op(_JMP | _JEQ | _X, jt="v2id", jf="no", label="v2len"),
        _Op(_LD | _B | _ABS, b + MSGID_OFFSET_V2 + 2, label="v2id"),
        _Op(_ALU | _LSH | _K, 8),
        _Op(_MISC | _TAX),
        _Op(_LD | _B | _ABS, b + MSGID_OFFSET_V2 + 1),
        _Op(_ALU | _OR | _X),
        _Op(_ALU | _LSH | _K, 8),
        _Op(_MISC | _TAX),
        _Op(_LD | _B | _ABS, b + MSGID_OFFSET_V2),
        _Op(_ALU | _OR | _X),
        _Op(_JMP | _JA, jt="id"),
        # MAVLink 1: 8 + len must be the whole datagram; id = b5
        _Op(_LD | _B | _ABS, b + LEN_OFFSET, label="v1"),
        _Op(_ALU | _ADD | _K, MIN_FRAME_V1),
        _Op(_JMP | _JEQ | _X, jt="v1id", jf="no"),
        _Op(_LD | _B | _ABS, b + MSGID_OFFSET_V1, label="v1id"),
    ]
    ids = sorted(deferrable_ids)
    for i, msg_id in enumerate(ids):
        ops.append(_Op(_JMP | _JEQ | _K, msg_id, jt="yes", jf=None, label="id" if i == 0 else None))
    if not ids:
        ops.append(_Op(_JMP | _JA, jt="no", label="id"))
    ops += [_Op(_RET | _K, otherwise, label="no"), _Op(_RET | _K, if_quiet, label="yes")]
    return _assemble(ops)


class Program:
    """A BPF program in the ``struct sock_fprog`` form setsockopt wants (keeps its buffer alive)."""

    def __init__(self, code: bytes) -> None:
        self._buf = ctypes.create_string_buffer(code, len(code))
        self.fprog = struct.pack("HL", len(code) // _INSN.size, ctypes.addressof(self._buf))


def reuseport_program(deferrable_ids: Collection[int]) -> Program:
    """Chooses the socket of a reuseport group: QUIET for deferrable frames, else MAIN."""
    return Program(classifier(deferrable_ids, 0, QUIET, MAIN))


def keep_filter(deferrable_ids: Collection[int], quiet: bool) -> Program:
    """A socket filter keeping only the quiet socket's kind (``quiet``) or only the main socket's."""
    keep, drop = 0xFFFFFFFF, 0
    return Program(classifier(deferrable_ids, UDP_HEADER_LEN, keep if quiet else drop, drop if quiet else keep))
