"""What a UART at one baud rate makes of bytes sent at another: the garbage of a wrong setting.

The sender puts each byte on the line as 8N1: a start bit (0), eight data bits LSB first, a stop
bit (1), back to back, the line idle (1) after the last. The receiver does what a UART does: it
waits for the line to be high, then for a falling edge (a start bit), samples the middle of each
of its own bit times, and delivers the byte whatever the stop bit says -- Linux in raw mode
(no INPCK) passes a byte with a framing error through as it was sampled.
"""

from __future__ import annotations

import math

BITS = 10  # start, 8 data, stop


def _level(data: bytes, k: int) -> int:
    """The line during sender bit ``k``."""
    if k < 0 or k >= len(data) * BITS:
        return 1
    byte, bit = divmod(k, BITS)
    if bit == 0:
        return 0
    if bit == 9:
        return 1
    return (data[byte] >> (bit - 1)) & 1


def misread(data: bytes, sender_baud: int, receiver_baud: int) -> bytes:
    """The bytes a receiver at ``receiver_baud`` reads from ``data`` sent at ``sender_baud``."""
    ts = 1.0 / sender_baud
    tr = 1.0 / receiver_baud
    end = len(data) * BITS
    out = bytearray()
    k = -1  # the sender bit the receiver has reached (the line idles high before the first)
    while True:
        # Wait for the line to be high, then for the next low bit: the start bit's edge.
        while k < end and _level(data, k) == 0:
            k += 1
        while k < end and _level(data, k) == 1:
            k += 1
        if k >= end:
            return bytes(out)
        edge = k * ts
        byte = 0
        for i in range(8):
            sample = math.floor((edge + (i + 1.5) * tr) / ts)
            byte |= _level(data, sample) << i
        out.append(byte)
        # Carry on from the middle of the receiver's stop bit.
        k = max(k + 1, math.floor((edge + 9.5 * tr) / ts))
