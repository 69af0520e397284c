"""MAVFTP in process: what the bridge answers a ground station's file requests.

Messages are packed and parsed by pymavlink, as they are on the wire.
"""

from __future__ import annotations

import struct

from helpers import received, vehicle_parts

from navbridge.mavlink.dialect import mavlink

NOW = 1000.0


FTP_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, ofs


def ftp(opcode: int, data: bytes = b"", seq: int = 7, session: int = 3, target=(1, 1)):
    payload = FTP_HEADER.pack(seq, session, opcode, len(data), 0, 0, 0, 0) + data
    return mavlink.MAVLink_file_transfer_protocol_message(
        0, *target, list(payload.ljust(251, b"\0"))
    )


def ftp_reply(answer) -> tuple:
    (msg,) = answer.messages
    assert (msg.target_system, msg.target_component) == (255, 190)  # back to the asker
    seq, session, opcode, size, req_opcode, _, _, _ = FTP_HEADER.unpack_from(bytes(msg.payload))
    return seq, session, opcode, req_opcode, bytes(msg.payload[12 : 12 + size])


def test_ftp_is_refused_at_once_so_clients_fall_back() -> None:
    _, h = vehicle_parts()
    # MAVProxy's parameter download: OpenFileRO "@PARAM/param.pck?withdefaults=1".
    opened = h.handle(received(ftp(4, b"@PARAM/param.pck?withdefaults=1")), NOW)
    assert ftp_reply(opened) == (8, 3, 129, 4, bytes((10,)))  # NAK FileNotFound, seq + 1
    assert ftp_reply(h.handle(received(ftp(16, b"/", seq=65535)), NOW)) == (0, 3, 129, 16, b"\x0a")
    assert ftp_reply(h.handle(received(ftp(6, b"new.txt")), NOW))[2:] == (129, 6, bytes((7,)))
    assert ftp_reply(h.handle(received(ftp(1)), NOW))[2:] == (
        128,
        1,
        b"",
    )  # terminate: nothing open
    assert h.stats.ftp == 4


def test_ftp_for_others_and_ftp_replies_get_no_answer() -> None:
    _, h = vehicle_parts()
    assert h.handle(received(ftp(4, b"x", target=(1, 220))), NOW) is None  # another component
    assert h.handle(received(ftp(4, b"x", target=(2, 1))), NOW) is None  # another system
    assert h.stats.not_for_us == 2
    assert h.handle(received(ftp(129, b"\x0a")), NOW) is None  # a NAK: never answered
    assert h.handle(received(ftp(128)), NOW) is None
    assert h.stats.ftp == 0
