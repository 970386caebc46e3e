"""MAVLink FTP of a vehicle that has no files — without IO.

Ground stations ask for files when they connect (QGroundControl's param.pck, Mission Planner);
answering keeps them from retrying and timing out. Every FILE_TRANSFER_PROTOCOL request is NAKed,
file opens and directory lists with FILENOTFOUND, anything else with UNKNOWNCOMMAND; ACKs and NAKs
are never answered.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.messages import Message

M = mavlink2

# FTP (FILE_TRANSFER_PROTOCOL payload): header offsets and the opcodes we answer.
FTP_HEADER = struct.Struct("<HBBBBBxI")   # seq, session, opcode, size, req_opcode, burst_complete, offset
FTP_PAYLOAD_LEN = 251
FTP_FILE_OPCODES = frozenset({M.MAV_FTP_OPCODE_OPENFILERO, M.MAV_FTP_OPCODE_LISTDIRECTORY})


def ftp_answer(msg: Message) -> Message | None:
    """The NAK for an FTP request; None for an ACK or a NAK (replies are never answered)."""
    seq, session, opcode, _size, _req, _burst, _offset = FTP_HEADER.unpack_from(bytes(msg.payload))
    if opcode in (M.MAV_FTP_OPCODE_ACK, M.MAV_FTP_OPCODE_NAK):
        return None
    error = M.MAV_FTP_ERR_FILENOTFOUND if opcode in FTP_FILE_OPCODES else M.MAV_FTP_ERR_UNKNOWNCOMMAND
    payload = bytearray(FTP_PAYLOAD_LEN)
    FTP_HEADER.pack_into(payload, 0, (seq + 1) & 0xFFFF, session, M.MAV_FTP_OPCODE_NAK, 1, opcode, 0, 0)
    payload[FTP_HEADER.size] = error
    return M.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(), list(payload))
