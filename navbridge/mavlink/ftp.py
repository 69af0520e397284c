"""MAVLink FTP (FILE_TRANSFER_PROTOCOL): the bridge keeps no files, and says so at once. No I/O.

Ground stations try MAVFTP before the older protocols: MAVProxy asks for ``@PARAM/param.pck``
before it falls back to PARAM_REQUEST_LIST, and without an answer it retries for about 12 s
("FTP: request timed out") before it does. So every request addressed to us gets its reply:

- OpenFileRO, ListDirectory(WithTime), CalcFileCRC32: NAK FileNotFound: there is no file.
- TerminateSession, ResetSessions: ACK: no session is open, so there is nothing left to end.
- anything else (writing, creating, reading from a session none could have opened): NAK
  UnknownCommand: the bridge implements none of it.

AUTOPILOT_VERSION does not claim MAV_PROTOCOL_CAPABILITY_FTP, so ground stations that look
there first (QGroundControl) never ask. Replies (ACK/NAK) addressed to us are never answered:
two servers must not bounce NAKs between them.
"""

from __future__ import annotations

import struct

from navbridge.mavlink.dialect import MAVLinkMessage, mavlink

# The header (mavlink.io/en/services/ftp.html): seq, session, opcode, size, req_opcode,
# burst_complete, padding, offset; then the data.
_HEADER = struct.Struct("<HBBBBBBI")

OP_TERMINATE_SESSION = 1
OP_RESET_SESSIONS = 2
OP_LIST_DIRECTORY = 3
OP_OPEN_FILE_RO = 4
OP_CALC_FILE_CRC32 = 14
OP_LIST_DIRECTORY_WITH_TIME = 16
OP_ACK = 128
OP_NAK = 129

ERR_UNKNOWN_COMMAND = 7
ERR_FILE_NOT_FOUND = 10

_NOT_FOUND = frozenset(
    (OP_OPEN_FILE_RO, OP_LIST_DIRECTORY, OP_LIST_DIRECTORY_WITH_TIME, OP_CALC_FILE_CRC32)
)
_NOTHING_TO_END = frozenset((OP_TERMINATE_SESSION, OP_RESET_SESSIONS))

_PAYLOAD_LEN = 251  # FILE_TRANSFER_PROTOCOL.payload is uint8_t[251]


def answer(msg: MAVLinkMessage) -> MAVLinkMessage | None:
    """The reply to a FILE_TRANSFER_PROTOCOL request addressed to us; None for a reply."""
    seq, session, opcode = _HEADER.unpack_from(bytes(msg.payload))[:3]
    if opcode in (OP_ACK, OP_NAK):
        return None
    if opcode in _NOTHING_TO_END:
        reply = _header(seq, session, OP_ACK, opcode, b"")
    else:
        error = ERR_FILE_NOT_FOUND if opcode in _NOT_FOUND else ERR_UNKNOWN_COMMAND
        reply = _header(seq, session, OP_NAK, opcode, bytes((error,)))
    return mavlink.MAVLink_file_transfer_protocol_message(
        0,  # target_network
        msg.get_srcSystem(),
        msg.get_srcComponent(),
        list(reply.ljust(_PAYLOAD_LEN, b"\0")),
    )


def _header(seq: int, session: int, opcode: int, req_opcode: int, data: bytes) -> bytes:
    # The reply's seq is the request's + 1: that is how a client pairs them.
    return _HEADER.pack((seq + 1) & 0xFFFF, session, opcode, len(data), req_opcode, 0, 0, 0) + data
