"""What a MAVLink frame's header says, read straight from its bytes: the one place both sides
(vehicle_sim's endpoint and kernel steering, the gcs's codec, fast decoder and tlog) read it.

MAVLink 1: magic 0xFE, payload length, seq, sysid, compid, msg id (1 byte); header 6 bytes, then
payload and a 2-byte CRC. MAVLink 2: magic 0xFD, payload length, incompat flags, compat flags,
seq, sysid, compid, msg id (3 bytes, little-endian); header 10 bytes, then payload, a 2-byte CRC
and, when incompat has MAVLINK_IFLAG_SIGNED, a 13-byte signature block. Offsets below count from
the magic byte. Pure: no IO.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavwire import SIGNATURE_BLOCK_LEN

MAGIC_V1: int = mavlink2.PROTOCOL_MARKER_V1   # 0xFE
MAGIC_V2: int = mavlink2.PROTOCOL_MARKER_V2   # 0xFD
IFLAG_SIGNED: int = mavlink2.MAVLINK_IFLAG_SIGNED
HEADER_LEN_V1: int = mavlink2.HEADER_LEN_V1   # 6
HEADER_LEN_V2: int = mavlink2.HEADER_LEN_V2   # 10
CHECKSUM_LEN = 2
SIGNATURE_LEN = SIGNATURE_BLOCK_LEN           # 13
MIN_FRAME_V1 = HEADER_LEN_V1 + CHECKSUM_LEN   # 8: empty payload; no MAVLink frame is shorter
MIN_FRAME_V2 = HEADER_LEN_V2 + CHECKSUM_LEN   # 12: empty payload, unsigned

LEN_OFFSET = 1          # payload length, both versions
INCOMPAT_OFFSET = 2     # MAVLink 2 only
SYSID_OFFSET_V1, SYSID_OFFSET_V2 = 3, 5
MSGID_OFFSET_V1 = 5     # one byte
MSGID_OFFSET_V2 = 7     # three bytes, little-endian: 7 | 8 << 8 | 9 << 16


def frame_length(buf: bytes, at: int = 0) -> int:
    """The length of the MAVLink frame starting at ``buf[at]``, from its header (payload, CRC and
    signature included); 0 if ``buf[at]`` is no frame start or fewer than 3 header bytes are there.
    The frame itself may run past the end of ``buf``: the caller compares."""
    if len(buf) - at < 3:
        return 0
    magic = buf[at]
    if magic == MAGIC_V2:
        signed = buf[at + INCOMPAT_OFFSET] & IFLAG_SIGNED
        return MIN_FRAME_V2 + buf[at + LEN_OFFSET] + (SIGNATURE_LEN if signed else 0)
    if magic == MAGIC_V1:
        return MIN_FRAME_V1 + buf[at + LEN_OFFSET]
    return 0


def message_id(frame: bytes, at: int = 0) -> int:
    """The message id of the whole MAVLink 1 or 2 frame starting at ``frame[at]``."""
    if frame[at] == MAGIC_V2:
        i = at + MSGID_OFFSET_V2
        return frame[i] | frame[i + 1] << 8 | frame[i + 2] << 16
    return frame[at + MSGID_OFFSET_V1]


def source_system(frame: bytes, at: int = 0) -> int:
    """The sender's sysid of the whole MAVLink 1 or 2 frame starting at ``frame[at]``."""
    return frame[at + (SYSID_OFFSET_V2 if frame[at] == MAGIC_V2 else SYSID_OFFSET_V1)]


__all__ = ["CHECKSUM_LEN", "HEADER_LEN_V1", "HEADER_LEN_V2", "IFLAG_SIGNED", "INCOMPAT_OFFSET", "LEN_OFFSET",
           "MAGIC_V1", "MAGIC_V2", "MIN_FRAME_V1", "MIN_FRAME_V2", "MSGID_OFFSET_V1", "MSGID_OFFSET_V2",
           "SIGNATURE_LEN", "SYSID_OFFSET_V1", "SYSID_OFFSET_V2", "frame_length", "message_id", "source_system"]
