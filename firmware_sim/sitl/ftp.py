"""MAVFTP (FILE_TRANSFER_PROTOCOL) for a vehicle with no file system, sans-IO: one request's
payload in, the reply's payload out.

Ground stations try MAVFTP before the parameter protocol (MAVProxy asks for ArduPilot's
``@PARAM/param.pck``) and wait out a timeout when nothing answers. Every request is answered
at once instead: session resets and ends are acknowledged (there is nothing open), a file or
directory is "not found", a write is refused ("protected"), a read or write on a session is
"invalid session" (none can be open), an opcode outside the protocol is "unknown command".
MAVProxy takes the NAK to its open as the end of the FTP attempt and asks PARAM_REQUEST_LIST
on its next parameter check, without a message.

The payload (mavlink.io, services/ftp): a 12-byte header (seq u16, session u8, opcode u8,
size u8, req_opcode u8, burst_complete u8, padding u8, offset u32, little-endian), then up to
239 bytes of data. A reply carries the request's seq + 1, its session, opcode and offset; a
NAK's data is its error code.
"""

from __future__ import annotations

import struct

HEADER = struct.Struct("<HBBBBBBI")
PAYLOAD_LEN = 251  # FILE_TRANSFER_PROTOCOL.payload
DATA_MAX = PAYLOAD_LEN - HEADER.size

# opcodes
TERMINATE_SESSION, RESET_SESSIONS, LIST_DIRECTORY, OPEN_FILE_RO, READ_FILE = 1, 2, 3, 4, 5
CREATE_FILE, WRITE_FILE, REMOVE_FILE, CREATE_DIRECTORY, REMOVE_DIRECTORY = 6, 7, 8, 9, 10
OPEN_FILE_WO, TRUNCATE_FILE, RENAME, CALC_FILE_CRC32, BURST_READ_FILE = 11, 12, 13, 14, 15
LIST_DIRECTORY_WITH_TIME = 16  # an ArduPilot extension MAVProxy asks for
ACK, NAK = 128, 129

# NAK error codes
ERR_INVALID_DATA_SIZE, ERR_INVALID_SESSION, ERR_UNKNOWN_COMMAND = 3, 4, 7
ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 9, 10

_ANSWERS: dict[int, int | None] = {  # opcode -> NAK error (None: ACK)
    TERMINATE_SESSION: None, RESET_SESSIONS: None,
    LIST_DIRECTORY: ERR_FILE_NOT_FOUND, LIST_DIRECTORY_WITH_TIME: ERR_FILE_NOT_FOUND,
    OPEN_FILE_RO: ERR_FILE_NOT_FOUND, REMOVE_FILE: ERR_FILE_NOT_FOUND,
    REMOVE_DIRECTORY: ERR_FILE_NOT_FOUND, CALC_FILE_CRC32: ERR_FILE_NOT_FOUND,
    RENAME: ERR_FILE_NOT_FOUND, TRUNCATE_FILE: ERR_FILE_NOT_FOUND,
    CREATE_FILE: ERR_FILE_PROTECTED, CREATE_DIRECTORY: ERR_FILE_PROTECTED,
    OPEN_FILE_WO: ERR_FILE_PROTECTED,
    READ_FILE: ERR_INVALID_SESSION, BURST_READ_FILE: ERR_INVALID_SESSION,
    WRITE_FILE: ERR_INVALID_SESSION,
}


def reply(request: bytes) -> bytes | None:
    """The reply payload (251 bytes) to one FILE_TRANSFER_PROTOCOL request payload; None for
    what is no request: too short to carry a header, or itself an ACK or NAK."""
    if len(request) < HEADER.size:
        return None
    seq, session, opcode, size, _req, _burst, _pad, offset = HEADER.unpack_from(request)
    if opcode in (ACK, NAK):
        return None
    if size > DATA_MAX:
        error: int | None = ERR_INVALID_DATA_SIZE
    else:
        error = _ANSWERS.get(opcode, ERR_UNKNOWN_COMMAND)
    data = b"" if error is None else bytes([error])
    header = HEADER.pack((seq + 1) & 0xFFFF, session, ACK if error is None else NAK, len(data),
                         opcode, 0, 0, offset)
    return (header + data).ljust(PAYLOAD_LEN, b"\0")
