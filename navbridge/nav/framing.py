"""The frame envelope shared by both directions: header, length, id, payload, checksum.

    EB 90 | N | id | payload (N-6 bytes) | checksum lo | checksum hi

The checksum is the sum of bytes 0 .. N-3 (header through payload), low 16 bits, little-endian.
"""

from __future__ import annotations

import zlib

HEADER = b"\xeb\x90"
MIN_FRAME_LENGTH = 6  # header, length, id, checksum: an empty payload
MAX_FRAME_LENGTH = 255  # N is one byte
BITS_PER_BYTE = 10  # on the line, 8N1: start bit, 8 data bits, stop bit


def checksum(data: bytes | bytearray | memoryview) -> int:
    """The 16-bit additive checksum of ``data`` (header through payload)."""
    if len(data) <= MAX_FRAME_LENGTH:
        # The sum in C: Adler-32's first half is 1 + the bytes' sum modulo 65521, and 255
        # bytes sum to at most 65025, so it is never reduced.
        return (zlib.adler32(data) & 0xFFFF) - 1
    return sum(data) & 0xFFFF


def encode_frame(frame_id: int, payload: bytes) -> bytes:
    """A complete frame around ``payload``."""
    length = len(payload) + MIN_FRAME_LENGTH
    if length > MAX_FRAME_LENGTH:
        raise ValueError(f"payload of {len(payload)} bytes does not fit a frame")
    body = HEADER + bytes((length, frame_id)) + payload
    return body + checksum(body).to_bytes(2, "little")
