"""MAVLink 2 message signing, shared by the vehicle and the ground station (no IO; ``mavwire`` re-exports it).

The rules are the MAVLink spec's (mavlink.io "Message signing") as ArduPilot applies them
(``GCS_Signing.cpp``; shared/reference/mavlink-autopilots.md §5):

- the key is 32 bytes; from a passphrase it is SHA-256(passphrase) (MAVProxy's ``signing setup``);
- a signature is the first 6 bytes of SHA-256(key + header + payload + CRC + link_id + timestamp);
- the timestamp counts 10 µs units since 2015-01-01T00:00:00Z; ours never falls behind the wall
  clock and grows by one per packet;
- every ``(link_id, sysid, compid)`` stream must carry a strictly growing timestamp; a stream we
  have not seen yet may start at most one minute behind our own timestamp;
- while signing is on, the only unsigned packets accepted are RADIO_STATUS and RADIO.

One ``Signing`` state serves every peer of its owner (ArduPilot's one key serves every channel).
Incoming packets are checked here rather than by pymavlink: pymavlink records a stream's
timestamp *before* it checks the signature, so one forged packet with a huge timestamp would
lock the real sender out. Here a packet only counts once its signature is right.

The key never appears in ``repr`` or in any message we print.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

UNIX_OFFSET_S = 1_420_070_400        # 2015-01-01T00:00:00Z
TICKS_PER_S = 100_000                # 10 µs units
NEW_STREAM_MAX_BEHIND = 6_000_000    # a new stream may start at most 1 minute behind our timestamp
KEY_LEN = 32
SIGNATURE_BLOCK_LEN = 13             # link_id (1) + timestamp (6) + signature (6)

# Unsigned packets ArduPilot accepts while signing is on (GCS_Signing.cpp accept_list).
ACCEPT_UNSIGNED = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS, mavlink2.MAVLINK_MSG_ID_RADIO})

UNSIGNED = "unsigned"
BAD_SIGNATURE = "bad signature"
REPLAY = "replayed or stale timestamp"


def key_from_passphrase(passphrase: str) -> bytes:
    """SHA-256 of the passphrase: MAVProxy's ``signing setup <passphrase>``."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def wall_timestamp(unix_s: float) -> int:
    """A signing timestamp (10 µs units since 2015-01-01) from unix seconds."""
    return max(0, int((unix_s - UNIX_OFFSET_S) * TICKS_PER_S))


class Signing:
    """Sign outgoing packets and verify incoming ones with one shared key."""

    def __init__(self, key: bytes, *, clock: Callable[[], float] = time.time, timestamp: int | None = None) -> None:
        if len(key) != KEY_LEN:
            raise ValueError(f"a signing key is {KEY_LEN} bytes")
        self._key = bytes(key)
        self._clock = clock
        self.timestamp = wall_timestamp(clock()) if timestamp is None else timestamp
        self.streams: dict[tuple[int, int, int], int] = {}

    def __repr__(self) -> str:
        return f"Signing(timestamp={self.timestamp}, streams={len(self.streams)})"

    def same_key(self, key: bytes) -> bool:
        return bytes(key) == self._key

    def _now(self) -> int:
        self.timestamp = max(self.timestamp, wall_timestamp(self._clock()))
        return self.timestamp

    def sign(self, frame: bytes, link_id: int) -> bytes:
        """``frame`` (a whole MAVLink 2 frame, CRC included, with MAVLINK_IFLAG_SIGNED set) followed
        by its signature block: link_id, the next timestamp, the signature: the bytes pymavlink's
        signing ``pack`` makes (tests/vehicle_sim/test_framing.py)."""
        stamp = self._now()
        self.timestamp = stamp + 1
        block = frame + bytes((link_id & 0xFF,)) + (stamp & 0xFFFF_FFFF_FFFF).to_bytes(6, "little")
        return block + hashlib.sha256(self._key + block).digest()[:6]

    def check(self, msg: mavlink2.MAVLink_message) -> str | None:
        """None if ``msg`` may be accepted, else the reason it must be dropped (UNSIGNED, BAD_SIGNATURE, REPLAY)."""
        buf = msg.get_msgbuf()
        signed = (len(buf) > SIGNATURE_BLOCK_LEN and buf[0] == mavlink2.PROTOCOL_MARKER_V2
                  and buf[2] & mavlink2.MAVLINK_IFLAG_SIGNED)
        if not signed:
            return None if msg.get_msgId() in ACCEPT_UNSIGNED else UNSIGNED
        if hashlib.sha256(self._key + bytes(buf[:-6])).digest()[:6] != bytes(buf[-6:]):
            return BAD_SIGNATURE
        stamp = int.from_bytes(bytes(buf[-12:-6]), "little")
        stream = (buf[-SIGNATURE_BLOCK_LEN], msg.get_srcSystem(), msg.get_srcComponent())
        last = self.streams.get(stream)
        if (stamp <= last) if last is not None else (stamp + NEW_STREAM_MAX_BEHIND < self._now()):
            return REPLAY
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        return None


ENV_VAR = "SKEIN_SIGNING_KEY"
"""The environment variable both programs read a signing passphrase from when no flag names one."""

CMDLINE_WARNING = ("--signing-key puts the passphrase in the process list (ps) and the shell history; "
                   f"prefer --signing-key-file FILE or the {ENV_VAR} environment variable")


def read_passphrase_file(path: str) -> str:
    """The passphrase on the first line of ``path`` (its line break removed). ValueError: one line
    naming the file (missing, unreadable, not UTF-8, empty). The only IO in this module."""
    try:
        with open(path, encoding="utf-8") as f:
            line = f.readline().rstrip("\r\n")
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not UTF-8 text") from None
    except OSError as exc:
        raise ValueError(f"{path}: {exc.strerror or exc}") from None
    if not line:
        raise ValueError(f"{path}: the first line (the passphrase) is empty")
    return line


def loose_permissions(path: str) -> str | None:
    """A warning if the secret file ``path`` may be read or written by others than its owner."""
    import os
    import stat

    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return None
    if mode & 0o077:
        return f"{path} is accessible to other users (mode {mode:04o}): chmod 600 {path}"
    return None
