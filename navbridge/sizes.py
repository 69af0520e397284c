"""Rotation sizes as the command line and [record] give them: bytes, or ``500k``, ``64M``,
``1G``; 0 means no rotation (capture/rotation.py rotates the files)."""

from __future__ import annotations

import re
from fractions import Fraction

DEFAULT_MAX_BYTES = 64 * 1024 * 1024  # about 15 h of 122-byte frames at 10 Hz
# The smallest rotation size: a capture header (24 bytes, capture/navcap.py's HEADER_SIZE) and a
# kilobyte of records. A tlog record is at most 8 + 280 bytes (a signed MAVLink 2 packet), so a
# tlog file always holds several.
MIN_BYTES = 24 + 1024
# The largest: a bound against typing slips, not a size anyone wants (0 is "never rotate").
MAX_BYTES = 1024**4
_SIZE = re.compile(r"(\d+(?:\.\d+)?)\s*([kmg]?)i?b?", re.IGNORECASE)
_UNITS = {"": 1, "k": 1024, "m": 1024**2, "g": 1024**3}


def parse_size(text: str, what: str = "a capture file") -> int:
    """ "64M", "500k", "1G", "4096" -> bytes; 0 means no rotation."""
    match = _SIZE.fullmatch(text.strip()) if len(text) <= 32 else None
    if match is None:
        raise ValueError(f"{text[:32]!r} is not a size (e.g. 64M, 500k, 1G; 0 for no rotation)")
    # Exactly, as a fraction: a float of many digits would be inf, whose int() raises.
    size = Fraction(match.group(1)) * _UNITS[match.group(2).lower()]
    return check_size(int(size), text, what)


def check_size(size: int, text: str | None = None, what: str = "a capture file") -> int:
    """``size`` in bytes if ``what`` can rotate at it (0: never), else a ValueError."""
    shown = repr(text) if text is not None else str(size) if size < 10**24 else "that size"
    if size < 0:
        raise ValueError(f"{shown} is not a size (e.g. 64M, 500k, 1G; 0 for no rotation)")
    if 0 < size < MIN_BYTES:
        raise ValueError(f"{shown} is too small for {what} (at least 2k)")
    if size > MAX_BYTES:
        raise ValueError(f"{shown} is too large for {what} (at most 1024G; 0 for no rotation)")
    return size
