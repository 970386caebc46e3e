"""Telemetry log writer in pymavlink's ``.tlog`` format.

Each record is an 8-byte big-endian UNIX timestamp in microseconds followed by one raw
MAVLink packet, for both directions. ``mavutil.mavlink_connection(path)``, mavlogdump.py
and MAVExplorer read it. Timestamps are passed in (wall clock or scaled sim clock).
"""

from __future__ import annotations

import logging
import os
import struct
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

from gcs.mavlink.codec import Message
from mavwire.header import frame_length

logger = logging.getLogger(__name__)

US_PER_S = 1_000_000
_TIMESTAMP = struct.Struct(">Q")
def read_tlog(path: str | os.PathLike[str]) -> Iterator[tuple[float, bytes]]:
    """(UNIX time s, one raw frame) per record, in file order. A torn last record (the writer
    killed mid-write) ends the iteration; bytes that are not a record are skipped to the next
    frame start, so one bad record does not lose the rest."""
    data = Path(path).read_bytes()
    i, end = 0, len(data)
    while i + 8 < end:
        n = frame_length(data, i + 8)
        if not n:  # not a record here: resynchronise on the next plausible frame start
            i += 1
            continue
        if i + 8 + n > end:
            return
        (stamp_us,) = _TIMESTAMP.unpack_from(data, i)
        yield stamp_us / US_PER_S, data[i + 8:i + 8 + n]
        i += 8 + n


class TlogWriter:
    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._file: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        self.records = 0

    def write_packet(self, packet: bytes, unix_time_s: float) -> None:
        """Log one raw packet (one complete MAVLink frame)."""
        if self._file is None:
            raise ValueError(f"{self.path}: tlog is closed")
        self._file.write(_TIMESTAMP.pack(round(unix_time_s * US_PER_S)) + bytes(packet))
        self.records += 1

    def write_message(self, msg: Message, unix_time_s: float) -> None:
        """Log a received message by its original bytes."""
        self.write_packet(bytes(msg.get_msgbuf()), unix_time_s)

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.flush()
            self._file.close()
            self._file = None
            logger.debug("%s: %d records", self.path, self.records)

    @property
    def closed(self) -> bool:
        return self._file is None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
