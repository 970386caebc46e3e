"""The mission protocol and MAVLink FTP of a vehicle that flies no missions and has no files — without IO.

Ground stations ask for both when they connect (QGroundControl, MAVProxy, Mission Planner);
answering keeps them from retrying and timing out.
- Missions (ArduPilot's GCS_MAVLINK mission handling): home is item 0 of the mission
  (``home`` given; PX4 has none: ``home`` None, an empty mission); fence and rally are empty;
  an upload of zero items (a clear) is accepted, any other is UNSUPPORTED; CLEAR_ALL is accepted.
- FTP (FILE_TRANSFER_PROTOCOL): every request is NAKed, file opens and directory lists with
  FILENOTFOUND, anything else with UNKNOWNCOMMAND; ACKs and NAKs are never answered.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_sim.messages import Message
from vehicle_sim.telemetry import Home

M = mavlink2

# The messages :func:`answer` answers.
MISSION_REQUESTS = frozenset({M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
                              M.MAVLINK_MSG_ID_MISSION_REQUEST, M.MAVLINK_MSG_ID_MISSION_COUNT,
                              M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL})

# FTP (FILE_TRANSFER_PROTOCOL payload): header offsets and the opcodes we answer.
FTP_HEADER = struct.Struct("<HBBBBBxI")   # seq, session, opcode, size, req_opcode, burst_complete, offset
FTP_PAYLOAD_LEN = 251
FTP_FILE_OPCODES = frozenset({M.MAV_FTP_OPCODE_OPENFILERO, M.MAV_FTP_OPCODE_LISTDIRECTORY})


def answer(msg: Message, home: Callable[[], Home] | None) -> Message:
    """The reply to a message of MISSION_REQUESTS; ``home``: where home is now (item 0), None: no items."""
    src, comp, kind = msg.get_srcSystem(), msg.get_srcComponent(), msg.mission_type
    count = 1 if home is not None and kind == M.MAV_MISSION_TYPE_MISSION else 0
    msg_id = msg.get_msgId()
    if msg_id == M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
        return M.MAVLink_mission_count_message(src, comp, count, kind)
    if msg_id == M.MAVLINK_MSG_ID_MISSION_COUNT:
        result = M.MAV_MISSION_ACCEPTED if msg.count == 0 else M.MAV_MISSION_UNSUPPORTED
        return M.MAVLink_mission_ack_message(src, comp, result, kind)
    if msg_id == M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL:
        return M.MAVLink_mission_ack_message(src, comp, M.MAV_MISSION_ACCEPTED, kind)
    # MISSION_REQUEST_INT or MISSION_REQUEST: an item.
    if home is None or msg.seq >= count:
        return M.MAVLink_mission_ack_message(src, comp, M.MAV_MISSION_INVALID_SEQUENCE, kind)
    h = home()
    args = (src, comp, 0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0)
    if msg_id == M.MAVLINK_MSG_ID_MISSION_REQUEST_INT:
        return M.MAVLink_mission_item_int_message(*args, round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), h.alt_msl_m,
                                                  kind)
    return M.MAVLink_mission_item_message(*args, h.lat_deg, h.lon_deg, h.alt_msl_m, kind)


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
